"""Per-level statistics of a run's episodes, whatever curriculum handed the levels out.

The driver logs them under ``curriculum/``: the success rate at each level over its last ``window``
episodes, and the env step at which an episode at a level first succeeded ("first passed"), so a
curve shows when the Ant first reached the top of each slope. Levels are grouped by name: their value
(``value_key``, e.g. the slope), rounded to ``bin_width`` when it is positive (continuous levels), and for
a level of the ladder (``levels``) that shares its value with another, also the options in which they
differ (:func:`~curricula.base.level_names`: ``36_groove_depth_0.2`` next to ``36``).
"""

from __future__ import annotations

import collections
import math
from collections.abc import Sequence
from typing import Any

from curricula.base import VALUE_KEY, EpisodeRecord, level_names, level_value

__all__ = ["LevelStats"]


class LevelStats:
    """Success rates and first-pass steps by level name.

    Args:
        value_key: the level option that names a level (``slope_deg``).
        window: episodes per level that its success rate is taken over, >= 1.
        bin_width: group values into bins of this width (0: exact values, rounded to 1e-6).
        levels: the curriculum's ladder (``Curriculum.all_levels()``); its levels that share a value get
            names of their own. Empty for a continuous curriculum (every level by its binned value).
    """

    def __init__(self, value_key: str = VALUE_KEY, window: int = 100, bin_width: float = 0.0,
                 levels: Sequence[dict[str, Any]] = ()) -> None:
        if isinstance(window, bool) or not isinstance(window, int) or window < 1:
            raise ValueError(f"window: {window!r} is outside [1, inf)")
        if not bin_width >= 0:
            raise ValueError(f"bin_width: {bin_width!r} is outside [0, inf)")
        self.value_key, self.window, self.bin_width = value_key, window, float(bin_width)
        names = level_names(levels, value_key)
        #: (level, name) of the ladder's levels whose name is more than their value
        self._named = [(dict(level), name) for level, name in zip(levels, names, strict=True)
                       if name != f"{level_value(level, value_key):g}"]
        self._recent: dict[str, collections.deque] = {}
        self._values: dict[str, float] = {}
        self.first_passed: dict[str, int] = {}
        self._new: list[tuple[str, int]] = []

    def _bin(self, value: float) -> float:
        if self.bin_width > 0:
            return round(round(value / self.bin_width) * self.bin_width, 6)
        return round(value, 6)

    def name_of(self, level: dict[str, Any]) -> tuple[str, float]:
        """(name, value) under which an episode at ``level`` is counted."""
        value = self._bin(level_value(level, self.value_key))
        for named, name in self._named:
            if named == level:
                return name, value
        return f"{value:g}", value

    def record(self, episodes: Sequence[EpisodeRecord], env_step: int) -> None:
        """Count the episodes (each at the level of its own ``level`` record) at the run's ``env_step``."""
        for ep in episodes:
            name, value = self.name_of(ep.get("level") or {})
            self._values[name] = value
            recent = self._recent.setdefault(name, collections.deque(maxlen=self.window))
            success = bool(ep.get("success", False))
            recent.append(success)
            if success and name not in self.first_passed:
                self.first_passed[name] = int(env_step)
                self._new.append((name, int(env_step)))

    def _order(self, name: str) -> tuple[float, str]:
        return self._values[name], name

    def success_rates(self) -> dict[str, float]:
        """``{level name: success rate over its last window episodes}`` of the levels seen so far, by
        value."""
        return {n: sum(d) / len(d) for n, d in sorted(self._recent.items(), key=lambda i: self._order(i[0]))
                if d}

    def newly_passed(self) -> list[tuple[str, int]]:
        """``(level name, env step)`` of the levels first passed since the last call."""
        new, self._new = self._new, []
        return new

    @property
    def highest_passed(self) -> float:
        """The highest level value an episode has succeeded at (NaN before any success)."""
        return max(self._values[n] for n in self.first_passed) if self.first_passed else math.nan

    def state_dict(self) -> dict[str, Any]:
        return {"recent": [[n, [bool(x) for x in d]] for n, d in sorted(self._recent.items())],
                "first_passed": [[n, s] for n, s in sorted(self.first_passed.items())],
                "values": [[n, v] for n, v in sorted(self._values.items())]}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """A state of this class; one from before level names (keyed by the value: no ``values``) loads
        with each value as its name."""
        if "values" not in state:  # keyed by value
            seen = [v for v, _ in [*state["recent"], *state["first_passed"]]]
            state = {"recent": [[f"{float(v):g}", d] for v, d in state["recent"]],
                     "first_passed": [[f"{float(v):g}", s] for v, s in state["first_passed"]],
                     "values": [[f"{float(v):g}", float(v)] for v in seen]}
        self._values = {str(n): float(v) for n, v in state["values"]}
        self._recent = {str(n): collections.deque((bool(x) for x in d), maxlen=self.window)
                        for n, d in state["recent"]}
        self.first_passed = {str(n): int(s) for n, s in state["first_passed"]}
        self._new = []
