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
from typing import NamedTuple

import numpy as np

#: Thickness (m) of every terrain slab. Cuts (grooves, potholes) must be shallower than this.
SLAB_THICKNESS = 0.5


class Box(NamedTuple):
    """A terrain slab in the x-z plane, spanning the full course width in y.

    ``(cx, cz)`` is the centre, ``half_length`` the half extent along the box's own axis
    ``u = (cos angle, sin angle)``, ``half_thickness`` the half extent along ``n = (-sin, cos)``.
    ``segment`` is the index of the course segment it belongs to (-1 for the aprons), ``role``
    one of "surface", "floor" (bottom of a cut), "apron". (A named tuple, not a dataclass: a curriculum
    lays out a course per level, and making these is a good part of it.)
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


def box_array(boxes: list[Box]) -> np.ndarray:
    """The boxes as one array, shape (n, 5): columns cx, cz, half_length, half_thickness, angle."""
    return np.array([(b.cx, b.cz, b.half_length, b.half_thickness, b.angle) for b in boxes], dtype=float)


def top_pieces(arr: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The straight pieces of the upper boundary of every box of :func:`box_array`.

    Returns (x0, z0, x1, z1), each of shape (k,), x0 < x1: every box's top face (top-left to top-right
    corner), then the right end face of each box tilted up (top-right to bottom-right corner: it faces
    up), then the left end face of each box tilted down (bottom-left to top-left); a level box's end
    faces are vertical.
    """
    return _pieces(arr)[:4]


def _pieces(arr: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    """:func:`top_pieces` and the lowest corner's height."""
    c, s = np.cos(arr[:, 4]), np.sin(arr[:, 4])
    ux, uz, nx, nz = c * arr[:, 2], s * arr[:, 2], -s * arr[:, 3], c * arr[:, 3]
    cx, cz = arr[:, 0], arr[:, 1]
    up, down = s > 0.0, s < 0.0
    dx, dz = cx - ux + nx, cz - uz + nz          # top-left corner (Box.vertices()[3])
    tx, tz = cx + ux + nx, cz + uz + nz          # top-right corner ([2])
    bx, bz = (cx + ux - nx)[up], (cz + uz - nz)[up]          # bottom-right corner ([1]) of the up boxes
    ax, az = (cx - ux - nx)[down], (cz - uz - nz)[down]      # bottom-left corner ([0]) of the down boxes
    lowest = float((cz - np.abs(uz) - nz).min())  # the lower of the two bottom corners, of every box
    return (np.concatenate((dx, tx[up], ax)), np.concatenate((dz, tz[up], az)),
            np.concatenate((tx, bx, dx[down])), np.concatenate((tz, bz, dz[down])), lowest)


def _envelope_of_lines(xl: float, xr: float, zl: np.ndarray, zr: np.ndarray) -> list[tuple[float, float]]:
    """Exact upper envelope on [xl, xr] of the lines through (xl, zl[i]) and (xr, zr[i])."""
    cand = [xl, xr]
    for i in range(len(zl)):
        for j in range(i + 1, len(zl)):
            dl, dr = zl[i] - zl[j], zr[i] - zr[j]
            if dl * dr < 0:
                cand.append(xl + (xr - xl) * dl / (dl - dr))
    cand.sort()
    t = (np.array(cand) - xl) / (xr - xl)
    zc = np.max(zl[:, None] + (zr - zl)[:, None] * t[None, :], axis=0)
    return list(zip(cand, zc.tolist(), strict=True))


#: Outside the terrain, profiles report this far (m) below the terrain's lowest point (and below 0).
BELOW_DEPTH = 10.0


def upper_envelope(arr: np.ndarray, below: float | None = None) -> tuple[np.ndarray, np.ndarray, float]:
    """The exact upper envelope z(x) of boxes (a :func:`box_array`), as a polyline (xp, zp).

    Every box's upper boundary is one or two straight pieces (:func:`top_pieces`). Between two
    consecutive piece ends, each piece spans the whole interval or none of it, so the envelope there is
    the line between the highest values at the two ends when one piece is highest at both (then it is
    highest in between; "highest" to 1e-12, as pieces meeting at a corner tie up to rounding), and the
    exact envelope of the few spanning pieces otherwise (two pieces cross inside the interval: rare,
    where segments of different angles meet). Outside every box the height is ``below`` (which must lie
    under every box; default: :data:`BELOW_DEPTH` under the lowest corner and under 0). A curriculum
    lays a course out per level, so this is vectorised and counts its NumPy calls (most of its cost).

    Returns:
        xp, zp (the polyline) and ``below``.
    """
    eps = 1e-12
    x0, z0, x1, z1, lowest = _pieces(arr)
    if below is None:
        below = min(lowest, 0.0) - BELOW_DEPTH
    xs = np.concatenate((x0, x1))
    xs.sort()
    distinct = np.empty(len(xs), dtype=bool)
    distinct[0] = True
    np.not_equal(xs[1:], xs[:-1], out=distinct[1:])
    xs = xs[distinct]
    # piece p spans the intervals k in [k0, k1); ends that differ by rounding only count as one
    k0 = xs.searchsorted(x0 - eps)
    k1 = xs.searchsorted(x1 + eps, side="right") - 1
    np.maximum(k1, k0, out=k1)
    n = k1 - k0
    piece = np.arange(len(x0)).repeat(n)
    k = np.arange(len(piece)) + (k0 - (n.cumsum() - n))[piece]
    slope = ((z1 - z0) / (x1 - x0))[piece]
    xk = xs[k]
    zl = z0[piece] + (xk - x0[piece]) * slope
    zr = zl + (xs[k + 1] - xk) * slope
    nint = len(xs) - 1
    top_l = np.full(nint, below)
    top_r = np.full(nint, below)
    np.maximum.at(top_l, k, zl)
    np.maximum.at(top_r, k, zr)
    single = np.zeros(nint, dtype=bool)
    single[k[(zl >= top_l[k] - eps) & (zr >= top_r[k] - eps)]] = True
    fx = np.empty(2 * nint)
    fz = np.empty(2 * nint)
    fx[0::2], fx[1::2] = xs[:-1], xs[1:]
    fz[0::2], fz[1::2] = top_l, top_r
    covered = np.zeros(nint, dtype=bool)
    covered[k] = True
    crossed = (covered & ~single).nonzero()[0]
    if len(crossed):
        px, pz = list(fx.reshape(-1, 2)), list(fz.reshape(-1, 2))
        for i in crossed:
            sel = k == i
            pts = _envelope_of_lines(float(xs[i]), float(xs[i + 1]), zl[sel], zr[sel])
            px[i] = np.array([p[0] for p in pts])
            pz[i] = np.array([p[1] for p in pts])
        fx, fz = np.concatenate(px), np.concatenate(pz)
    keep = np.empty(len(fx), dtype=bool)
    keep[0] = True
    keep[1:] = (np.abs(fx[1:] - fx[:-1]) >= eps) | (np.abs(fz[1:] - fz[:-1]) >= eps)
    return fx[keep], fz[keep], below


class HeightProfile:
    """Exact terrain height z(x): the upper envelope of the course's boxes (:func:`upper_envelope`).

    Built once per course (a curriculum builds one per level, so it is vectorised: well under a
    millisecond); :meth:`height` is a single ``np.interp`` so it is cheap enough to call every
    environment step. At a vertical wall the polyline has two points at the same x; the height exactly
    at that x is either side (callers never rely on it).
    """

    def __init__(self, boxes: list[Box] | np.ndarray, below: float | None = None) -> None:
        arr = boxes if isinstance(boxes, np.ndarray) else box_array(boxes)
        self.xp, self.zp, self.below = upper_envelope(arr, below)

    @classmethod
    def from_polyline(cls, xp: np.ndarray, zp: np.ndarray, below: float) -> HeightProfile:
        """A profile from its polyline (xp increasing; equal neighbours make a vertical wall)."""
        p = cls.__new__(cls)
        p.xp, p.zp, p.below = xp, zp, below
        return p

    def height(self, x: float | np.ndarray) -> float | np.ndarray:
        """Terrain height at x (scalar or array of any shape); ``below`` outside the terrain."""
        return np.interp(x, self.xp, self.zp, left=self.below, right=self.below)
