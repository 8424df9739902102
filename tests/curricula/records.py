"""Synthetic episode records for the curriculum tests (the shape of ``curricula.base.EpisodeRecord``)."""

from __future__ import annotations

import copy
from typing import Any


def episode(env_id: int, level: dict[str, Any], success: bool = False, progress: float | None = None,
            **extra: Any) -> dict[str, Any]:
    """One finished episode of env ``env_id`` that ran at ``level``; ``progress`` None leaves it out
    (a non-climb env)."""
    record = {"env_id": env_id, "level": copy.deepcopy(level), "success": success, "return": 1.0,
              "length": 100, **extra}
    if progress is not None:
        record["progress"] = progress
    return record


def is_plain(value: Any) -> bool:
    """Only dict (str keys), list, str, int, float, bool and None, as checkpoints require."""
    if isinstance(value, dict):
        return all(isinstance(k, str) and is_plain(v) for k, v in value.items())
    if isinstance(value, list):
        return all(is_plain(v) for v in value)
    return value is None or type(value) in (str, int, float, bool)
