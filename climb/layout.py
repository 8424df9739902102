"""Laying a course's segments out end to end: its terrain boxes, height profiles and segment bounds.

A curriculum lays a course out again for every level (a new slope angle at every reset, for the worst
scheduler), so this is built for speed:

1. the *template* of a segment sequence holds every box in the frame of its segment (the segment built
   level, at the origin), with its role and segment; it depends on everything but the slope angles, so
   it is built once per shape of course (cached) with the segments' own ``build``;
2. a layout places the template at the segments' angles with a few array operations: segment j starts
   where segment j-1 ended (a plank of length L at angle a spans L (cos a, sin a); steps do not turn), and
   a box centred at (s, v) in its segment's frame lands at start + s (cos a, sin a) + v (-sin a, cos a);
3. the height profile follows (:func:`~climb.geometry.upper_envelope`), and the surface with cuts filled
   in: the polyline through the segments' ends where that is exact (:func:`junction_surface`), else the
   envelope of the uncut planks.

:class:`~climb.geometry.Box` objects are made only on demand (:func:`boxes`). Pure NumPy.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import fields, replace
from typing import Any

import numpy as np

from climb.geometry import SLAB_THICKNESS, Box, HeightProfile, slab
from climb.segments import SEGMENT_TYPES, Segment, Steps

__all__ = ["END_APRON", "START_APRON", "boxes", "junction_surface", "layout"]

#: Level ground added behind x = 0 so the Ant cannot fall off backwards at once (m).
START_APRON = 2.0
#: Level ground added after the end of the course, at the final height (m).
END_APRON = 3.0

_CACHE_SIZE = 64
_LAYOUTS: OrderedDict[tuple, dict[str, Any]] = OrderedDict()   # segments -> layout
_TEMPLATES: OrderedDict[tuple, dict[str, Any]] = OrderedDict()  # shape (all but the angles) -> template
#: Per segment type, the fields a template depends on (all but the angle).
_SHAPE_FIELDS = {cls: tuple(f.name for f in fields(cls) if f.name != "angle_deg")
                 for cls in SEGMENT_TYPES.values()}
_START = slab(-START_APRON, 0.0, 0.0, 0.0, START_APRON, 0.0, -SLAB_THICKNESS, -1, "apron")


def _cached(cache: OrderedDict, key: tuple, make) -> Any:
    hit = cache.get(key)
    if hit is None:
        hit = cache[key] = make()
        if len(cache) > _CACHE_SIZE:
            cache.popitem(last=False)
    else:
        cache.move_to_end(key)
    return hit


def _template(segs: tuple[Segment, ...]) -> dict[str, Any]:
    """Every box of ``segs`` in its segment's frame: columns s, v (centre), half_length, half_thickness."""
    local, seg_of, roles, length, fixed = [], [], [], [], []
    for i, seg in enumerate(segs):
        flat = replace(seg, angle_deg=0.0) if "angle_deg" in seg.__dataclass_fields__ else seg
        built, x1, z1 = flat.build(0.0, 0.0, i)
        local += [(b.cx, b.cz, b.half_length, b.half_thickness) for b in built]
        seg_of += [i] * len(built)
        roles += [b.role for b in built]
        turns = not isinstance(seg, Steps)  # a plank turns with its angle; a staircase keeps its rise
        length.append(x1 if turns else 0.0)
        fixed.append((0.0, 0.0) if turns else (x1, z1))
    loc = np.array(local)
    return {"s": loc[:, 0], "v": loc[:, 1], "half": loc[:, 2:], "seg": np.array(seg_of),
            "length": np.array(length), "fixed": np.array(fixed),
            "roles": ("apron", *roles, "apron"), "seg_ids": (-1, *seg_of, -1)}


def junction_surface(segs: tuple[Segment, ...]) -> bool:
    """Whether the surface (cuts filled in) is the polyline through the segments' end points.

    It is for planks (no steps) laid end to end, unless at a crest (up at a1, then down at a2) the
    planks' end faces, perpendicular to them, rise above the next plank: when a1 - a2 > 90 degrees.
    """
    angles = [float(s.angle_deg) for s in segs]
    return not any(isinstance(s, Steps) for s in segs) and not any(
        a1 > 0.0 > a2 and a1 - a2 > 89.0 for a1, a2 in zip(angles, angles[1:], strict=False))


def layout(segs: tuple[Segment, ...]) -> dict[str, Any]:
    """The layout of ``segs`` (cached): ``box_array`` (n, 5) and ``roles`` of the boxes (aprons first and
    last), ``length``, ``end_height``, ``seg_x0`` (array), ``seg_starts`` / ``seg_ends`` ((x, z) lists),
    ``seg_slope`` (degrees; the mean slope of steps), ``profile``, ``surface``, ``top``."""
    return _cached(_LAYOUTS, segs, lambda: _lay_out(segs))


def _lay_out(segs: tuple[Segment, ...]) -> dict[str, Any]:
    shape = tuple((type(s), *(getattr(s, f) for f in _SHAPE_FIELDS[type(s)])) for s in segs)
    t = _cached(_TEMPLATES, shape, lambda: _template(segs))
    m = len(segs)
    a = np.radians([float(s.angle_deg) for s in segs])
    u = np.empty((m, 2))
    u[:, 0], u[:, 1] = np.cos(a), np.sin(a)                 # each segment's direction along its surface
    ends = np.cumsum(t["length"][:, None] * u + t["fixed"], axis=0)
    starts = np.empty((m, 2))
    starts[0] = 0.0
    starts[1:] = ends[:-1]
    j = t["seg"]
    uj = u[j]
    n = len(j)
    arr = np.empty((n + 2, 5))
    # start + s u + v n, n = (-sin a, cos a): the same sums, in the same order, as geometry.slab
    arr[1:-1, 0] = starts[j, 0] + t["s"] * uj[:, 0] - t["v"] * uj[:, 1]
    arr[1:-1, 1] = starts[j, 1] + t["s"] * uj[:, 1] + t["v"] * uj[:, 0]
    arr[1:-1, 2:4] = t["half"]
    arr[1:-1, 4] = a[j]
    (length, end_z), = ends[-1:].tolist()
    arr[0] = (_START.cx, _START.cz, _START.half_length, _START.half_thickness, 0.0)
    arr[-1] = (length + 0.5 * END_APRON, end_z - 0.5 * SLAB_THICKNESS, 0.5 * END_APRON,
               0.5 * SLAB_THICKNESS, 0.0)
    profile = HeightProfile(arr)  # below: 10 m under the lowest box corner (and under 0)
    starts_l, ends_l = [tuple(p) for p in starts.tolist()], [tuple(p) for p in ends.tolist()]
    if not any(hasattr(s, "cuts") for s in segs):  # no grooves, no potholes: the surface is the terrain
        surface = profile
    elif junction_surface(segs):
        px = [-START_APRON, 0.0, *(e[0] for e in ends_l), length + END_APRON]
        pz = [0.0, 0.0, *(e[1] for e in ends_l), end_z]
        surface = HeightProfile.from_polyline(np.array(px), np.array(pz), profile.below)
    else:
        uncut = [_START]
        for i, (seg, (x0, z0)) in enumerate(zip(segs, starts_l, strict=True)):
            uncut += seg.build(x0, z0, i, cut=False)[0]
        uncut.append(Box(*arr[-1].tolist(), -1, "apron"))
        surface = HeightProfile(uncut, profile.below)
    return {
        "box_array": arr, "roles": t["roles"], "seg_ids": t["seg_ids"], "length": length,
        "end_height": end_z,
        "seg_x0": starts[:, 0].copy(), "seg_starts": starts_l, "seg_ends": ends_l,
        "seg_slope": [s.mean_slope_deg if isinstance(s, Steps) else float(s.angle_deg) for s in segs],
        "profile": profile, "surface": surface, "top": float(profile.zp.max()),
    }


def boxes(lay: dict[str, Any]) -> list[Box]:
    """The :class:`~climb.geometry.Box` objects of a layout (made once, on first use)."""
    if "boxes" not in lay:
        lay["boxes"] = [Box(*row, seg, role) for row, seg, role in
                        zip(lay["box_array"].tolist(), lay["seg_ids"], lay["roles"], strict=True)]
    return lay["boxes"]
