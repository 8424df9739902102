"""Value checks of the config dataclasses: one helper per kind of rule, one message style.

Every config dataclass of the project (``algos.config``, ``cluster.config.sections``) validates its fields
in ``__post_init__`` with these helpers. They raise :class:`ValueError` whose message starts with
the field name, ``"max_kl: 0.0 is outside (0, 1]"``; the YAML loader (``cluster.config.typed``) puts the
dotted path of the section in front, ``"algo.max_kl: 0.0 is outside (0, 1]"``, so a user always
reads ``section.key: value is outside [lo, hi]``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

__all__ = ["check_bool", "check_choice", "check_int", "check_range", "interval"]


def interval(low: float | None, high: float | None, low_open: bool = False, high_open: bool = False) -> str:
    """``"[1, 1024]"``, ``"(0, 1]"``, ``"[0, inf)"``: the allowed range as it appears in messages."""
    left = "(" if low_open or low is None else "["
    right = ")" if high_open or high is None else "]"
    lo = "-inf" if low is None else _number(low)
    hi = "inf" if high is None else _number(high)
    return f"{left}{lo}, {hi}{right}"


def _number(x: float) -> str:
    """Ints as they are (``2147483647``), floats short (``0.001``, ``1e+06``)."""
    return str(x) if isinstance(x, int) else f"{x:g}"


def check_range(name: str, value: Any, low: float | None = None, high: float | None = None, *,
                low_open: bool = False, high_open: bool = False) -> None:
    """Raise ``ValueError("name: value is outside [low, high]")`` unless ``value`` is a number in range.

    NaN is always outside. A bool is not a number here (``gamma: yes`` in YAML must not become 1.0).
    """
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"{name}: {value!r} is not a number")
    too_low = low is not None and (value <= low if low_open else value < low)
    too_high = high is not None and (value >= high if high_open else value > high)
    if math.isnan(value) or too_low or too_high:
        raise ValueError(f"{name}: {value!r} is outside {interval(low, high, low_open, high_open)}")


def check_int(name: str, value: Any, low: int | None = None, high: int | None = None) -> None:
    """Like :func:`check_range`, and the value must be an int (not a bool, not a float)."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f"{name}: {value!r} is not an integer")
    check_range(name, value, low, high)


def check_choice(name: str, value: Any, choices: Iterable[str]) -> None:
    """Raise ``ValueError("name: 'x' is not one of 'a', 'b'")`` unless ``value`` is one of ``choices``."""
    choices = tuple(choices)
    if value not in choices:
        raise ValueError(f"{name}: {value!r} is not one of {', '.join(map(repr, choices))}")


def check_bool(name: str, value: Any) -> None:
    """Raise ``ValueError("name: 1 is not a bool (true or false)")`` unless ``value`` is a bool."""
    if not isinstance(value, bool):
        raise ValueError(f"{name}: {value!r} is not a bool (true or false)")
