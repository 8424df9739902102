"""The threshold curriculum: one level for all envs, advanced through an ordered list.

Rules, in the order ``update`` applies them to each episode:

1. Only an episode that ran *at the current level* (its ``level`` record equals it) counts; an episode
   that started before the last change says nothing about the new level.
2. Its statistic (``success``: 1 or 0; ``progress``: the fraction of the course) joins a window of the
   last ``window`` such episodes.
3. When the window is full: mean >= ``promote`` moves to the next level (unless at the last one, which
   is kept), mean < ``demote`` (when set) back to the previous one (unless at the first). Either move
   empties the window, so the next decision is taken over ``window`` episodes at the new level.
"""

from __future__ import annotations

import copy
from collections import deque
from collections.abc import Sequence
from typing import Any

from curricula.base import Curriculum, EpisodeRecord, check_env_index
from curricula.config import ThresholdConfig
from curricula.episodes import check_update, competence


class ThresholdCurriculum(Curriculum):
    """One current level index for every env (all get the same level); see the module docstring for the
    rules. The config holds the levels, the statistic, the window and the thresholds; the kind draws
    nothing at random (``seed`` is unused)."""

    kind = "threshold"
    config_class = ThresholdConfig

    def _setup(self, seed: int) -> None:
        self._levels = copy.deepcopy(list(self.config.levels))
        self.index = 0
        self._window: deque[float] = deque(maxlen=self.config.window)
        self.promotions = 0
        self.demotions = 0

    @property
    def window_full(self) -> bool:
        return len(self._window) == self.config.window

    @property
    def window_mean(self) -> float:
        """Mean statistic of the window (0.0 while empty)."""
        return sum(self._window) / len(self._window) if self._window else 0.0

    def update(self, episodes: Sequence[EpisodeRecord], env_step: int) -> None:
        cfg = self.config
        for episode in check_update(episodes, env_step, self.num_envs):
            if episode["level"] != self._levels[self.index]:
                continue  # rule 1
            self._window.append(competence(episode, cfg.statistic))
            if not self.window_full:
                continue
            mean = self.window_mean
            if mean >= cfg.promote and self.index + 1 < len(self._levels):
                self.index += 1
                self.promotions += 1
                self._window.clear()
            elif cfg.demote is not None and mean < cfg.demote and self.index > 0:
                self.index -= 1
                self.demotions += 1
                self._window.clear()

    def level_for(self, env_id: int) -> dict[str, Any]:
        check_env_index(env_id, self.num_envs)
        return copy.deepcopy(self._levels[self.index])

    def all_levels(self) -> list[dict[str, Any]]:
        return copy.deepcopy(self._levels)

    def metrics(self) -> dict[str, float]:
        return {"level_index": float(self.index), "window_mean": self.window_mean,
                "window_fill": len(self._window) / self.config.window}

    def state_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "num_envs": self.num_envs, "levels": copy.deepcopy(self._levels),
                "index": self.index, "window": list(self._window), "promotions": self.promotions,
                "demotions": self.demotions}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        state = self._check_state(state)
        if state["levels"] != self._levels:
            raise ValueError(f"state: saved with levels {state['levels']!r:.80}, the config has "
                             f"{self._levels!r:.80}")
        self.index = int(state["index"])
        self._window = deque((float(x) for x in state["window"]), maxlen=self.config.window)
        self.promotions = int(state["promotions"])
        self.demotions = int(state["demotions"])
