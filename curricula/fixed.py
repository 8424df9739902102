"""The fixed-level curriculum: every env always gets the same reset options."""

from __future__ import annotations

import copy
from collections.abc import Sequence
from typing import Any

from curricula.base import Curriculum, EpisodeRecord, check_env_index
from curricula.config import FixedConfig


class FixedLevel(Curriculum):
    """Always the same level, e.g. ``{"slope_deg": 9.0}`` for the thesis' 9 degree slope (section 4.6);
    ``{}`` leaves every env on its own course. It still counts the episodes it has seen, so that the
    count survives a checkpoint round trip."""

    kind = "fixed"
    config_class = FixedConfig

    def _setup(self, seed: int) -> None:
        self._level = copy.deepcopy(self.config.level)
        self.episodes_seen = 0

    def update(self, episodes: Sequence[EpisodeRecord], env_step: int) -> None:
        self.episodes_seen += len(episodes)

    def level_for(self, env_id: int) -> dict[str, Any]:
        check_env_index(env_id, self.num_envs)
        return copy.deepcopy(self._level)

    def all_levels(self) -> list[dict[str, Any]]:
        return [copy.deepcopy(self._level)]

    def state_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "num_envs": self.num_envs, "level": copy.deepcopy(self._level),
                "episodes_seen": self.episodes_seen}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        state = self._check_state(state)
        self._level = state["level"]
        self.episodes_seen = int(state["episodes_seen"])
