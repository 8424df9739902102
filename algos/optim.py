"""Optimizer construction shared by the learners.

:func:`make_adam` builds ``torch.optim.Adam`` with the fused kernel (one kernel for all parameters,
on CPU since torch 2.4 and on CUDA) when every parameter allows it, and the default implementation
otherwise. The update rule is the same Adam (Kingma and Ba 2015) either way; only the summation
order inside the kernel differs, so results agree to float32 rounding. The small networks of RL
learners spend a large share of a gradient step in the optimizer's per-tensor overhead: the fused
kernel removes most of it (see ``benchmarks/results/learner_step.md``).
"""

from __future__ import annotations

from collections.abc import Iterable

import torch

_FUSED_DEVICES = ("cpu", "cuda")


def fused_ok(params: list[torch.Tensor]) -> bool:
    """True when the fused Adam kernel accepts every parameter (floating point, CPU or CUDA, one device)."""
    if not params:
        return False
    devices = {p.device.type for p in params}
    return (
        len(devices) == 1
        and devices.pop() in _FUSED_DEVICES
        and all(p.is_floating_point() and not p.is_sparse for p in params)
    )


def make_adam(params: Iterable[torch.nn.Parameter], lr: float, weight_decay: float = 0.0,
              eps: float = 1e-8) -> torch.optim.Adam:
    """``torch.optim.Adam(params, lr, weight_decay=..., eps=...)``, fused when :func:`fused_ok`."""
    params = list(params)
    if fused_ok(params):
        return torch.optim.Adam(params, lr=lr, weight_decay=weight_decay, eps=eps, fused=True)
    return torch.optim.Adam(params, lr=lr, weight_decay=weight_decay, eps=eps)
