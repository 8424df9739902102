"""make_adam: the fused kernel where it applies, the same Adam update as the default implementation."""

from __future__ import annotations

import torch

from algos.optim import fused_ok, make_adam


def _net(seed: int) -> torch.nn.Module:
    torch.manual_seed(seed)
    return torch.nn.Sequential(torch.nn.Linear(5, 16), torch.nn.Tanh(), torch.nn.Linear(16, 1))


def test_fused_on_cpu_and_same_update_as_default_adam():
    a, b = _net(0), _net(0)
    opt_a = make_adam(a.parameters(), lr=1e-2, weight_decay=1e-3)
    opt_b = torch.optim.Adam(b.parameters(), lr=1e-2, weight_decay=1e-3, foreach=False)
    assert opt_a.param_groups[0]["fused"] is True
    x, y = torch.randn(64, 5), torch.randn(64, 1)
    for _ in range(20):
        for net, opt in ((a, opt_a), (b, opt_b)):
            opt.zero_grad()
            ((net(x) - y) ** 2).mean().backward()
            opt.step()
    for pa, pb in zip(a.parameters(), b.parameters(), strict=True):
        assert torch.allclose(pa, pb, atol=1e-5, rtol=1e-5)
    # its state moves into a default optimizer and back (checkpoints stay portable)
    opt_b.load_state_dict(opt_a.state_dict())
    opt_a.load_state_dict(opt_b.state_dict())


def test_falls_back_when_fused_does_not_apply():
    assert not fused_ok([])
    mixed = torch.nn.Parameter(torch.zeros(3, dtype=torch.float64)), torch.nn.Parameter(torch.zeros(3))
    assert fused_ok(list(mixed))  # float64 and float32 are both floating point
    ints = [torch.zeros(3, dtype=torch.int64)]
    assert not fused_ok(ints)
    opt = make_adam([torch.nn.Parameter(torch.zeros(3))], lr=1e-3)
    assert isinstance(opt, torch.optim.Adam)
