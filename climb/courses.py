"""Climbing courses: pure, validated data describing terrain along +x, and the preset courses.

A :class:`Course` is a sequence of segments (:mod:`climb.segments`: flat, slope, grooved slope, steps,
potholes; the environments of the thesis, sections 4.4-4.9) laid end to end along the world x axis,
all of the same width (centred on y = 0). Each segment starts where the previous one ended (same x,
same height), so a course is fully described by its segment parameters. Its terrain is a list of
solid slabs with an exact height profile (:mod:`climb.geometry`), laid out by :mod:`climb.layout`
(fast enough to do per curriculum level) and shared by the MuJoCo builder (:mod:`climb.terrain`) and
the observation. :meth:`Course.vary` is a curriculum level of a course (slope, grooves, potholes,
friction).

The segment types and geometry are re-exported here, so ``from climb.courses import Course, Flat``
keeps working. This module imports nothing but NumPy; it knows nothing of MuJoCo, torch or Ray.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from climb.geometry import SLAB_THICKNESS, Box, HeightProfile
from climb.layout import END_APRON, START_APRON, boxes, layout
from climb.segments import (
    GROOVE,
    SEGMENT_TYPES,
    STEEP_ANGLE,
    STEEP_GROOVE,
    Flat,
    GroovedSlope,
    Potholes,
    Segment,
    Slope,
    Steps,
    check_range,
    preset_grooves,
    preset_hole_depth,
    segment_from_dict,
    with_cuts,
)

__all__ = [
    "END_APRON", "GROOVE", "MULTI_SLOPE_ANGLES", "MULTI_SLOPE_LENGTH", "PRESETS", "SEGMENT_TYPES",
    "SLAB_THICKNESS", "SLOPE_LENGTH", "START_APRON", "STEEP_ANGLE", "STEEP_GROOVE", "Box", "Course", "Flat",
    "GroovedSlope", "HeightProfile", "Potholes", "Segment", "Slope", "Steps", "VARIANT_RANGES",
    "course_variant", "get_course", "segment_from_dict",
]

@dataclass(frozen=True)
class Course:
    """A climbing course: segments along +x starting at x = 0, height 0.

    Fields:
        segments: the segments in order (at least one).
        width: course width along y in metres, (0, 100]; the terrain spans y in [-width/2, width/2].
        friction: sliding friction of the terrain, (0, 10]; 1.5 by default (thesis 4.6).
        spawn_x: x of the Ant's torso at reset, in [-START_APRON, length).
        name: label shown in listings (presets use their preset name).

    Level aprons are added behind x = 0 (``START_APRON``) and after the end (``END_APRON``); they
    are not part of ``length``. The episode succeeds when the torso passes x = ``length``.
    """

    segments: tuple[Segment, ...]
    width: float = 6.0
    friction: float = 1.5
    spawn_x: float = 1.5
    name: str = "custom"
    _layout: Any = field(default=None, init=False, repr=False, compare=False, hash=False)

    def __post_init__(self) -> None:
        segs = self.segments
        if isinstance(segs, list):
            segs = tuple(segs)
            object.__setattr__(self, "segments", segs)
        if not isinstance(segs, tuple) or len(segs) == 0:
            raise ValueError(f"Course.segments={self.segments!r} must be a non-empty sequence of segments "
                             f"(allowed length [1, inf))")
        for i, s in enumerate(segs):
            if not isinstance(s, tuple(SEGMENT_TYPES.values())):
                raise ValueError(f"Course.segments[{i}]={s!r} is not a segment; allowed types: "
                                 f"{[t.__name__ for t in SEGMENT_TYPES.values()]}")
        check_range("Course.width", self.width, 0.0, 100.0)
        check_range("Course.friction", self.friction, 0.0, 10.0)
        lay = layout(segs)
        check_range("Course.spawn_x", self.spawn_x, -START_APRON, lay["length"], lo_open=False,
                    hi_open=True)
        object.__setattr__(self, "_layout", lay)

    # --- derived geometry --------------------------------------------------------------------
    @property
    def length(self) -> float:
        """x at the end of the last segment (m); reaching it is success."""
        return self._layout["length"]

    @property
    def end_height(self) -> float:
        """Terrain height at the end of the course (m)."""
        return self._layout["end_height"]

    @property
    def top_height(self) -> float:
        """Highest terrain point (m)."""
        return self._layout["top"]

    @property
    def profile(self) -> HeightProfile:
        return self._layout["profile"]

    def boxes(self) -> list[Box]:
        """All terrain slabs (aprons included), in x order."""
        return list(boxes(self._layout))

    def box_roles(self) -> tuple[str, ...]:
        """The role of each box ("surface", "floor", "apron"), in :meth:`boxes` order."""
        return self._layout["roles"]

    @property
    def segment_x0(self) -> np.ndarray:
        """x where each segment starts, shape (len(segments),). Shared between courses: read only."""
        return self._layout["seg_x0"]

    def box_array(self) -> np.ndarray:
        """The boxes as one array, shape (n, 5) (cx, cz, half_length, half_thickness, angle; see
        :func:`~climb.geometry.box_array`), in :meth:`boxes` order. Shared between courses: read only."""
        return self._layout["box_array"]

    def height(self, x: float | np.ndarray) -> float | np.ndarray:
        """Terrain height at x (exact, see :class:`HeightProfile`)."""
        return self._layout["profile"].height(x)

    @property
    def surface_profile(self) -> HeightProfile:
        return self._layout["surface"]

    def surface_height(self, x: float | np.ndarray) -> float | np.ndarray:
        """Height of the surface at x with grooves and potholes filled in (steps stay steps).

        This is the reference of the Ant's "height above the terrain": over a 0.3 m groove on a
        45 degree slope the true terrain drops by 0.42 m, which would otherwise end a healthy climb.
        """
        return self._layout["surface"].height(x)

    def segment_index(self, x: float) -> int:
        """Index of the segment under x: 0 before the course, len-1 after it."""
        i = int(np.searchsorted(self._layout["seg_x0"], x, side="right")) - 1
        return min(max(i, 0), len(self.segments) - 1)

    def segment_slope_deg(self, index: int) -> float:
        """Nominal slope of a segment in degrees (mean slope for steps)."""
        return float(self._layout["seg_slope"][index])

    def segment_bounds(self, index: int) -> tuple[float, float]:
        """(x_start, x_end) of a segment."""
        return self._layout["seg_starts"][index][0], self._layout["seg_ends"][index][0]

    def with_slope(self, angle_deg: float) -> Course:
        """Same course with every slope segment set to ``angle_deg`` (flats, steps unchanged).

        Grooves made by the presets' rule (0.2 x 0.1 m notches below 36 degrees, 0.2 x 0.3 m footholds from
        36 degrees on; a preset pothole 0.1 m deeper than its grooves) follow that rule at the new angle, so
        ``grooved-18`` set to 45 degrees has ``grooved-45``'s footholds; other grooves are kept."""
        return self.vary(slope_deg=angle_deg)

    def vary(self, slope_deg: float | None = None, groove_depth: float | None = None,
             groove_spacing: float | None = None, pothole_depth: float | None = None,
             friction: float | None = None, groove_width: float | None = None) -> Course:
        """This course at a curriculum level: each given value replaces the course's own (None keeps it).

        ``slope_deg`` applies first (:meth:`with_slope`'s foothold rule included), then ``groove_depth``,
        ``groove_width`` and ``groove_spacing`` set the grooves of every grooved segment
        (:func:`~climb.segments.is_grooved`) and ``pothole_depth`` the depth of every pothole; ``friction``
        the terrain friction. Segments without grooves or potholes are left alone. The course is laid out
        once, whatever the number of changes.
        """
        segs = self.segments
        parts = []
        if slope_deg is not None:
            check_range("slope_deg", slope_deg, -90.0, 90.0, hi_open=True)
            segs = tuple(s.with_angle(float(slope_deg)) for s in segs)
            parts.append(f"{float(slope_deg):g}deg")
        cuts = (("groove_depth", groove_depth), ("groove_width", groove_width),
                ("groove_spacing", groove_spacing), ("pothole_depth", pothole_depth))
        if any(v is not None for _, v in cuts):
            segs = tuple(with_cuts(s, groove_depth, groove_spacing, pothole_depth, groove_width)
                         for s in segs)
            parts += [f"{k}={v:g}" for k, v in cuts if v is not None]
        if not parts and friction is None:
            return self
        varied = replace(self, segments=segs, friction=self.friction if friction is None else friction,
                         name=f"{self.name}@{','.join(parts)}" if parts else self.name)
        if segs is self.segments:  # friction only: the same geometry, whatever the layout cache holds now
            object.__setattr__(varied, "_layout", self._layout)
        return varied

    def describe(self) -> dict[str, Any]:
        """Human-readable dimensions: dict with name, length, rise, width, friction, segments."""
        return {"name": self.name, "length_x_m": round(self.length, 3), "rise_m": round(self.end_height, 3),
                "width_m": self.width, "friction": self.friction, "spawn_x_m": self.spawn_x,
                "segments": [s.describe() for s in self.segments]}


# --------------------------------------------------------------------------------------------
# Presets
# --------------------------------------------------------------------------------------------

#: Along-surface length of each slope in the single-slope presets (m).
SLOPE_LENGTH = 8.0
#: Along-surface length of each slope of the multi-slope courses (m); thesis 4.8 gives 6 m flats between.
MULTI_SLOPE_LENGTH = 6.0
MULTI_SLOPE_ANGLES = (9.0, 18.0, 27.0, 36.0, 45.0)


def _slope_course(name: str, angle: float, grooved: bool) -> Course:
    if grooved:
        mid = GroovedSlope(angle, SLOPE_LENGTH, **preset_grooves(angle))
    else:
        mid = Slope(angle, SLOPE_LENGTH)
    return Course((Flat(3.0), mid, Flat(2.0)), name=name)


def _multi_slope(name: str, potholes: bool) -> Course:
    segs: list[Segment] = [Flat(3.0)]
    for i, a in enumerate(MULTI_SLOPE_ANGLES):
        if i > 0:
            segs.append(Potholes(6.0, count=1, hole_length=0.5, depth=0.3) if potholes else Flat(6.0))
        g = preset_grooves(a)
        if potholes:
            # A pothole must be deeper than the grooves around it to be one.
            segs.append(Potholes(MULTI_SLOPE_LENGTH, count=1, hole_length=0.6, depth=preset_hole_depth(g),
                                 angle_deg=a, **g))
        else:
            segs.append(GroovedSlope(a, MULTI_SLOPE_LENGTH, **g))
    segs.append(Flat(2.0))
    return Course(tuple(segs), name=name)


def _build_presets() -> dict[str, Course]:
    p: dict[str, Course] = {
        "flat": Course((Flat(100.0),), width=20.0, name="flat"),
        # Thesis 4.5: two step sizes, one twice the other.
        "steps-small": Course((Flat(3.0), Steps(0.05, 0.6, 10), Flat(2.0)), name="steps-small"),
        "steps-large": Course((Flat(3.0), Steps(0.10, 0.6, 10), Flat(2.0)), name="steps-large"),
    }
    for a in (9, 18, 27, 36, 45):
        p[f"slope-{a}"] = _slope_course(f"slope-{a}", float(a), grooved=False)
    for a in (18, 27, 36, 45):
        p[f"grooved-{a}"] = _slope_course(f"grooved-{a}", float(a), grooved=True)
    p["multi-slope"] = _multi_slope("multi-slope", potholes=False)
    p["multi-slope-potholes"] = _multi_slope("multi-slope-potholes", potholes=True)
    return p


PRESETS: dict[str, Course] = _build_presets()


# --------------------------------------------------------------------------------------------
# The variant family: courses no config trains on, drawn from a seed (the climbing issue's goal 3)
# --------------------------------------------------------------------------------------------

#: Ranges of the variant family (uniform draws): groove depth, width and spacing (m), terrain friction,
#: and the slopes' total length along the surface (m), split over one, two or three slopes in a row.
VARIANT_RANGES: dict[str, tuple[float, float]] = {
    "groove_depth": (0.1, 0.3), "groove_width": (0.15, 0.3), "groove_spacing": (0.4, 0.7),
    "friction": (1.0, 1.5), "slope_length": (6.0, 16.0),
}
#: The other slopes of a two- or three-slope variant are this many degrees gentler at most (and at least 3).
VARIANT_ANGLE_SPREAD = 20.0
VARIANT_PREFIX = "variant-"


def course_variant(angle_deg: float, seed: int) -> Course:
    """The variant of the family at ``angle_deg`` (its steepest slope) drawn from ``seed``: named
    ``variant-<angle>-<seed>`` (:func:`get_course` takes the name), the same course for the same pair.

    One course: 3 m of flat, then one, two or three grooved slopes (each count equally likely) with
    ``VARIANT_RANGES``' total length; one of them at ``angle_deg``, the others distinct angles up to
    ``VARIANT_ANGLE_SPREAD`` degrees gentler, in a random order, joined directly or by a 1-3 m flat
    landing; then 2 m of flat. Every slope has the same grooves (depth, width, spacing drawn once) and the
    course one friction. The Ant starts at x = 2 m, 1 m before the first slope, as the headline levels do.
    """
    check_range("course_variant.angle_deg", angle_deg, 0.0, 60.0, lo_open=False)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"course_variant.seed: {seed!r} is outside [0, inf) (an integer)")
    rng = np.random.default_rng([seed, int(round(angle_deg * 1000))])
    draw = {k: float(rng.uniform(lo, hi)) for k, (lo, hi) in VARIANT_RANGES.items()}
    n = int(rng.integers(1, 4))
    low = max(0.0, angle_deg - VARIANT_ANGLE_SPREAD)
    others = rng.uniform(low, max(low, angle_deg - 3.0), size=n - 1) if angle_deg >= 3.0 else np.zeros(n - 1)
    angles = rng.permutation(np.concatenate([[angle_deg], np.round(others, 1)]))
    shares = rng.dirichlet(np.full(n, 4.0))  # no slope much shorter than the others
    grooves = {k: round(draw[k], 3) for k in ("groove_depth", "groove_width", "groove_spacing")}
    segs: list[Segment] = [Flat(3.0)]
    for i, (a, share) in enumerate(zip(angles, shares, strict=True)):
        if i > 0 and rng.random() < 0.5:
            segs.append(Flat(round(float(rng.uniform(1.0, 3.0)), 2)))
        length = round(max(1.0, float(share) * draw["slope_length"]), 2)
        segs.append(GroovedSlope(float(a), length, **grooves))
    segs.append(Flat(2.0))
    return Course(tuple(segs), friction=round(draw["friction"], 3), spawn_x=2.0,
                  name=f"{VARIANT_PREFIX}{angle_deg:g}-{seed}")


def _parse_variant(name: str) -> Course | None:
    """``variant-<angle>-<seed>`` -> its course; None when ``name`` is not of that form."""
    if not name.startswith(VARIANT_PREFIX):
        return None
    angle, sep, seed = name[len(VARIANT_PREFIX):].rpartition("-")
    try:
        return course_variant(float(angle), int(seed)) if sep else None
    except ValueError:
        return None


def get_course(name_or_course: str | Course | dict) -> Course:
    """Resolve a preset name, a variant name (``variant-36-1001``: :func:`course_variant`), a Course, or
    a dict ``{"segments": [...], **course_fields}``."""
    if isinstance(name_or_course, Course):
        return name_or_course
    if isinstance(name_or_course, str):
        if name_or_course not in PRESETS:
            variant = _parse_variant(name_or_course)
            if variant is not None:
                return variant
            raise ValueError(f"course={name_or_course!r} is not a preset; allowed: {sorted(PRESETS)}, or "
                             f"{VARIANT_PREFIX}<angle in [0, 60]>-<seed>: a course of the variant family")
        return PRESETS[name_or_course]
    if isinstance(name_or_course, dict):
        d = dict(name_or_course)
        segs = d.pop("segments", None)
        if not isinstance(segs, (list, tuple)):
            raise ValueError(f"course.segments={segs!r} must be a list of segment dicts")
        allowed = {"width", "friction", "spawn_x", "name"}
        bad = set(d) - allowed
        if bad:
            raise ValueError(f"course keys {sorted(bad)} are unknown; "
                             f"allowed: {sorted(allowed | {'segments'})}")
        return Course(tuple(s if not isinstance(s, dict) else segment_from_dict(s) for s in segs), **d)
    raise ValueError(f"course={name_or_course!r} must be a preset name (one of {sorted(PRESETS)}), "
                     f"a Course or a dict")
