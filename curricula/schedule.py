"""The schedule curriculum: the level is a function of the run's env steps, the same for every env.

Level ``i`` holds from ``steps[i]`` until ``steps[i + 1]`` (the last one for ever). With
``interpolate``, the numeric options that both level ``i`` and level ``i + 1`` set move linearly from
one to the other in between (``slope_deg`` 0 at step 0 and 45 at step 1M: 22.5 at 500k); every other
option comes from level ``i``. Episodes are not read, only ``env_step``.
"""

from __future__ import annotations

import bisect
import copy
import numbers
from collections.abc import Sequence
from typing import Any

from curricula.base import Curriculum, EpisodeRecord, check_env_index, level_value
from curricula.config import ScheduleConfig
from curricula.episodes import check_update


def _number(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


class ScheduleCurriculum(Curriculum):
    """Piecewise-constant (or piecewise-linear) levels by env step, the same for every env; see the module
    docstring. The config holds the steps, their levels and whether to interpolate; the kind draws nothing
    at random (``seed`` is unused)."""

    kind = "schedule"
    config_class = ScheduleConfig

    def _setup(self, seed: int) -> None:
        self._levels = copy.deepcopy(list(self.config.levels))
        if self.config.interpolate:  # values in between the listed ones: the per-level statistics use 10 bins
            listed = [level_value(level, self.value_key) for level in self._levels]
            self.value_bin = (max(listed) - min(listed)) / 10
        self.env_step = 0
        self._level = self._level_at(0)

    @property
    def index(self) -> int:
        """The index of the level that started last (``steps[index] <= env_step``)."""
        return bisect.bisect_right(self.config.steps, self.env_step) - 1

    def _level_at(self, env_step: int) -> dict[str, Any]:
        steps = self.config.steps
        i = bisect.bisect_right(steps, env_step) - 1
        level = copy.deepcopy(self._levels[i])
        if not self.config.interpolate or i + 1 == len(steps):
            return level
        t = (env_step - steps[i]) / (steps[i + 1] - steps[i])
        following = self._levels[i + 1]
        for key, a in level.items():
            b = following.get(key)
            if _number(a) and _number(b):
                level[key] = float(a) + t * (float(b) - float(a))
        return level

    def update(self, episodes: Sequence[EpisodeRecord], env_step: int) -> None:
        check_update(episodes, env_step, self.num_envs)
        self.env_step = int(env_step)
        self._level = self._level_at(self.env_step)

    def level_for(self, env_id: int) -> dict[str, Any]:
        check_env_index(env_id, self.num_envs)
        return copy.deepcopy(self._level)

    def all_levels(self) -> list[dict[str, Any]]:
        return copy.deepcopy(self._levels)

    def metrics(self) -> dict[str, float]:
        return {"level_index": float(self.index)}

    def state_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "num_envs": self.num_envs, "env_step": self.env_step}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        state = self._check_state(state)
        env_step = state["env_step"]
        if isinstance(env_step, bool) or not isinstance(env_step, int) or env_step < 0:
            raise ValueError(f"state: env_step {env_step!r} is outside [0, inf)")
        self.env_step = env_step
        self._level = self._level_at(env_step)
