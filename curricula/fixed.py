"""The fixed-level curriculum: every env always gets the same reset options."""

from __future__ import annotations

import copy
import numbers
from typing import Any

from curricula.base import Curriculum, check_env_index


class FixedLevel(Curriculum):
    """Always the same level, e.g. ``FixedLevel({"slope_deg": 9.0})`` for the thesis' 9 degree slope
    (the thesis, section 4.6). ``FixedLevel({})`` leaves every env on its own defaults.

    Args:
        options: the env reset-options dict handed out for every env.
        value_key: which option :attr:`level_value` reports (0.0 when absent or not a number).

    It still counts the episodes it has seen so that the count survives a checkpoint round trip.
    """

    def __init__(self, options: dict[str, Any] | None = None, value_key: str = "slope_deg") -> None:
        if options is None:
            options = {}
        if not isinstance(options, dict) or not all(isinstance(k, str) for k in options):
            raise ValueError(f"options: {options!r} must be a dict with string keys (env reset options)")
        if not isinstance(value_key, str) or not value_key:
            raise ValueError(f"value_key: {value_key!r} must be a non-empty string")
        self._options = copy.deepcopy(options)
        self._value_key = value_key
        self.episodes_seen = 0

    @property
    def options(self) -> dict[str, Any]:
        """A copy of the fixed reset-options dict."""
        return copy.deepcopy(self._options)

    def update(self, episode_stats: list[dict[str, Any]]) -> None:
        if not isinstance(episode_stats, (list, tuple)):
            raise ValueError(f"episode_stats: {type(episode_stats).__name__} must be a list of dicts")
        self.episodes_seen += len(episode_stats)

    def level_for(self, env_index: int) -> dict[str, Any]:
        check_env_index(env_index)
        return copy.deepcopy(self._options)

    @property
    def level_value(self) -> float:
        value = self._options.get(self._value_key, 0.0)
        if isinstance(value, numbers.Real) and not isinstance(value, bool):
            return float(value)
        return 0.0

    def state_dict(self) -> dict[str, Any]:
        return {"kind": "fixed", "options": copy.deepcopy(self._options), "episodes_seen": self.episodes_seen}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if not isinstance(state, dict) or state.get("kind") != "fixed":
            raise ValueError(f"state: {state!r} is not a FixedLevel state dict (kind must be 'fixed')")
        self._options = copy.deepcopy(state["options"])
        self.episodes_seen = int(state["episodes_seen"])
