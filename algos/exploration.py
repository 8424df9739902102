"""Exploration strategies for continuous actions, and the factory that builds one from its config.

Here: :class:`NoExploration`, :class:`GaussianExploration`, :class:`OUExploration`, the off-policy
warm-up :class:`UniformWarmup`, and :func:`make_exploration`. PolyRL lives in :mod:`algos.polyrl`;
the interface every strategy follows (order of calls, shapes, seeding) and the shared plumbing are
in :mod:`algos.exploration_base`.

Each strategy takes its config dataclass whole (:mod:`algos.config`), which has validated it; the
strategy checks only what its config cannot know (the action box, the number of envs).

References
----------
- Lillicrap et al., "Continuous control with deep reinforcement learning", ICLR 2016 (DDPG; OU noise).
- Uhlenbeck & Ornstein, "On the theory of the Brownian motion", Phys. Rev. 36, 1930.
- Fujimoto et al., "Addressing Function Approximation Error in Actor-Critic Methods", ICML 2018 (TD3:
  Gaussian noise of 0.1, uniform warm-up).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from algos import seeding
from algos.checks import check_int
from algos.config import EXPLORATION_KINDS, ExplorationConfig, GaussianNoiseConfig, OUNoiseConfig
from algos.exploration_base import Exploration, PerEnvExploration, check_policy_action, config_or_default
from algos.polyrl import PolyRLExploration

__all__ = [
    "Exploration",
    "GaussianExploration",
    "NoExploration",
    "OUExploration",
    "PolyRLExploration",
    "UniformWarmup",
    "make_exploration",
]


class NoExploration(PerEnvExploration):
    """Executes the policy action (clipped to the box). ``exploring`` is always False."""

    kind = "none"

    def action(self, policy_action: np.ndarray, obs: np.ndarray | None = None) -> np.ndarray:
        pa = check_policy_action(policy_action, self.num_envs, self.action_dim)
        self._exploring[:] = False
        return self.box.from_unit(self.box.to_unit(pa))


class GaussianExploration(PerEnvExploration):
    """Independent Gaussian action noise: ``a = clip(mu(s) + sigma * N(0, I))`` in normalized units.

    ``sigma`` is in normalized action units (0.1 = 5% of each box width), as in TD3/DDPG practice
    (Fujimoto et al. 2018 use 0.1 of max action).
    """

    kind = "gaussian"

    def __init__(self, num_envs: int, action_low: np.ndarray, action_high: np.ndarray,
                 config: GaussianNoiseConfig | None = None, seed: int = 0):
        super().__init__(num_envs, action_low, action_high, seed)
        self.config = config_or_default(config, GaussianNoiseConfig)

    def action(self, policy_action: np.ndarray, obs: np.ndarray | None = None) -> np.ndarray:
        pa = self.box.to_unit(check_policy_action(policy_action, self.num_envs, self.action_dim))
        noise = np.stack([r.standard_normal(self.action_dim) for r in self._rngs])
        sigma = self.config.sigma
        self._exploring[:] = sigma > 0.0
        return self.box.from_unit(pa + sigma * noise)


class OUExploration(PerEnvExploration):
    """Ornstein-Uhlenbeck action noise (Lillicrap et al. 2016, Sec. 7; Uhlenbeck & Ornstein 1930).

    Euler-Maruyama step per env, in normalized units, around mean 0:
    ``x <- x - theta x dt + sigma sqrt(dt) N(0, I)``, ``a = clip(mu(s) + x)``; ``x`` is reset to 0 at
    each episode start of that env. Stationary std is ``sigma / sqrt(2 theta)`` (for small dt).
    Lillicrap et al. use ``theta = 0.15, sigma = 0.2``; ``dt = 0.01`` is the default of OpenAI baselines'
    OU noise (the thesis' DDPG) and of Stable-Baselines3. ``theta * dt`` must be at most 1
    (:class:`algos.config.OUNoiseConfig` refuses more): beyond it the Euler step over-corrects (the noise
    flips sign every step, and past 2 it grows without bound).
    """

    kind = "ou"

    def __init__(self, num_envs: int, action_low: np.ndarray, action_high: np.ndarray,
                 config: OUNoiseConfig | None = None, seed: int = 0):
        super().__init__(num_envs, action_low, action_high, seed)
        self.config = config_or_default(config, OUNoiseConfig)
        self._x = np.zeros((self.num_envs, self.action_dim))

    @property
    def noise(self) -> np.ndarray:
        """(N, A) current OU state ``x`` in normalized units."""
        return self._x.copy()

    def reset(self, env_index: int) -> None:
        self._x[self._check_env(env_index)] = 0.0

    def action(self, policy_action: np.ndarray, obs: np.ndarray | None = None) -> np.ndarray:
        pa = self.box.to_unit(check_policy_action(policy_action, self.num_envs, self.action_dim))
        c = self.config
        w = np.stack([r.standard_normal(self.action_dim) for r in self._rngs])
        self._x += -c.theta * self._x * c.dt + c.sigma * math.sqrt(c.dt) * w
        self._exploring[:] = c.sigma > 0.0
        return self.box.from_unit(pa + self._x)

    def state_dict(self) -> dict[str, Any]:
        s = super().state_dict()
        s["x"] = self._x.copy()
        return s

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        self._x = np.asarray(state["x"], dtype=np.float64).copy()


class UniformWarmup(Exploration):
    """Uniformly random actions for the first ``steps`` calls, then the wrapped strategy.

    The usual off-policy warm-up (SB3's ``learning_starts`` phase; Fujimoto et al. 2018 use 10k random steps
    for TD3) that fills the replay buffer with diverse data before the actor is trusted. Warm-up actions are
    *not* flagged exploratory, so with ``exploration_buffer="separate"`` they land in B^d. The wrapped
    strategy's ``reset`` is still called at every episode start, so its per-env state stays consistent
    (PolyRL counts the warm-up's episodes in ``epsilon_n``). One generator, the stream
    ``(seed, WARMUP)``, draws every env's warm-up actions, so they depend on the number of envs; the
    wrapped strategy's generators stay untouched during the warm-up.
    """

    kind = "warmup"

    def __init__(self, inner: PerEnvExploration, steps: int, seed: int = 0):
        check_int("steps", steps, 0)
        self.inner = inner
        self.steps = int(steps)
        self.num_envs = inner.num_envs
        self.box = inner.box
        self._rng = np.random.default_rng(seeding.stream(seed, seeding.WARMUP))
        self.calls = 0
        self._exploring = np.zeros(self.num_envs, dtype=bool)

    @property
    def action_dim(self) -> int:
        return self.inner.action_dim

    @property
    def exploring(self) -> np.ndarray:
        return self._exploring.copy() if self.calls <= self.steps else self.inner.exploring

    def reset(self, env_index: int) -> None:
        self.inner.reset(env_index)

    def action(self, policy_action: np.ndarray, obs: np.ndarray | None = None) -> np.ndarray:
        self.calls += 1
        if self.calls <= self.steps:
            check_policy_action(policy_action, self.num_envs, self.action_dim)
            u = self._rng.uniform(-1.0, 1.0, size=(self.num_envs, self.action_dim))
            return self.box.from_unit(u)
        return self.inner.action(policy_action, obs)

    def reseed(self, seed: np.random.SeedSequence) -> None:
        """Fresh generators for the warm-up and the wrapped strategy."""
        own, inner = seed.spawn(2)
        self._rng = np.random.default_rng(own)
        self.inner.reseed(inner)

    def skip_calls(self, calls: int) -> None:
        """Count ``calls`` calls as made (a restarted worker's lost progress through the warm-up)."""
        self.calls += max(0, int(calls))

    def count_episodes(self, counts: Any) -> None:
        """Pass episode starts made elsewhere on to the wrapped strategy (a no-op unless it is PolyRL)."""
        self.inner.count_episodes(counts)

    def state_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "calls": self.calls, "rng": self._rng.bit_generator.state,
                "inner": self.inner.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state.get("kind") != self.kind:
            raise ValueError(f"state_dict is for kind={state.get('kind')!r}, this object is kind='warmup'")
        self.calls = int(state["calls"])
        self._rng.bit_generator.state = state["rng"]
        self.inner.load_state_dict(state["inner"])


def make_exploration(config: ExplorationConfig | None, num_envs: int, action_low: np.ndarray,
                     action_high: np.ndarray, seed: int = 0) -> Exploration:
    """Build the strategy named by ``config.kind`` from its section ``config.<kind>``.

    ``config=None`` means no exploration. With ``config.warmup_steps > 0`` the strategy is wrapped in
    :class:`UniformWarmup`. ``seed`` keys every generator (see :mod:`algos.exploration_base`).
    """
    config = ExplorationConfig() if config is None else config
    if config.kind == "none":
        inner: PerEnvExploration = NoExploration(num_envs, action_low, action_high, seed)
    elif config.kind == "gaussian":
        inner = GaussianExploration(num_envs, action_low, action_high, config.gaussian, seed)
    elif config.kind == "ou":
        inner = OUExploration(num_envs, action_low, action_high, config.ou, seed)
    elif config.kind == "polyrl":
        inner = PolyRLExploration(num_envs, action_low, action_high, config.polyrl, seed)
    else:  # ExplorationConfig refuses other kinds; this guards a kind added there but not here
        raise ValueError(f"kind: {config.kind!r} is not one of {', '.join(map(repr, EXPLORATION_KINDS))}")
    return UniformWarmup(inner, config.warmup_steps, seed) if config.warmup_steps > 0 else inner
