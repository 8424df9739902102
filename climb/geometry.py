"""Terrain geometry: solid slabs in the x-z plane and the exact height profile they make.

Every segment of a course (:mod:`climb.segments`) is turned into a few :class:`Box` slabs; the MuJoCo
builder (:mod:`climb.terrain`) and the analytic :class:`HeightProfile` both consume that single list,
so what the Ant stands on and what it observes cannot drift apart. Grooves and potholes are *cuts*:
intervals along the surface where the top is lowered by a depth measured perpendicular to the surface
(:func:`cut_slabs`). Their walls are therefore perpendicular to the slope (a real step for a foot
pushing up-slope), which is why the height profile is the exact upper envelope of rotated rectangles
rather than a formula per segment.

This module imports nothing but NumPy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: Thickness (m) of every terrain slab. Cuts (grooves, potholes) must be shallower than this.
SLAB_THICKNESS = 0.5


@dataclass(frozen=True)
class Box:
    """A terrain slab in the x-z plane, spanning the full course width in y.

    ``(cx, cz)`` is the centre, ``half_length`` the half extent along the box's own axis
    ``u = (cos angle, sin angle)``, ``half_thickness`` the half extent along ``n = (-sin, cos)``.
    ``segment`` is the index of the course segment it belongs to (-1 for the aprons), ``role``
    one of "surface", "floor" (bottom of a cut), "apron".
    """

    cx: float
    cz: float
    half_length: float
    half_thickness: float
    angle: float
    segment: int
    role: str

    def vertices(self) -> np.ndarray:
        """Corner points, shape (4, 2) as (x, z)."""
        c, s = math.cos(self.angle), math.sin(self.angle)
        u = np.array([c, s]) * self.half_length
        n = np.array([-s, c]) * self.half_thickness
        ctr = np.array([self.cx, self.cz])
        return np.stack([ctr - u - n, ctr + u - n, ctr + u + n, ctr - u + n])

    def top_chain(self) -> tuple[np.ndarray, np.ndarray]:
        """Upper boundary of the rectangle as a polyline (x increasing), arrays of shape (k,), k<=3."""
        v = [tuple(p) for p in self.vertices().tolist()]
        # Leftmost and rightmost corners (ties, i.e. vertical sides: the higher one).
        i_l = min(range(4), key=lambda i: (v[i][0], -v[i][1]))
        i_r = max(range(4), key=lambda i: (v[i][0], v[i][1]))
        left, right = v[i_l], v[i_r]
        pts = [left]
        rest = [v[i] for i in range(4) if i not in (i_l, i_r)]
        if right[0] > left[0] and rest:
            top = max(rest, key=lambda p: p[1])
            line_z = left[1] + (right[1] - left[1]) * (top[0] - left[0]) / (right[0] - left[0])
            if top[1] > line_z + 1e-12 and left[0] < top[0] < right[0]:
                pts.append(top)
        pts.append(right)
        return np.array([p[0] for p in pts]), np.array([p[1] for p in pts])


def slab(x0: float, z0: float, angle: float, s0: float, s1: float, v_top: float, v_bot: float,
          segment: int, role: str) -> Box:
    """Box covering surface coordinates s in [s0, s1], v in [v_bot, v_top] from origin (x0, z0)."""
    c, s = math.cos(angle), math.sin(angle)
    sc, vc = 0.5 * (s0 + s1), 0.5 * (v_top + v_bot)
    return Box(cx=x0 + sc * c - vc * s, cz=z0 + sc * s + vc * c, half_length=0.5 * (s1 - s0),
               half_thickness=0.5 * (v_top - v_bot), angle=angle, segment=segment, role=role)


def cut_slabs(x0: float, z0: float, angle: float, length: float, cuts: list[tuple[float, float, float]],
               segment: int) -> list[Box]:
    """Slabs for a (possibly inclined) plank of surface length ``length`` with cuts.

    ``cuts`` are disjoint (s_start, s_end, depth) intervals sorted by s; depth is perpendicular.
    The solid is one base slab below the deepest cut, a "land" slab on it between cuts, and a fill
    slab in each cut shallower than the deepest: n + 2 boxes for n equal grooves instead of 2n + 1
    (MuJoCo's per-step cost grows with the number of geoms).
    """
    if not cuts:
        return [slab(x0, z0, angle, 0.0, length, 0.0, -SLAB_THICKNESS, segment, "surface")]
    d_max = max(d for _, _, d in cuts)
    boxes = [slab(x0, z0, angle, 0.0, length, -d_max, -SLAB_THICKNESS, segment, "floor")]
    s_prev = 0.0
    for a, b, d in cuts:
        if a > s_prev:
            boxes.append(slab(x0, z0, angle, s_prev, a, 0.0, -d_max, segment, "surface"))
        if d < d_max:
            boxes.append(slab(x0, z0, angle, a, b, -d, -d_max, segment, "floor"))
        s_prev = b
    if length > s_prev:
        boxes.append(slab(x0, z0, angle, s_prev, length, 0.0, -d_max, segment, "surface"))
    return boxes


class HeightProfile:
    """Exact terrain height z(x): the upper envelope of the course's boxes.

    Built once per course; :meth:`height` is a single ``np.interp`` so it is cheap enough to call
    every environment step. At a vertical wall the polyline has two points at the same x; the
    height exactly at that x is either side (callers never rely on it).
    """

    def __init__(self, boxes: list[Box], below: float) -> None:
        chains = [b.top_chain() for b in boxes]
        xs = np.unique(np.concatenate([c[0] for c in chains]))
        lo = np.array([c[0][0] for c in chains])
        hi = np.array([c[0][-1] for c in chains])
        px: list[float] = []
        pz: list[float] = []
        for k in range(len(xs) - 1):
            xl, xr = xs[k], xs[k + 1]
            cover = np.nonzero((lo <= xl + 1e-12) & (hi >= xr - 1e-12))[0]
            if len(cover) == 0:
                pts = [(xl, below), (xr, below)]
            else:
                zl = np.array([np.interp(xl, *chains[i]) for i in cover])
                zr = np.array([np.interp(xr, *chains[i]) for i in cover])
                cand = [xl, xr]
                for i in range(len(cover)):
                    for j in range(i + 1, len(cover)):
                        dl, dr = zl[i] - zl[j], zr[i] - zr[j]
                        if dl * dr < 0:
                            cand.append(xl + (xr - xl) * dl / (dl - dr))
                cand = sorted(cand)
                t = (np.array(cand) - xl) / (xr - xl)
                zc = np.max(zl[:, None] + (zr - zl)[:, None] * t[None, :], axis=0)
                pts = list(zip(cand, zc, strict=True))
            for x, z in pts:
                if px and abs(px[-1] - x) < 1e-12 and abs(pz[-1] - z) < 1e-12:
                    continue
                px.append(float(x))
                pz.append(float(z))
        self.xp = np.array(px)
        self.zp = np.array(pz)
        self.below = below

    def height(self, x: float | np.ndarray) -> float | np.ndarray:
        """Terrain height at x (scalar or array of any shape); ``below`` outside the terrain."""
        return np.interp(x, self.xp, self.zp, left=self.below, right=self.below)
