"""Fault injection for the fault-tolerance tests: real MuJoCo physics driven into a non-finite state.

``gymnasium.make("tests.cluster.fault_envs:NaNAnt-v0", blowup_step=30)`` imports this module (also inside
Ray worker processes, whose working directory is the repository root) and builds the real
``climb/AntFlat-v0`` env wrapped in :class:`InjectNaN`, which writes NaN into the simulator's joint
velocities at step ``blowup_step`` of every episode. MuJoCo then flags the bad state (and silently resets
it); the climb env detects that and ends the episode with ``info["unstable"] = True``. Nothing here fakes
the detection or the reset: only the cause of the instability is injected.
"""

from __future__ import annotations

import gymnasium
import numpy as np


class InjectNaN(gymnasium.Wrapper):
    """Set ``data.qvel`` to NaN before the ``blowup_step``-th step of each episode (1-based)."""

    def __init__(self, env: gymnasium.Env, blowup_step: int):
        super().__init__(env)
        if blowup_step < 1:
            raise ValueError(f"blowup_step must be >= 1, got {blowup_step}")
        self.blowup_step = int(blowup_step)
        self._t = 0

    def reset(self, **kwargs):
        self._t = 0
        return self.env.reset(**kwargs)

    def step(self, action):
        self._t += 1
        if self._t == self.blowup_step:
            self.env.unwrapped.data.qvel[:] = np.nan
        return self.env.step(action)


def make_nan_ant(blowup_step: int = 30, **kwargs) -> gymnasium.Env:
    import climb  # noqa: F401  (registers climb/AntFlat-v0)

    return InjectNaN(gymnasium.make("climb/AntFlat-v0", **kwargs), blowup_step)


if "NaNAnt-v0" not in gymnasium.registry:
    gymnasium.register(id="NaNAnt-v0", entry_point=make_nan_ant)


class RejectLevelsLater(gymnasium.Wrapper):
    """Accept reset options for the first ``accept_resets`` resets, then refuse every one: a level that the
    check before the run (one fresh env) cannot catch."""

    def __init__(self, env: gymnasium.Env, accept_resets: int):
        super().__init__(env)
        self.accept_resets = int(accept_resets)
        self._resets = 0

    def reset(self, *, seed=None, options=None):
        self._resets += 1
        if options and self._resets > self.accept_resets:
            raise ValueError(f"this env refuses {sorted(options)} after {self.accept_resets} resets")
        return self.env.reset(seed=seed)


def make_rejecting_pendulum(accept_resets: int = 2, **kwargs) -> gymnasium.Env:
    return RejectLevelsLater(gymnasium.make("Pendulum-v1", **kwargs), accept_resets)


if "RejectLevelsLater-v0" not in gymnasium.registry:
    gymnasium.register(id="RejectLevelsLater-v0", entry_point=make_rejecting_pendulum)
