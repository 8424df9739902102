"""PPO's own parts: the losses, the schedules, early stop, frozen layers, transfer from TRPO, exact resume,
and learning on Pendulum (the SB3 lockstep is tests/algos/test_ppo_vs_sb3.py)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

from algos.collector import Collector
from algos.config import NetConfig, PPOConfig, TRPOConfig
from algos.ppo import ADAPTIVE_LR_MAX, ADAPTIVE_LR_MIN, PPO, clipped_surrogate_loss, value_loss
from algos.trpo import TRPO

torch.set_num_threads(1)

LOW, HIGH = np.array([-2.0], np.float32), np.array([2.0], np.float32)
NET = NetConfig((32, 32))
CFG = PPOConfig(policy_net=NET, value_net=NET, n_epochs=4, minibatch_size=64)


def _collector(algo, seed=0) -> Collector:
    return Collector([lambda: gym.make("Pendulum-v1")] * 2, algo.make_policy(), seed=seed)


def _train(algo, col: Collector, iters: int, steps: int = 128) -> list[dict]:
    out = []
    for _ in range(iters):
        col.set_weights(algo.policy_weights())
        out.append(algo.update(col.collect(steps)[0]))
    return out


def test_clipped_surrogate_by_hand():
    old = torch.zeros(4)
    logp = torch.log(torch.tensor([1.0, 1.5, 0.5, 1.1]))  # ratios 1, 1.5, 0.5, 1.1
    adv = torch.tensor([1.0, 1.0, -1.0, -2.0])
    loss, approx_kl, clipped = clipped_surrogate_loss(logp, old, adv, clip_range=0.2)
    # min(rA, clip(r)A): 1; min(1.5, 1.2) = 1.2; min(-0.5, -0.8) = -0.8; min(-2.2, -2.2) = -2.2
    assert float(loss) == pytest.approx(-(1.0 + 1.2 - 0.8 - 2.2) / 4)
    r = torch.exp(logp)
    assert float(approx_kl) == pytest.approx(float(((r - 1) - logp).mean()))
    assert float(clipped) == 0.5  # 1.5 and 0.5 are outside [0.8, 1.2]


def test_value_clipping_takes_the_larger_loss():
    v, old, target = torch.tensor([2.0, 0.0]), torch.tensor([0.0, 0.0]), torch.tensor([3.0, 1.0])
    assert float(value_loss(v, old, target, 0.0)) == pytest.approx((1.0 + 1.0) / 2)
    # clipped to old +- 0.5: 0.5 -> (2.5)^2 for the first (larger than 1), second stays 0 -> 1
    assert float(value_loss(v, old, target, 0.5)) == pytest.approx((6.25 + 1.0) / 2)


@pytest.mark.parametrize("raw, words", [
    ({"lr_schedule": "linear"}, "lr_decay_steps: 0 is outside"),
    ({"lr_schedule": "cosine"}, "lr_schedule: 'cosine' is not one of"),
    ({"normalize_advantages": True}, "normalize_advantages"),
    ({"clip_range": 0.0}, "clip_range: 0.0 is outside"),
    ({"minibatch_size": 0}, "minibatch_size"),
    ({"target_kl": -0.1}, "target_kl"),
])
def test_bad_config_names_the_field(raw, words):
    with pytest.raises(ValueError, match=words):
        PPOConfig(**raw)


def test_pendulum_learns_and_the_schedules_move_the_rate():
    algo = PPO(3, 1, LOW, HIGH, CFG, seed=0)
    col = _collector(algo)
    ms = _train(algo, col, 12, steps=256)
    assert all(m["epochs"] == 4 and m["gradient_steps"] == 32 for m in ms)
    assert ms[-1]["explained_variance"] > ms[0]["explained_variance"]  # the value net learns
    linear = PPO(3, 1, LOW, HIGH, PPOConfig(policy_net=NET, value_net=NET, lr_schedule="linear",
                                            lr_decay_steps=2048, learning_rate=1e-3), seed=0)
    rates = [m["learning_rate"] for m in _train(linear, _collector(linear), 3, steps=256)]
    assert rates == pytest.approx([1e-3, 0.75e-3, 0.5e-3])  # 0, 512 and 1024 of 2048 steps done


def test_adaptive_rate_falls_when_the_kl_is_large_and_rises_when_small():
    def rates(desired_kl):
        cfg = PPOConfig(policy_net=NET, value_net=NET, lr_schedule="adaptive", desired_kl=desired_kl,
                        learning_rate=1e-3, n_epochs=2)
        algo = PPO(3, 1, LOW, HIGH, cfg, seed=0)
        return [m["learning_rate"] for m in _train(algo, _collector(algo), 2)]
    assert all(ADAPTIVE_LR_MIN <= r < 1e-3 for r in rates(1e-9))  # every step's KL is far above 2e-9
    assert all(1e-3 < r <= ADAPTIVE_LR_MAX for r in rates(0.9))  # far below 0.45


def test_target_kl_ends_the_epochs_early():
    algo = PPO(3, 1, LOW, HIGH, PPOConfig(policy_net=NET, value_net=NET, target_kl=1e-7, learning_rate=1e-2),
               seed=0)
    m = _train(algo, _collector(algo), 1)[0]
    assert m["gradient_steps"] == 1 and m["epochs"] == 1


def test_a_resumed_learner_continues_bitwise():
    a = PPO(3, 1, LOW, HIGH, CFG, seed=3)
    col = _collector(a, seed=3)
    _train(a, col, 2)
    state = a.state_dict()
    b = PPO(3, 1, LOW, HIGH, CFG, seed=99)
    b.load_state_dict(state)
    col.set_weights(a.policy_weights())
    batch = col.collect(128)[0]
    ma, mb = a.update(batch), b.update(batch)
    assert ma == mb
    for (n, p), q in zip(a.modules.named_parameters(), b.modules.parameters(), strict=True):
        assert torch.equal(p, q), n


def test_frozen_layers_stay_bitwise_and_ppo_starts_from_a_trpo_run(tmp_path):
    trpo = TRPO(3, 1, LOW, HIGH, TRPOConfig(policy_net=NET, value_net=NET, value_epochs=2), seed=0)
    _train(trpo, _collector(trpo), 2)
    path = tmp_path / "trpo.pt"
    torch.save({"learner": {"algo": trpo.state_dict()}}, path)
    ppo = PPO(3, 1, LOW, HIGH, CFG, seed=1)
    frozen = ppo.load_pretrained(path, freeze=["pi.net.trunk"])
    assert frozen and all(n.startswith("pi.net.trunk") for n in frozen)
    assert torch.equal(ppo.pi.net.out.weight, trpo.pi.net.out.weight)  # started from TRPO's policy
    trunk = {n: p.detach().clone() for n, p in ppo.pi.net.trunk.named_parameters()}
    head = ppo.pi.net.out.weight.detach().clone()
    _train(ppo, _collector(ppo), 2)
    assert all(torch.equal(p, trunk[n]) for n, p in ppo.pi.net.trunk.named_parameters())
    assert not torch.equal(ppo.pi.net.out.weight, head)
    assert sorted(ppo.frozen_parameters()) == sorted(frozen)
