"""What every exploration strategy is, and the plumbing the per-env strategies share.

A leaf module: :mod:`algos.exploration` (Gaussian, OU, warm-up, the factory) and :mod:`algos.polyrl`
both build on it, and it imports neither.

One exploration object serves the N environments of a collector and keeps per-env state. Order of
calls, as :class:`algos.collector.Collector` and the rollout worker make them:

1. ``reset(i)`` at every episode start of env ``i`` (its first one included);
2. ``action(policy_action, obs)`` once per step for all N envs, then ``exploring`` says which of the
   returned actions came from exploration (the collector routes those transitions);
3. ``state_dict()`` / ``load_state_dict()`` around a checkpoint; after a worker restart
   ``skip_calls`` and ``count_episodes`` account for the progress lost since that checkpoint, then
   ``reseed`` gives fresh generators.

Strategies work in the normalized action space ``[-1, 1]^A`` and map to the env's box
``[low, high]`` only at the boundary (:class:`ActionBox`), so the same parameters mean the same
thing for any action scaling. Env ``i``'s generator is the named stream
``seeding.stream(seed, seeding.EXPLORATION, i)``: it draws the same numbers whatever the other envs
do, and no global generator is touched.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

from algos import seeding

__all__ = [
    "ActionBox",
    "Exploration",
    "PerEnvExploration",
    "check_policy_action",
    "config_or_default",
    "env_generators",
]


@runtime_checkable
class Exploration(Protocol):
    """The interface of an exploration strategy. Shapes: N envs, A action dimensions.

    ``skip_calls`` and ``count_episodes`` are optional for a strategy: a class that subclasses this
    protocol inherits their no-op defaults, so callers call them without asking.
    """

    num_envs: int
    """Number of environments N."""

    @property
    def exploring(self) -> np.ndarray:
        """(N,) bool: which actions of the last :meth:`action` call came from exploration."""
        ...

    def reset(self, env_index: int) -> None:
        """Episode start of env ``env_index``."""
        ...

    def action(self, policy_action: np.ndarray, obs: np.ndarray | None = None) -> np.ndarray:
        """``policy_action`` (N, A) in box units, ``obs`` (N, D) raw observations at which the actions
        are taken (or None) -> executed actions (N, A), always inside the box."""
        ...

    def reseed(self, seed: np.random.SeedSequence) -> None:
        """Replace every generator by fresh ones spawned from ``seed`` (a restarted worker must not
        replay its first start's numbers); the rest of the state is kept."""
        ...

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to resume exactly, generator states included."""
        ...

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` returned."""
        ...

    def skip_calls(self, calls: int) -> None:
        """Count ``calls`` :meth:`action` calls as made elsewhere (a restarted worker's lost steps)."""

    def count_episodes(self, counts: Any) -> None:
        """Count episode starts made elsewhere, (N,) ints >= 0 per env."""


def _check_box(action_low: np.ndarray, action_high: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    low = np.asarray(action_low, dtype=np.float64).reshape(-1)
    high = np.asarray(action_high, dtype=np.float64).reshape(-1)
    if low.shape != high.shape or low.size == 0:
        raise ValueError(
            f"action_low/action_high must have the same non-empty shape, got {low.shape} {high.shape}"
        )
    if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high)) and np.all(high > low)):
        raise ValueError(f"action box must be finite with high > low, got low={low} high={high}")
    return low, high


class ActionBox:
    """Affine map between the env box ``[low, high]`` and the normalized box ``[-1, 1]^A``."""

    def __init__(self, action_low: np.ndarray, action_high: np.ndarray):
        self.low, self.high = _check_box(action_low, action_high)
        self.half = 0.5 * (self.high - self.low)
        self.mid = 0.5 * (self.high + self.low)

    @property
    def dim(self) -> int:
        return int(self.low.shape[0])

    def to_unit(self, a: np.ndarray) -> np.ndarray:
        return (np.asarray(a, dtype=np.float64) - self.mid) / self.half

    def from_unit(self, u: np.ndarray) -> np.ndarray:
        # Clip after mapping as well: float rounding of mid + half * 1 may exceed high by one ulp.
        return np.clip(self.mid + self.half * np.clip(u, -1.0, 1.0), self.low, self.high)


def env_generators(seed: int, num_envs: int) -> list[np.random.Generator]:
    """One generator per env, env ``i`` on the stream ``(seed, EXPLORATION, i)``."""
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be a non-negative int, got {seed!r}")
    return [np.random.default_rng(seeding.stream(seed, seeding.EXPLORATION, i)) for i in range(num_envs)]


def check_policy_action(pa: np.ndarray, num_envs: int, dim: int) -> np.ndarray:
    """``pa`` as a float64 array, which must have shape (num_envs, dim)."""
    pa = np.asarray(pa, dtype=np.float64)
    if pa.shape != (num_envs, dim):
        raise ValueError(f"policy_action must have shape ({num_envs}, {dim}), got {pa.shape}")
    return pa


def config_or_default(config: Any, cls: type) -> Any:
    """``config``, or ``cls()`` for None. A config of another class is a programming error (the
    values themselves were validated when ``config`` was built)."""
    if config is None:
        return cls()
    if not isinstance(config, cls):
        raise TypeError(f"config must be a {cls.__name__}, got {type(config).__name__}")
    return config


def _check_num_envs(num_envs: int) -> int:
    if isinstance(num_envs, bool) or not isinstance(num_envs, int | np.integer) or num_envs < 1:
        raise ValueError(f"num_envs must be an int >= 1, got {num_envs!r}")
    return int(num_envs)


class PerEnvExploration(Exploration):
    """Shared plumbing of the strategies with one generator per env: the box map, the generators,
    the ``exploring`` flags, and their part of ``state_dict``. Subclasses implement :meth:`action`
    and extend :meth:`reset`, :meth:`state_dict` and :meth:`load_state_dict` where they keep state.
    """

    kind = "base"

    def __init__(self, num_envs: int, action_low: np.ndarray, action_high: np.ndarray, seed: int = 0):
        self.num_envs = _check_num_envs(num_envs)
        self.box = ActionBox(action_low, action_high)
        self._rngs = env_generators(seed, self.num_envs)
        self._exploring = np.zeros(self.num_envs, dtype=bool)

    @property
    def action_dim(self) -> int:
        return self.box.dim

    @property
    def exploring(self) -> np.ndarray:
        """(N,) bool: which actions of the last :meth:`action` call came from exploration."""
        return self._exploring.copy()

    def _check_env(self, env_index: int) -> int:
        if not 0 <= int(env_index) < self.num_envs:
            raise ValueError(f"env_index must be in [0, {self.num_envs - 1}], got {env_index}")
        return int(env_index)

    def reset(self, env_index: int) -> None:
        self._check_env(env_index)

    def action(self, policy_action: np.ndarray, obs: np.ndarray | None = None) -> np.ndarray:
        raise NotImplementedError

    def reseed(self, seed: np.random.SeedSequence) -> None:
        self._rngs = [np.random.default_rng(s) for s in seed.spawn(self.num_envs)]

    def state_dict(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "num_envs": self.num_envs,
            "rng": [r.bit_generator.state for r in self._rngs],
            "exploring": self._exploring.copy(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state.get("kind") != self.kind or int(state.get("num_envs", -1)) != self.num_envs:
            raise ValueError(
                f"state_dict is for kind={state.get('kind')!r} num_envs={state.get('num_envs')}, "
                f"this object is kind={self.kind!r} num_envs={self.num_envs}"
            )
        for r, s in zip(self._rngs, state["rng"], strict=True):
            r.bit_generator.state = s
        self._exploring = np.asarray(state["exploring"], dtype=bool).copy()
