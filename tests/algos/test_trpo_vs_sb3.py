"""TRPO lockstep against sb3-contrib's ``TRPO.train()``: same weights, same batch, same update.

Both learners start from identical weights (ours copied from SB3's ``MlpPolicy``) and get the identical
on-policy batch (a short rollout of that policy, real terminations only, no time-limit truncations): SB3's
rollout buffer is filled directly and ``compute_returns_and_advantage`` + ``train()`` run; ours gets the same
transitions as a :class:`~algos.storage.TransitionBatch` (unclipped Gaussian samples as ``raw_actions``).

Differences between the two implementations and how these tests handle them:

* sb3-contrib's KL is ``kl_divergence(new, old).mean()`` over a ``(B, A)`` tensor of per-dimension KLs:
  the *reverse* direction KL(pi_new || pi_old), *averaged* over the A action dimensions. Ours is the paper's
  KL(pi_old || pi_new) *summed* over action dimensions. The per-dimension mean scales the Fisher matrix by
  1/A, so SB3's (target_kl, cg_damping) equal our (A * max_kl, A * damping): CG is scale-equivariant, the
  step size and the line-search test then agree exactly. The direction agrees to second order (both Hessians
  are the Fisher matrix at theta_old), so the search direction and full step agree, but the exact KL that the
  line search tests differs at third order and can accept different step fractions (last test).
* SB3's CG starts from ``1e-4 * randn`` (torch's global RNG); ours from 0. The lockstep patches SB3's start
  to 0; with its random start and 5 iterations the parameters differ by up to ~2e-5 (~2e-4 of the step),
  which vanishes once CG has converged (15 iterations here).
* SB3's Adam uses eps=1e-5 (``ActorCriticPolicy`` default); ours torch's 1e-8: configured alike here.
* SB3 draws value minibatches with the global NumPy RNG, ours with its own generator: one minibatch equal to
  the whole batch makes the order irrelevant (up to float summation order).
* In float32 the two CGs' rounding (SB3 works on the Fisher matrix / A) drifts apart in the last iterations
  before convergence (here iterations ~8-14: up to ~6e-6 in the parameters at 10 iterations); 5 iterations
  keep the comparison at plain float rounding (< 1e-6).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import sb3_contrib  # a dev extra, installed by `make test`: missing, this module fails (never skips)
import torch
from torch import nn

from algos.config import NetConfig, TRPOConfig
from algos.networks import gaussian_kl
from algos.trpo import TRPO
from tests.algos.sb3_lockstep import copy_weights, fill_buffer, linear_pairs, our_batch, rollout

torch.set_num_threads(1)

T = 256  # transitions in the batch (one env)
HIDDEN = (16, 16)
CG_DAMPING = 0.1
CG_ITERS = 5
VALUE_EPOCHS = 3
VALUE_LR = 1e-3


def _make(env_id: str, target_kl: float, backtrack: float = 0.8):
    """SB3 TRPO and our TRPO with identical weights and matched settings (see the module docstring)."""
    from stable_baselines3.common.logger import Logger

    env = gym.make(env_id)
    act_dim = env.action_space.shape[0]
    sb3 = sb3_contrib.TRPO(
        "MlpPolicy", env, n_steps=T, batch_size=T, learning_rate=VALUE_LR, gamma=0.99, gae_lambda=0.95,
        cg_max_steps=CG_ITERS, cg_damping=CG_DAMPING, line_search_shrinking_factor=backtrack,
        line_search_max_iter=10, n_critic_updates=VALUE_EPOCHS, target_kl=target_kl, normalize_advantage=True,
        sub_sampling_factor=1, seed=0, device="cpu",
        policy_kwargs={"net_arch": {"pi": list(HIDDEN), "vf": list(HIDDEN)}, "activation_fn": nn.Tanh,
                       "optimizer_kwargs": {"eps": 1e-8}},
    )
    sb3.set_logger(Logger(folder=None, output_formats=[]))
    net = NetConfig(HIDDEN, activation="tanh")
    cfg = TRPOConfig(
        policy_net=net, value_net=net, gamma=0.99, gae_lambda=0.95,
        max_kl=act_dim * target_kl, damping=act_dim * CG_DAMPING,  # SB3's KL is a per-dimension mean
        cg_iters=CG_ITERS, line_search_steps=10, line_search_backtrack=backtrack, normalize_advantages=True,
        normalize_observations=False, normalize_values=False, value_lr=VALUE_LR, value_epochs=VALUE_EPOCHS,
        value_minibatch_size=T, value_max_grad_norm=0.0,
        fisher_max_samples=0, value_holdout=0.0,  # the matched settings (sb3's sub_sampling_factor=1)
    )
    low, high = env.action_space.low, env.action_space.high
    ours = TRPO(env.observation_space.shape[0], act_dim, low, high, cfg, seed=0)
    copy_weights(ours, sb3)
    return env, sb3, ours


def _policy_vector(ours: TRPO) -> torch.Tensor:
    return torch.cat([p.detach().reshape(-1) for p in ours.pi.parameters()])


def _sb3_policy_vector(sb3) -> torch.Tensor:
    """SB3's actor parameters in our order (log_std, trunk.0, trunk.2, out)."""
    pol = sb3.policy
    mods = [pol.mlp_extractor.policy_net[0], pol.mlp_extractor.policy_net[2], pol.action_net]
    parts = [pol.log_std.detach().reshape(-1)]
    for m in mods:
        parts += [m.weight.detach().reshape(-1), m.bias.detach().reshape(-1)]
    return torch.cat(parts)


def _train_sb3(sb3, data: dict[str, np.ndarray], monkeypatch, zero_cg_start: bool = True) -> None:
    """Fill SB3's rollout buffer with ``data`` (values/log-probs from its current policy) and run train()."""
    fill_buffer(sb3, data)  # then SB3's minibatch permutation (a single full-batch minibatch here)
    with monkeypatch.context() as mp:
        if zero_cg_start:  # sb3_contrib.common.utils.conjugate_gradient_solver starts at 1e-4 * randn_like(b)
            mp.setattr(torch, "randn_like", torch.zeros_like)
        sb3.train()


@pytest.mark.parametrize("env_id,target_kl", [("Hopper-v5", 0.01), ("InvertedPendulum-v5", 0.02)])
def test_update_matches_sb3_contrib_train(env_id, target_kl, monkeypatch):
    """Policy (incl. log_std) and value net after one update equal SB3's to float32 rounding."""
    env, sb3, ours = _make(env_id, target_kl)
    data = rollout(env, ours, T)
    theta0 = _policy_vector(ours)
    vf0 = [p.detach().clone() for p in ours.vf.parameters()]
    _train_sb3(sb3, data, monkeypatch)
    m = ours.update(our_batch(data))

    assert sb3.logger.name_to_value["train/is_line_search_success"] == 1.0
    assert m["step_accepted"] == 1.0 and m["linesearch_steps"] == 1.0  # both take the full step
    step = _policy_vector(ours) - theta0
    assert float(step.abs().max()) > 1e-2  # a real step, far above the tolerance
    torch.testing.assert_close(_policy_vector(ours), _sb3_policy_vector(sb3), rtol=0, atol=1e-5)
    torch.testing.assert_close(ours.pi.log_std.detach(), sb3.policy.log_std.detach(), rtol=0, atol=1e-6)
    for mine, theirs in linear_pairs(ours, sb3):
        torch.testing.assert_close(mine.weight, theirs.weight, rtol=0, atol=1e-5)
        torch.testing.assert_close(mine.bias, theirs.bias, rtol=0, atol=1e-5)
    vf_moved = [float((p.detach() - q).abs().max()) for p, q in zip(ours.vf.parameters(), vf0, strict=True)]
    assert max(vf_moved) > 1e-4  # the value fit changed the net: its equality above is not vacuous
    assert m["explained_variance"] == pytest.approx(sb3.logger.name_to_value["train/explained_variance"],
                                                    abs=1e-5)


def test_sb3_contrib_kl_is_reverse_direction_and_mean_over_action_dimensions():
    """SB3's ``kl_divergence(new, old).mean()`` is our ``gaussian_kl(new, old).mean() / A``: reverse
    direction, mean over action dimensions; not our KL(old || new) summed over them."""
    from stable_baselines3.common.distributions import DiagGaussianDistribution, kl_divergence

    g = torch.Generator().manual_seed(0)
    b, a = 64, 3
    m0, m1 = torch.randn(b, a, generator=g), torch.randn(b, a, generator=g)
    s0, s1 = 0.3 * torch.randn(a, generator=g), 0.3 * torch.randn(a, generator=g)
    old = DiagGaussianDistribution(a).proba_distribution(m0, s0)
    new = DiagGaussianDistribution(a).proba_distribution(m1, s1)
    sb3_kl = float(kl_divergence(new, old).mean())
    reverse = float(gaussian_kl(m1, s1.expand(b, a), m0, s0.expand(b, a)).mean())
    forward = float(gaussian_kl(m0, s0.expand(b, a), m1, s1.expand(b, a)).mean())
    assert sb3_kl == pytest.approx(reverse / a, rel=1e-5)
    assert abs(forward - reverse) > 0.05 * reverse  # the directions genuinely differ away from theta_old


def test_kl_direction_makes_our_line_search_back_off_where_sb3_accepts(monkeypatch):
    """Same full step; where the policy's std shrinks, KL(old || new) > KL(new || old). SB3 accepts the full
    step (its KL is below target_kl) while ours exceeds max_kl there and takes the next fraction (0.5),
    exactly half of SB3's step."""
    target_kl = 0.05
    env, sb3, ours = _make("InvertedPendulum-v5", target_kl, backtrack=0.5)
    data = rollout(env, ours, T)
    theta0 = _policy_vector(ours)
    obs = torch.as_tensor(data["obs"], dtype=torch.float32)
    with torch.no_grad():
        m0, s0 = (x.clone() for x in ours.pi(obs))  # our policy is still the old one here
    _train_sb3(sb3, data, monkeypatch)
    with torch.no_grad():
        dist = sb3.policy.get_distribution(obs).distribution
        m1, s1 = dist.mean, dist.stddev.log()
    kl_new_old = float(gaussian_kl(m1, s1, m0, s0).mean())  # what SB3 tests (A = 1: no dimension mean)
    kl_old_new = float(gaussian_kl(m0, s0, m1, s1).mean())  # what we test
    assert sb3.logger.name_to_value["train/is_line_search_success"] == 1.0
    assert kl_new_old < target_kl < kl_old_new
    assert float(sb3.policy.log_std.detach()[0]) < float(theta0[0])  # std shrank

    m = ours.update(our_batch(data))
    assert m["step_accepted"] == 1.0 and m["linesearch_steps"] == 2.0 and m["kl"] <= target_kl
    sb3_step = _sb3_policy_vector(sb3) - theta0
    torch.testing.assert_close(_policy_vector(ours) - theta0, 0.5 * sb3_step, rtol=0, atol=1e-5)
    # with the same accepted fraction the steps would coincide: SB3 took the full step of the same direction
    assert float(sb3_step.abs().max()) > 1e-2
