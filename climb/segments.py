"""Course segments: pure, validated descriptions of one stretch of terrain each (thesis 4.4-4.9).

===================  =====================================================================
``Flat``             level ground (thesis 4.4)
``Slope``            a plane inclined by ``angle_deg`` (thesis 4.6)
``GroovedSlope``     a slope with notches cut across it that feet can hook into (thesis 4.7)
``Steps``            a staircase of ``count`` equal steps (thesis 4.5)
``Potholes``         a flat or (grooved) slope with ditches cut across it (thesis 4.9)
===================  =====================================================================

A segment's ``build(x0, z0, index)`` lays it out from its start point as :class:`~climb.geometry.Box`
slabs and returns them with its end point; ``with_angle`` is the curriculum's slope change (grooves
made by the presets' rule below follow that rule at the new angle).

This module imports nothing but NumPy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from climb.geometry import SLAB_THICKNESS, Box, cut_slabs


def check_range(name: str, value: Any, lo: float, hi: float, *, lo_open: bool = True,
                 hi_open: bool = False) -> float:
    """Return ``value`` as float or raise ValueError naming field, value and allowed range."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: {value!r} is not a number; allowed: "
                         f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}") from None
    ok_lo = v > lo if lo_open else v >= lo
    ok_hi = v < hi if hi_open else v <= hi
    if not (math.isfinite(v) and ok_lo and ok_hi):
        raise ValueError(f"{name}: {value!r} is outside "
                         f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}")
    return v


def check_int(name: str, value: Any, lo: int, hi: int) -> int:
    """Return ``value`` as int or raise ValueError naming field, value and allowed range [lo, hi]."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name}: {value!r} is not an integer; allowed: [{lo}, {hi}]")
    if not lo <= value <= hi:
        raise ValueError(f"{name}: {value!r} is outside [{lo}, {hi}]")
    return int(value)


# --------------------------------------------------------------------------------------------
# The presets' groove rule (GroovedSlope.with_angle and Potholes.with_angle follow it)
# --------------------------------------------------------------------------------------------

#: Grooves on the presets below 36 degrees: every 0.5 m a notch 0.2 m wide (fits a 0.08 m-radius Ant foot)
#: and 0.1 m deep.
GROOVE = {"groove_spacing": 0.5, "groove_depth": 0.1, "groove_width": 0.2}
#: Deeper grooves (footholds) from 36 degrees on, as wide as the shallow ones. The Ant holds on them as on
#: the shallow ones (benchmarks/results/feasibility.md, design check: a crouching Ant creeps at 36 degrees,
#: stays at 45; docs/environments.md, Feasibility). Until 2026-12-24 they were also 0.3 m wide:
#: a groove both that deep and that wide traps a leg, so that a policy that climbs 0.3 m deep x 0.2 m wide
#: grooves stops at the first 0.3 x 0.3 m one on any slope (benchmarks/results/grooved_headline/
#: level_grid_lip_depth_width.md, docs/results.md).
STEEP_GROOVE = {"groove_spacing": 0.5, "groove_depth": 0.3, "groove_width": 0.2}
#: Slopes at or above this angle (degrees) get STEEP_GROOVE in the presets.
STEEP_ANGLE = 36.0


def preset_grooves(angle: float) -> dict[str, float]:
    """The groove dimensions the presets give a slope of ``angle`` degrees."""
    return STEEP_GROOVE if abs(angle) >= STEEP_ANGLE else GROOVE


def groove_dims(seg: Any) -> dict[str, float]:
    """A grooved segment's groove dimensions, comparable with :func:`preset_grooves`."""
    return {"groove_spacing": seg.groove_spacing, "groove_depth": seg.groove_depth,
            "groove_width": seg.groove_width}


def preset_hole_depth(grooves: dict[str, float]) -> float:
    """A preset pothole is deeper than the grooves around it, to be one."""
    return grooves["groove_depth"] + 0.1


# --------------------------------------------------------------------------------------------
# Segments
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Flat:
    """Level ground of ``length`` metres along x (0, 1000]."""

    length: float = 6.0

    def __post_init__(self) -> None:
        check_range("Flat.length", self.length, 0.0, 1000.0)

    angle_deg = 0.0
    kind = "flat"

    def build(self, x0: float, z0: float, index: int, cut: bool = True) -> tuple[list[Box], float, float]:
        return cut_slabs(x0, z0, 0.0, self.length, [], index), x0 + self.length, z0

    def with_angle(self, angle_deg: float) -> Flat:
        return self

    def describe(self) -> str:
        return f"Flat(length={self.length:g} m)"


@dataclass(frozen=True)
class Slope:
    """Plane inclined by ``angle_deg`` in (-90, 90) (positive climbs towards +x).

    ``length`` (0, 1000] is measured along the surface; the run along x is ``length*cos`` and the
    rise ``length*sin``.
    """

    angle_deg: float = 18.0
    length: float = 8.0
    kind = "slope"

    def __post_init__(self) -> None:
        check_range("Slope.angle_deg", self.angle_deg, -90.0, 90.0, hi_open=True)
        check_range("Slope.length", self.length, 0.0, 1000.0)

    def build(self, x0: float, z0: float, index: int, cut: bool = True) -> tuple[list[Box], float, float]:
        a = math.radians(self.angle_deg)
        boxes = cut_slabs(x0, z0, a, self.length, [], index)
        return boxes, x0 + self.length * math.cos(a), z0 + self.length * math.sin(a)

    def with_angle(self, angle_deg: float) -> Slope:
        return replace(self, angle_deg=angle_deg)

    def describe(self) -> str:
        a = math.radians(self.angle_deg)
        return (f"Slope({self.angle_deg:g} deg, length={self.length:g} m along surface, "
                f"rise={self.length * math.sin(a):.2f} m)")


def _groove_cuts(length: float, spacing: float, width: float, depth: float,
                 blocked: list[tuple[float, float]]) -> list[tuple[float, float, float]]:
    """Groove intervals every ``spacing`` m along the surface, skipping those touching ``blocked``."""
    cuts = []
    k = 1
    margin = 0.05
    while k * spacing + 0.5 * width <= length - spacing * 0.5 + 1e-9:
        c = k * spacing
        a, b = c - 0.5 * width, c + 0.5 * width
        if not blocked or all(b + margin <= lo or a - margin >= hi for lo, hi in blocked):
            cuts.append((a, b, depth))
        k += 1
    return cuts


@dataclass(frozen=True)
class GroovedSlope:
    """Slope with grooves (notches) cut across its full width every ``groove_spacing`` metres.

    Thesis 4.7 added grooves so the Ant's feet can hook in instead of sliding. Each groove is a
    notch ``groove_width`` wide (along the surface) and ``groove_depth`` deep (perpendicular to
    the surface); its walls are perpendicular to the slope, so a foot in a groove pushes against
    a face normal to the slope direction.

    Ranges: angle_deg (-90, 90); length (0, 1000]; groove_spacing (0, 100] and larger than
    groove_width; groove_depth (0, 0.45]; groove_width (0, 2].
    """

    angle_deg: float = 18.0
    length: float = 8.0
    groove_spacing: float = 0.5
    groove_depth: float = 0.1
    groove_width: float = 0.2
    kind = "grooved-slope"

    def __post_init__(self) -> None:
        check_range("GroovedSlope.angle_deg", self.angle_deg, -90.0, 90.0, hi_open=True)
        check_range("GroovedSlope.length", self.length, 0.0, 1000.0)
        check_range("GroovedSlope.groove_spacing", self.groove_spacing, 0.0, 100.0)
        check_range("GroovedSlope.groove_depth", self.groove_depth, 0.0, SLAB_THICKNESS - 0.05)
        check_range("GroovedSlope.groove_width", self.groove_width, 0.0, 2.0)
        if self.groove_width >= self.groove_spacing:
            raise ValueError(f"GroovedSlope.groove_width={self.groove_width!r} must be smaller than "
                             f"groove_spacing={self.groove_spacing!r} (allowed range (0, groove_spacing))")

    def cuts(self) -> list[tuple[float, float, float]]:
        return _groove_cuts(self.length, self.groove_spacing, self.groove_width, self.groove_depth, [])

    def build(self, x0: float, z0: float, index: int, cut: bool = True) -> tuple[list[Box], float, float]:
        a = math.radians(self.angle_deg)
        boxes = cut_slabs(x0, z0, a, self.length, self.cuts() if cut else [], index)
        return boxes, x0 + self.length * math.cos(a), z0 + self.length * math.sin(a)

    def with_angle(self, angle_deg: float) -> GroovedSlope:
        # Grooves that follow the presets' rule for this angle (footholds from STEEP_ANGLE on) follow it
        # for the new angle too; other (user-chosen) grooves are kept as they are.
        if groove_dims(self) == preset_grooves(self.angle_deg):
            return replace(self, angle_deg=angle_deg, **preset_grooves(angle_deg))
        return replace(self, angle_deg=angle_deg)

    def describe(self) -> str:
        a = math.radians(self.angle_deg)
        return (f"GroovedSlope({self.angle_deg:g} deg, length={self.length:g} m, "
                f"rise={self.length * math.sin(a):.2f} m, {len(self.cuts())} grooves "
                f"{self.groove_width:g} m wide x {self.groove_depth:g} m deep "
                f"every {self.groove_spacing:g} m)")


@dataclass(frozen=True)
class Steps:
    """A staircase of ``count`` steps, each ``height`` high and ``depth`` deep (along x).

    Thesis 4.5 used two step sizes, one twice the other (presets ``steps-small``/``steps-large``).
    Ranges: height [-1, 1] without 0 (negative descends); depth (0, 10]; count [1, 1000].
    """

    height: float = 0.05
    depth: float = 0.6
    count: int = 10
    kind = "steps"
    angle_deg = 0.0

    def __post_init__(self) -> None:
        h = check_range("Steps.height", self.height, -1.0, 1.0, lo_open=False)
        if h == 0.0:
            raise ValueError("Steps.height=0 is not allowed; allowed range [-1, 1] without 0")
        check_range("Steps.depth", self.depth, 0.0, 10.0)
        check_int("Steps.count", self.count, 1, 1000)

    def build(self, x0: float, z0: float, index: int, cut: bool = True) -> tuple[list[Box], float, float]:
        boxes = []
        bottom = min(z0, z0 + self.count * self.height) - SLAB_THICKNESS
        for i in range(self.count):
            top = z0 + (i + 1) * self.height
            xa = x0 + i * self.depth
            boxes.append(Box(cx=xa + 0.5 * self.depth, cz=0.5 * (top + bottom), half_length=0.5 * self.depth,
                             half_thickness=0.5 * (top - bottom), angle=0.0, segment=index, role="surface"))
        return boxes, x0 + self.count * self.depth, z0 + self.count * self.height

    def with_angle(self, angle_deg: float) -> Steps:
        return self

    @property
    def mean_slope_deg(self) -> float:
        return math.degrees(math.atan2(self.height, self.depth))

    def describe(self) -> str:
        return (f"Steps({self.count} x {self.height:g} m high, {self.depth:g} m deep, "
                f"rise={self.count * self.height:.2f} m)")


@dataclass(frozen=True)
class Potholes:
    """Ground with ``count`` potholes: ditches across the full width (thesis 4.9).

    The ground is flat (``angle_deg=0``) or inclined; with ``groove_spacing > 0`` it is also
    grooved like :class:`GroovedSlope` (grooves are omitted where they would touch a hole).
    Hole centres are evenly spaced: ``length*(i+1)/(count+1)``. ``hole_length`` is measured along
    the surface, ``depth`` perpendicular to it. Because the course is described along x only, a
    pothole spans the whole width: the Ant must step over or through it.

    Ranges: length (0, 1000]; count [1, 100]; hole_length (0, 5] with all holes fitting in the
    segment; depth (0, 0.45]; angle_deg (-90, 90); groove_spacing 0 (none) or (0, 100];
    groove_depth (0, 0.45]; groove_width (0, 2].
    """

    length: float = 6.0
    count: int = 2
    hole_length: float = 0.5
    depth: float = 0.3
    angle_deg: float = 0.0
    groove_spacing: float = 0.0
    groove_depth: float = 0.1
    groove_width: float = 0.2
    kind = "potholes"

    def __post_init__(self) -> None:
        check_range("Potholes.length", self.length, 0.0, 1000.0)
        check_int("Potholes.count", self.count, 1, 100)
        check_range("Potholes.hole_length", self.hole_length, 0.0, 5.0)
        check_range("Potholes.depth", self.depth, 0.0, SLAB_THICKNESS - 0.05)
        check_range("Potholes.angle_deg", self.angle_deg, -90.0, 90.0, hi_open=True)
        check_range("Potholes.groove_spacing", self.groove_spacing, 0.0, 100.0, lo_open=False)
        check_range("Potholes.groove_depth", self.groove_depth, 0.0, SLAB_THICKNESS - 0.05)
        check_range("Potholes.groove_width", self.groove_width, 0.0, 2.0)
        pitch = self.length / (self.count + 1)
        if self.hole_length >= pitch:
            raise ValueError(f"Potholes.hole_length={self.hole_length!r} too long for count={self.count} "
                             f"in length={self.length!r}; allowed range (0, {pitch:.3f})")

    def holes(self) -> list[tuple[float, float]]:
        pitch = self.length / (self.count + 1)
        return [((i + 1) * pitch - 0.5 * self.hole_length, (i + 1) * pitch + 0.5 * self.hole_length)
                for i in range(self.count)]

    def cuts(self) -> list[tuple[float, float, float]]:
        holes = self.holes()
        cuts = [(a, b, self.depth) for a, b in holes]
        if self.groove_spacing > 0:
            cuts += _groove_cuts(self.length, self.groove_spacing, self.groove_width, self.groove_depth,
                                 holes)
        return sorted(cuts)

    def build(self, x0: float, z0: float, index: int, cut: bool = True) -> tuple[list[Box], float, float]:
        a = math.radians(self.angle_deg)
        boxes = cut_slabs(x0, z0, a, self.length, self.cuts() if cut else [], index)
        return boxes, x0 + self.length * math.cos(a), z0 + self.length * math.sin(a)

    def with_angle(self, angle_deg: float) -> Potholes:
        # Only sloped pothole segments are "slope segments"; flat ones stay flat.
        if self.angle_deg == 0.0:
            return self
        g = preset_grooves(self.angle_deg)
        if self.groove_spacing > 0 and groove_dims(self) == g and self.depth == preset_hole_depth(g):
            # a preset's grooved pothole slope: grooves and hole depth follow the presets' rule (as above)
            new = preset_grooves(angle_deg)
            return replace(self, angle_deg=angle_deg, depth=preset_hole_depth(new), **new)
        return replace(self, angle_deg=angle_deg)

    def describe(self) -> str:
        g = (f", grooves {self.groove_width:g} m wide x {self.groove_depth:g} m deep every "
             f"{self.groove_spacing:g} m" if self.groove_spacing > 0 else "")
        holes = f"{self.count} hole{'s' if self.count != 1 else ''}"
        return (f"Potholes({self.angle_deg:g} deg, length={self.length:g} m, {holes} "
                f"{self.hole_length:g} m long x {self.depth:g} m deep{g})")


def is_grooved(seg: Segment) -> bool:
    """Whether a segment has grooves: a :class:`GroovedSlope`, or :class:`Potholes` with grooves
    (``groove_spacing > 0``)."""
    return seg.kind == "grooved-slope" or (seg.kind == "potholes" and seg.groove_spacing > 0)


def with_cuts(seg: Segment, groove_depth: float | None = None, groove_spacing: float | None = None,
              pothole_depth: float | None = None, groove_width: float | None = None) -> Segment:
    """``seg`` with its grooves (if it has any) and potholes (if it is :class:`Potholes`) changed.

    None keeps a value; the segment's own validation applies (e.g. grooves narrower than their spacing).
    """
    changes: dict[str, float] = {}
    if is_grooved(seg):
        if groove_depth is not None:
            changes["groove_depth"] = float(groove_depth)
        if groove_spacing is not None:
            changes["groove_spacing"] = float(groove_spacing)
        if groove_width is not None:
            changes["groove_width"] = float(groove_width)
    if seg.kind == "potholes" and pothole_depth is not None:
        changes["depth"] = float(pothole_depth)
    return replace(seg, **changes) if changes else seg


Segment = Flat | Slope | GroovedSlope | Steps | Potholes
SEGMENT_TYPES: dict[str, type] = {"flat": Flat, "slope": Slope, "grooved-slope": GroovedSlope,
                                  "steps": Steps, "potholes": Potholes}


def segment_from_dict(d: dict[str, Any]) -> Segment:
    """Build a segment from ``{"type": <one of SEGMENT_TYPES>, **params}`` (for YAML configs)."""
    if not isinstance(d, dict) or "type" not in d:
        raise ValueError(f"segment={d!r} must be a dict with a 'type' key, one of {sorted(SEGMENT_TYPES)}")
    kind = d["type"]
    if kind not in SEGMENT_TYPES:
        raise ValueError(f"segment type={kind!r} is unknown; allowed: {sorted(SEGMENT_TYPES)}")
    params = {k: v for k, v in d.items() if k != "type"}
    try:
        return SEGMENT_TYPES[kind](**params)
    except TypeError as e:
        raise ValueError(f"segment type={kind!r} got bad parameters {sorted(params)}: {e}") from None
