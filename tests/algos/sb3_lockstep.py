"""What the TRPO and PPO lockstep tests against (sb3-contrib's / SB3's) ``train()`` share: the layer pairs
of our networks and SB3's ``MlpPolicy``, one on-policy rollout of the shared Gaussian policy, SB3's rollout
buffer filled with it, and the same transitions as our batch."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from algos.storage import TransitionBatch


def linear_pairs(ours, sb3) -> list[tuple[nn.Linear, nn.Linear]]:
    """(our layer, SB3's layer): policy trunk + mean head, then value trunk + head (two hidden layers)."""
    pol = sb3.policy
    pi, vf = pol.mlp_extractor.policy_net, pol.mlp_extractor.value_net
    return [
        (ours.pi.net.trunk[0], pi[0]), (ours.pi.net.trunk[2], pi[2]), (ours.pi.net.out, pol.action_net),
        (ours.vf.net.trunk[0], vf[0]), (ours.vf.net.trunk[2], vf[2]), (ours.vf.net.out, pol.value_net),
    ]


def copy_weights(ours, sb3) -> None:
    """SB3's weights into ours, after giving SB3's log_std distinct values (not its all-zero init)."""
    pol = sb3.policy
    with torch.no_grad():
        pol.log_std.copy_(torch.linspace(-0.3, 0.2, pol.log_std.shape[0]))
        for a, b in linear_pairs(ours, sb3):
            a.weight.copy_(b.weight)
            a.bias.copy_(b.bias)
        ours.pi.log_std.copy_(pol.log_std)


def rollout(env: gym.Env, ours, steps: int, seed: int = 0) -> dict[str, np.ndarray]:
    """``steps`` steps of the shared Gaussian policy: unclipped samples, clipped executed actions, reset at
    ends; real terminations only (at least one), no time-limit truncation."""
    rng = np.random.default_rng(seed)
    low, high = env.action_space.low, env.action_space.high
    keys = ("obs", "raw", "actions", "rewards", "next_obs", "terminated", "truncated")
    out: dict[str, list] = {k: [] for k in keys}
    o, _ = env.reset(seed=seed)
    for _ in range(steps):
        with torch.no_grad():
            mean, log_std = ours.pi(torch.as_tensor(o, dtype=torch.float32)[None])
        raw = (mean[0].numpy() + np.exp(log_std[0].detach().numpy()) * rng.standard_normal(mean.shape[1]))
        raw = raw.astype(np.float32)
        act = np.clip(raw, low, high)
        o2, r, term, trunc, _ = env.step(act)
        for k, v in zip(keys, (o, raw, act, r, o2, term, trunc), strict=True):
            out[k].append(v)
        o = o2
        if term or trunc:
            o, _ = env.reset()
    data = {k: np.asarray(v) for k, v in out.items()}
    assert not data["truncated"].any() and data["terminated"].any()  # real ends only, at least one
    return data


def fill_buffer(sb3, data: dict[str, np.ndarray]) -> None:
    """SB3's rollout buffer holds ``data`` (values / log-probs from its current policy), returns and
    advantages computed; then ``np.random.seed(0)`` for its minibatch permutations."""
    pol, buf = sb3.policy, sb3.rollout_buffer
    obs = torch.as_tensor(data["obs"], dtype=torch.float32)
    starts = np.concatenate([[True], data["terminated"][:-1]]).astype(np.float32)
    with torch.no_grad():
        values, log_probs, _ = pol.evaluate_actions(obs, torch.as_tensor(data["raw"]))
        last_value = pol.predict_values(torch.as_tensor(data["next_obs"][-1:], dtype=torch.float32))
    buf.reset()
    for t in range(len(data["obs"])):
        buf.add(data["obs"][t][None], data["raw"][t][None], np.float32(data["rewards"][t])[None],
                starts[t][None], values[t : t + 1], log_probs[t : t + 1])
    buf.compute_returns_and_advantage(last_values=last_value, dones=data["terminated"][-1:])
    np.random.seed(0)


def our_batch(data: dict[str, np.ndarray]) -> TransitionBatch:
    """The same transitions as one env's (T, 1) batch, the unclipped samples as ``raw_actions``."""
    t = len(data["obs"])
    return TransitionBatch(
        obs=data["obs"][:, None], actions=data["actions"][:, None], rewards=data["rewards"][:, None],
        next_obs=data["next_obs"][:, None], terminated=data["terminated"][:, None],
        truncated=data["truncated"][:, None], exploratory=np.zeros((t, 1), bool),
        raw_actions=data["raw"][:, None],
    )
