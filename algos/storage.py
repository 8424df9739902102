"""Transition storage: the collector's batch format and the off-policy replay ring buffer.

One batch format serves both algorithms (see the interface contract):

=============  ===============  =======  ===================================================
field          shape            dtype    meaning
=============  ===============  =======  ===================================================
obs            (T, N, D)        float32  raw (unnormalized) observation s_t
actions        (T, N, A)        float32  action as executed (inside the action box)
rewards        (T, N)           float32  r_t
next_obs       (T, N, D)        float32  true s_{t+1}, also at termination/truncation
                                         (before any auto-reset)
terminated     (T, N)           bool     s_{t+1} is terminal (no bootstrap)
truncated      (T, N)           bool     time limit hit (bootstrap from V/Q(s_{t+1}))
exploratory    (T, N)           bool     action came from an exploration chain (PolyRL)
raw_actions    (T, N, A)|None   float32  policy output before exploration and clipping
                                         (a Gaussian policy's unclipped sample, for log-probs)
=============  ===============  =======  ===================================================

T = steps per env, N = envs. Termination and truncation are kept apart so that returns
bootstrap at time limits and not at real ends (Pardo et al. 2018, "Time Limits in Reinforcement
Learning").
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

_FIELD_DTYPES = {
    "obs": np.float32,
    "actions": np.float32,
    "rewards": np.float32,
    "next_obs": np.float32,
    "terminated": np.bool_,
    "truncated": np.bool_,
    "exploratory": np.bool_,
    "raw_actions": np.float32,
}


@dataclass
class TransitionBatch:
    """A (T, N) block of transitions from N envs over T steps; see the module table."""

    obs: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    next_obs: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    exploratory: np.ndarray
    raw_actions: np.ndarray | None = None

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if v is None:
                continue
            setattr(self, f.name, np.asarray(v, dtype=_FIELD_DTYPES[f.name]))
        if self.obs.ndim != 3:
            raise ValueError(f"obs must have shape (T, N, D), got {self.obs.shape}")
        t, n = self.obs.shape[:2]
        expect = {
            "next_obs": self.obs.shape,
            "rewards": (t, n),
            "terminated": (t, n),
            "truncated": (t, n),
            "exploratory": (t, n),
        }
        for name, shape in expect.items():
            if getattr(self, name).shape != shape:
                raise ValueError(f"{name} shape {getattr(self, name).shape} != expected {shape}")
        if self.actions.ndim != 3 or self.actions.shape[:2] != (t, n):
            raise ValueError(f"actions must have shape ({t}, {n}, A), got {self.actions.shape}")
        if self.raw_actions is not None and self.raw_actions.shape != self.actions.shape:
            raise ValueError(
                f"raw_actions shape {self.raw_actions.shape} != actions shape {self.actions.shape}"
            )

    @classmethod
    def zeros(cls, num_steps: int, num_envs: int, obs_dim: int, act_dim: int) -> TransitionBatch:
        """A (T, N) batch of zeros (``raw_actions`` included) for a collector to fill in place."""
        t, n = num_steps, num_envs
        return cls(
            obs=np.zeros((t, n, obs_dim), np.float32),
            actions=np.zeros((t, n, act_dim), np.float32),
            rewards=np.zeros((t, n), np.float32),
            next_obs=np.zeros((t, n, obs_dim), np.float32),
            terminated=np.zeros((t, n), np.bool_),
            truncated=np.zeros((t, n), np.bool_),
            exploratory=np.zeros((t, n), np.bool_),
            raw_actions=np.zeros((t, n, act_dim), np.float32),
        )

    @property
    def num_steps(self) -> int:
        """T."""
        return int(self.obs.shape[0])

    @property
    def num_envs(self) -> int:
        """N."""
        return int(self.obs.shape[1])

    @property
    def obs_dim(self) -> int:
        return int(self.obs.shape[2])

    @property
    def act_dim(self) -> int:
        return int(self.actions.shape[2])

    def __len__(self) -> int:
        """Number of transitions, T * N."""
        return self.num_steps * self.num_envs

    @property
    def dones(self) -> np.ndarray:
        """terminated | truncated, (T, N): the episode ended after this transition."""
        return self.terminated | self.truncated

    def flatten(self) -> dict[str, np.ndarray]:
        """Arrays reshaped to (T * N, ...) (time-major), for off-policy storage.

        ``raw_actions`` is included only when present.
        """
        out: dict[str, np.ndarray] = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if v is not None:
                out[f.name] = v.reshape((len(self), *v.shape[2:]))
        return out

    @staticmethod
    def concatenate(batches: list[TransitionBatch]) -> TransitionBatch:
        """Join batches of equal T along the env axis (e.g. several workers' batches).

        Raises ValueError when T differs or when only some batches carry ``raw_actions``.
        """
        if not batches:
            raise ValueError("batches must be a non-empty list")
        ts = {b.num_steps for b in batches}
        if len(ts) != 1:
            raise ValueError(f"cannot concatenate batches with different num_steps {sorted(ts)}")
        has_raw = {b.raw_actions is not None for b in batches}
        if len(has_raw) != 1:
            raise ValueError("either all or none of the batches must carry raw_actions")
        kw = {}
        for f in fields(TransitionBatch):
            vals = [getattr(b, f.name) for b in batches]
            kw[f.name] = None if vals[0] is None else np.concatenate(vals, axis=1)
        return TransitionBatch(**kw)


class ReplayBuffer:
    """Fixed-capacity ring buffer of transitions (NumPy), uniform sampling with its own generator.

    Stores obs, actions, rewards, next_obs, terminated, truncated and exploratory separately, so a
    DDPG target is ``r + gamma * (1 - terminated) * Q'(s', mu'(s'))``: a time-limit truncation
    still bootstraps.

    Args:
        capacity: maximum number of transitions; the oldest are overwritten.
        obs_dim, act_dim: D, A.
        seed: seed of the sampling generator (an int or a ``SeedSequence``; no global RNG).
    """

    _KEYS = ("obs", "actions", "rewards", "next_obs", "terminated", "truncated", "exploratory")

    def __init__(self, capacity: int, obs_dim: int, act_dim: int,
                 seed: int | np.random.SeedSequence = 0) -> None:
        for name, v in (("capacity", capacity), ("obs_dim", obs_dim), ("act_dim", act_dim)):
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 1:
                raise ValueError(f"{name}={v!r} must be an integer >= 1")
        self.capacity = int(capacity)
        self.obs_dim, self.act_dim = int(obs_dim), int(act_dim)
        c = self.capacity
        self.obs = np.zeros((c, obs_dim), np.float32)
        self.actions = np.zeros((c, act_dim), np.float32)
        self.rewards = np.zeros((c,), np.float32)
        self.next_obs = np.zeros((c, obs_dim), np.float32)
        self.terminated = np.zeros((c,), np.bool_)
        self.truncated = np.zeros((c,), np.bool_)
        self.exploratory = np.zeros((c,), np.bool_)
        self.pos = 0  # next write index
        self.size = 0
        self.total_added = 0
        self.rng = np.random.default_rng(seed)

    def __len__(self) -> int:
        return self.size

    def add(self, batch: TransitionBatch | dict[str, np.ndarray]) -> None:
        """Append a TransitionBatch (flattened time-major) or a dict of flat (B, ...) arrays.

        The dict needs obs, actions, rewards, next_obs, terminated, truncated; exploratory
        defaults to False.
        """
        data = batch.flatten() if isinstance(batch, TransitionBatch) else dict(batch)
        n = int(np.asarray(data["obs"]).shape[0])
        if "exploratory" not in data:
            data["exploratory"] = np.zeros(n, np.bool_)
        for k in self._KEYS:
            if np.asarray(data[k]).shape[0] != n:
                raise ValueError(f"{k} has {np.asarray(data[k]).shape[0]} rows, obs has {n}")
        if n == 0:
            return
        if n > self.capacity:  # only the newest `capacity` rows can survive anyway
            data = {k: np.asarray(data[k])[n - self.capacity :] for k in self._KEYS}
            self.total_added += n - self.capacity
            n = self.capacity
        idx = (self.pos + np.arange(n)) % self.capacity
        for k in self._KEYS:
            getattr(self, k)[idx] = np.asarray(data[k]).reshape(getattr(self, k)[idx].shape)
        self.pos = int((self.pos + n) % self.capacity)
        self.size = min(self.size + n, self.capacity)
        self.total_added += n

    def sample(self, batch_size: int, keys: tuple[str, ...] | None = None) -> dict[str, np.ndarray]:
        """Uniformly sample ``batch_size`` stored transitions (with replacement): dict of (B, ...).

        ``keys``: only these fields (default: all seven). Each array is one gather from the ring buffer
        (``np.take``, a fresh array the caller owns); the rows drawn do not depend on ``keys``.
        """
        if self.size == 0:
            raise ValueError("cannot sample from an empty ReplayBuffer")
        if isinstance(batch_size, bool) or not isinstance(batch_size, int | np.integer) or batch_size < 1:
            raise ValueError(f"batch_size={batch_size!r} must be an integer >= 1")
        if keys is None:
            keys = self._KEYS
        else:
            unknown = [k for k in keys if k not in self._KEYS]
            if unknown:
                raise ValueError(f"unknown ReplayBuffer keys {unknown}; known: {list(self._KEYS)}")
        idx = self.rng.integers(0, self.size, size=int(batch_size))
        return {k: np.take(getattr(self, k), idx, axis=0) for k in keys}

    def state_dict(self, include_data: bool = True) -> dict:
        """Counters, generator state and (by default) the stored transitions, for exact resume."""
        state: dict = {
            "capacity": self.capacity,
            "pos": self.pos,
            "size": self.size,
            "total_added": self.total_added,
            "rng": self.rng.bit_generator.state,
        }
        if include_data:
            for k in self._KEYS:
                state[k] = getattr(self, k)[: self.size].copy()
        return state

    def load_state_dict(self, state: dict) -> None:
        """Restore from :meth:`state_dict`; capacity must match."""
        if int(state["capacity"]) != self.capacity:
            raise ValueError(f"replay capacity {state['capacity']} != this buffer's {self.capacity}")
        self.rng.bit_generator.state = state["rng"]
        self.total_added = int(state["total_added"])
        if "obs" in state:
            size = int(state["size"])
            for k in self._KEYS:
                getattr(self, k)[:size] = state[k]
            self.size, self.pos = size, int(state["pos"])
        else:  # counters only: the data is gone, start empty
            self.size, self.pos = 0, 0
