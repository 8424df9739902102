"""PPO lockstep against Stable-Baselines3's ``PPO.train()``: same weights, same batch, same minibatch order,
the same update (several epochs of minibatch Adam steps) to float32 rounding.

Both learners start from identical weights (ours copied from SB3's ``MlpPolicy``, separate policy and value
networks) and get the identical on-policy batch (a short rollout of that policy, real terminations only):
SB3's rollout buffer is filled directly and ``compute_returns_and_advantage`` + ``train()`` run; ours gets the
same transitions as a :class:`~algos.storage.TransitionBatch` (unclipped Gaussian samples as
``raw_actions``, which is what SB3's buffer stores too).

Matched settings: SB3 has no observation or return normalization inside PPO (``VecNormalize`` does that
outside), so both are off here; SB3 draws its minibatch permutations from NumPy's global generator, so our
learner's generator is swapped for a ``RandomState`` with the same seed (one ``permutation(B)`` per epoch in
both); value clipping is off (SB3 clips the value itself, ours takes the larger of the two losses, as
baselines, CleanRL and rsl_rl do).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import stable_baselines3  # a dev extra, installed by `make test`: missing, this module fails (never skips)
import torch
from torch import nn

from algos.config import NetConfig, PPOConfig
from algos.ppo import PPO
from tests.algos.sb3_lockstep import copy_weights, fill_buffer, linear_pairs, our_batch, rollout

torch.set_num_threads(1)

T = 256  # transitions in the batch (one env)
HIDDEN = (16, 16)


def _make(env_id: str, **settings):
    """SB3 PPO and our PPO with identical weights and matched ``settings`` (our PPOConfig names)."""
    from stable_baselines3.common.logger import Logger

    s = {"minibatch_size": 64, "n_epochs": 3, "learning_rate": 1e-3, "clip_range": 0.2, "ent_coef": 0.01,
         "vf_coef": 0.5, "max_grad_norm": 0.5, "target_kl": 0.0, **settings}
    env = gym.make(env_id)
    act_dim = env.action_space.shape[0]
    sb3 = stable_baselines3.PPO(
        "MlpPolicy", env, n_steps=T, batch_size=s["minibatch_size"], n_epochs=s["n_epochs"],
        learning_rate=s["learning_rate"], gamma=0.99, gae_lambda=0.95, clip_range=s["clip_range"],
        clip_range_vf=None, normalize_advantage=True, ent_coef=s["ent_coef"], vf_coef=s["vf_coef"],
        max_grad_norm=s["max_grad_norm"], target_kl=s["target_kl"] or None, seed=0, device="cpu",
        policy_kwargs={"net_arch": {"pi": list(HIDDEN), "vf": list(HIDDEN)}, "activation_fn": nn.Tanh},
    )
    sb3.set_logger(Logger(folder=None, output_formats=[]))
    net = NetConfig(HIDDEN, activation="tanh")
    cfg = PPOConfig(policy_net=net, value_net=net, gamma=0.99, gae_lambda=0.95,
                    normalize_advantages="minibatch", normalize_observations=False, normalize_values=False,
                    clip_range_vf=0.0, adam_eps=1e-5, **s)
    low, high = env.action_space.low, env.action_space.high
    ours = PPO(env.observation_space.shape[0], act_dim, low, high, cfg, seed=0)
    copy_weights(ours, sb3)
    ours.rng = np.random.RandomState(0)  # SB3's minibatch order: np.random.seed(0) before its train()
    return env, sb3, ours


def _train_sb3(sb3, data: dict[str, np.ndarray]) -> None:
    fill_buffer(sb3, data)
    sb3.train()


def _assert_same_networks(ours: PPO, sb3, atol: float) -> None:
    for mine, theirs in linear_pairs(ours, sb3):
        torch.testing.assert_close(mine.weight, theirs.weight, rtol=0, atol=atol)
        torch.testing.assert_close(mine.bias, theirs.bias, rtol=0, atol=atol)
    torch.testing.assert_close(ours.pi.log_std.detach(), sb3.policy.log_std.detach(), rtol=0, atol=atol)


@pytest.mark.parametrize("env_id", ["Hopper-v5", "InvertedPendulum-v5"])
def test_update_matches_sb3_train(env_id):
    """Policy (log_std included) and value net after 3 epochs x 4 minibatch steps equal SB3's, and so do the
    losses, clip fraction and explained variance it logs."""
    env, sb3, ours = _make(env_id, clip_range=0.05, learning_rate=3e-3)  # steps large enough to clip
    data = rollout(env, ours, T)
    before = [p.detach().clone() for p in ours.modules.parameters()]
    _train_sb3(sb3, data)
    m = ours.update(our_batch(data))
    assert m["epochs"] == 3 and m["gradient_steps"] == 12
    moved = max(float((p.detach() - q).abs().max()) for p, q in zip(ours.modules.parameters(), before,
                                                                     strict=True))
    assert moved > 1e-3  # a real update, far above the tolerance
    _assert_same_networks(ours, sb3, atol=2e-5)
    logged = sb3.logger.name_to_value
    assert m["policy_loss"] == pytest.approx(logged["train/policy_gradient_loss"], abs=1e-5)
    assert m["value_loss"] == pytest.approx(logged["train/value_loss"], rel=1e-4)
    assert m["entropy"] == pytest.approx(-logged["train/entropy_loss"], abs=1e-5)
    assert m["clip_fraction"] == pytest.approx(logged["train/clip_fraction"], abs=1e-6)
    assert m["explained_variance"] == pytest.approx(logged["train/explained_variance"], abs=1e-5)
    assert logged["train/clip_fraction"] > 0  # the clip was exercised, not only the plain ratio


def test_target_kl_stops_both_at_the_same_minibatch():
    """SB3's early stop: the first minibatch has ratio 1 (KL 0) and steps; the second, after that step, is
    above 1.5 x a tiny target_kl, so both stop before stepping on it: one step each, the same networks."""
    env, sb3, ours = _make("InvertedPendulum-v5", target_kl=1e-6)
    data = rollout(env, ours, T)
    _train_sb3(sb3, data)
    m = ours.update(our_batch(data))
    assert m["gradient_steps"] == 1 and m["epochs"] == 1 and sb3._n_updates == 1
    _assert_same_networks(ours, sb3, atol=1e-6)
