"""What a difficulty level is: the reset options a curriculum hands an env, their ranges and checks, and the
course a level makes of a base course. Pure Python on :mod:`climb.courses` (no MuJoCo), so the env, the
cluster's level check and anyone writing a curriculum read one definition.

A level is a dict of :data:`RESET_OPTION_KEYS`; each continuous option (:data:`LEVEL_RANGES`) is a number, a
range ``[low, high]`` that every reset draws from (:func:`check_level_option`), or None (the course's own).
"""

from __future__ import annotations

from numbers import Real
from typing import Any

from climb.courses import Course
from climb.geometry import SLAB_THICKNESS
from climb.segments import check_range, is_grooved

__all__ = ["LEVEL_RANGES", "RESET_OPTION_KEYS", "check_level_option", "check_level_value", "corners",
           "course_at_level"]

#: The keys of a level (``ClimbAntEnv.reset(options=...)``).
RESET_OPTION_KEYS = ("course", "slope_deg", "friction", "groove_depth", "groove_width", "groove_spacing",
                     "pothole_depth", "start_x")
#: The continuous level options: (low, high, low end open, high end open) of each.
LEVEL_RANGES: dict[str, tuple[float, float, bool, bool]] = {
    "slope_deg": (-90.0, 90.0, True, True),
    "friction": (0.0, 10.0, True, False),
    "groove_depth": (0.0, SLAB_THICKNESS - 0.05, True, False),
    "groove_width": (0.0, 2.0, True, False),
    "groove_spacing": (0.0, 100.0, True, False),
    "pothole_depth": (0.0, SLAB_THICKNESS - 0.05, True, False),
}


def check_level_value(name: str, v: Any) -> float:
    """A continuous option's number, checked against :data:`LEVEL_RANGES` (ValueError naming it)."""
    lo, hi, lo_open, hi_open = LEVEL_RANGES[name]
    if isinstance(v, bool) or not isinstance(v, Real):
        rng = f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
        raise ValueError(f"{name}: {v!r} is not a number; allowed: {rng} or None")
    return check_range(name, v, lo, hi, lo_open=lo_open, hi_open=hi_open)


def check_level_option(name: str, v: Any) -> float | tuple[float, float]:
    """A level option's checked value: a number, or a range ``[low, high]`` (both ends in the option's
    range, low <= high) that every reset draws a value from."""
    if isinstance(v, (list, tuple)):
        if len(v) != 2:
            raise ValueError(f"{name}: {v!r} is neither a number nor a range [low, high]")
        lo, hi = (check_level_value(name, x) for x in v)
        if lo > hi:
            raise ValueError(f"{name}: the range {list(v)!r} has low > high")
        return (lo, hi) if lo < hi else lo
    return check_level_value(name, v)


def corners(level: dict[str, Any]) -> list[dict[str, float | None]]:
    """Every corner of a level's ranges (all of them at either end): what a draw can come closest to."""
    out: list[dict[str, float | None]] = [{}]
    for name, v in level.items():
        ends = v if isinstance(v, tuple) else (v,)
        out = [{**c, name: e} for c in out for e in ends]
    return out


def course_at_level(base: Course, level: dict[str, float | None]) -> Course:
    """``base`` at ``level`` (the continuous options, each a checked value or None), or ValueError naming
    the option and the course when the course has nothing that option could change."""
    grooved = [s for s in base.segments if is_grooved(s)]
    for name in ("groove_depth", "groove_width", "groove_spacing"):
        if level[name] is not None and not grooved:
            raise ValueError(f"{name}: course {base.name!r} has no grooved segment (a grooved slope, or "
                             f"potholes with grooves); allowed: None")
    if level["pothole_depth"] is not None and not any(s.kind == "potholes" for s in base.segments):
        raise ValueError(f"pothole_depth: course {base.name!r} has no potholes; allowed: None")
    spacing, width, slope = level["groove_spacing"], level["groove_width"], level["slope_deg"]
    if spacing is not None or width is not None:  # the course has grooves (checked above)
        at_slope = [s if slope is None else s.with_angle(slope) for s in grooved]
        if spacing is not None:
            widest = width if width is not None else max(s.groove_width for s in at_slope)
            if spacing <= widest:
                raise ValueError(f"groove_spacing: {spacing!r} is outside ({widest:g}, 100]: the grooves of "
                                 f"course {base.name!r} are {widest:g} m wide")
        else:
            closest = min(s.groove_spacing for s in at_slope)
            if width >= closest:
                raise ValueError(f"groove_width: {width!r} is outside (0, {closest:g}): the grooves of "
                                 f"course {base.name!r} are {closest:g} m apart")
    return base.vary(**level)
