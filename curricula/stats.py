"""Per-level statistics of a run's episodes, whatever curriculum handed the levels out.

The driver logs them under ``curriculum/``: the success rate at each level over its last ``window``
episodes, and the env step at which an episode at a level first succeeded ("first passed"), so a
curve shows when the Ant first reached the top of each slope. Levels are grouped by their value
(``value_key``, e.g. the slope), rounded to ``bin_width`` when it is positive (continuous levels).
"""

from __future__ import annotations

import collections
import math
from collections.abc import Sequence
from typing import Any

from curricula.base import EpisodeRecord, level_value

__all__ = ["LevelStats"]


class LevelStats:
    """Success rates and first-pass steps by level value.

    Args:
        value_key: the level option that names a level (``slope_deg``).
        window: episodes per level that its success rate is taken over, >= 1.
        bin_width: group values into bins of this width (0: exact values, rounded to 1e-6).
    """

    def __init__(self, value_key: str = "slope_deg", window: int = 100, bin_width: float = 0.0) -> None:
        if isinstance(window, bool) or not isinstance(window, int) or window < 1:
            raise ValueError(f"window: {window!r} is outside [1, inf)")
        if not bin_width >= 0:
            raise ValueError(f"bin_width: {bin_width!r} is outside [0, inf)")
        self.value_key, self.window, self.bin_width = value_key, window, float(bin_width)
        self._recent: dict[float, collections.deque] = {}
        self.first_passed: dict[float, int] = {}
        self._new: list[tuple[float, int]] = []

    def _bin(self, value: float) -> float:
        if self.bin_width > 0:
            return round(round(value / self.bin_width) * self.bin_width, 6)
        return round(value, 6)

    def record(self, episodes: Sequence[EpisodeRecord], env_step: int) -> None:
        """Count the episodes (each at the level of its own ``level`` record) at the run's ``env_step``."""
        for ep in episodes:
            value = self._bin(level_value(ep.get("level") or {}, self.value_key))
            recent = self._recent.setdefault(value, collections.deque(maxlen=self.window))
            success = bool(ep.get("success", False))
            recent.append(success)
            if success and value not in self.first_passed:
                self.first_passed[value] = int(env_step)
                self._new.append((value, int(env_step)))

    def success_rates(self) -> dict[float, float]:
        """``{level value: success rate over its last window episodes}`` for the levels seen so far."""
        return {v: sum(d) / len(d) for v, d in sorted(self._recent.items()) if d}

    def newly_passed(self) -> list[tuple[float, int]]:
        """``(level value, env step)`` of the levels first passed since the last call."""
        new, self._new = self._new, []
        return new

    @property
    def highest_passed(self) -> float:
        """The highest level value an episode has succeeded at (NaN before any success)."""
        return max(self.first_passed) if self.first_passed else math.nan

    def state_dict(self) -> dict[str, Any]:
        return {"recent": [[v, [bool(x) for x in d]] for v, d in sorted(self._recent.items())],
                "first_passed": [[v, s] for v, s in sorted(self.first_passed.items())]}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self._recent = {float(v): collections.deque((bool(x) for x in d), maxlen=self.window)
                        for v, d in state["recent"]}
        self.first_passed = {float(v): int(s) for v, s in state["first_passed"]}
        self._new = []
