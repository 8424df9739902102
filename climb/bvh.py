"""The world body's bounding volume hierarchy, refitted after the terrain geoms were moved in place.

MuJoCo's midphase collides the world body's geoms against each Ant body through a static tree of
axis-aligned boxes that the compiler builds once (``mjModel.bvh_*``; documented as unsafe to leave stale
when ``geom_pos`` / ``geom_quat`` / ``geom_size`` change: a stale box can hide a collision). After an
in-place edit (:func:`climb.terrain.edit_terrain`) the tree keeps its shape (the one the compiler chose
for the variant the model was compiled for) and gets new boxes, bottom-up: a leaf's box is its geom's
box in the world frame, an inner node's the union of its leaves'. That is a valid hierarchy for the moved
geoms, so collision finds the same contacts as with the tree a fresh compile would build, in the same
order: MuJoCo sorts each body pair's contacts by geom ids after the traversal
(``engine_collision_driver.c``, ``contactSort``), so the shape only changes which boxes are tested on
the way, not the result.

:func:`world_tree` reads the tree's shape once per model; :func:`refit_world_bvh` writes the boxes: a
handful of NumPy calls (a curriculum may run it at every reset). The world body is body 0, whose frame
and inertial frame are the world's, so the boxes need no frame change. Pure NumPy on MjModel arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["WorldTree", "refit_world_bvh", "world_tree"]


@dataclass(frozen=True)
class WorldTree:
    """The shape of the world body's tree: its nodes ``nodes`` (a slice of the model's ``bvh_*``), the
    geom index (from the world body's first geom) at each leaf slot in depth-first order ``order``, and
    ``bounds``: every node's leaves as the slots [lo, hi), interleaved (lo0, hi0, lo1, hi1, ...) for
    ``np.ufunc.reduceat``."""

    nodes: slice
    order: np.ndarray
    bounds: np.ndarray


def world_tree(model) -> WorldTree:
    """The shape of the world body's tree in ``model`` (an ``mujoco.MjModel``), read once per model."""
    g0, ng = int(model.body_geomadr[0]), int(model.body_geomnum[0])
    adr, num = int(model.body_bvhadr[0]), int(model.body_bvhnum[0])
    if ng == 0 or num < 1:
        raise ValueError(f"the world body has {ng} geoms and {num} BVH nodes: nothing to refit")
    child = model.bvh_child[adr:adr + num].tolist()
    nodeid = model.bvh_nodeid[adr:adr + num].tolist()
    order: list[int] = []
    lo, hi = [0] * num, [0] * num

    def visit(node: int) -> None:  # depth first, left first: every node's leaves are consecutive slots
        lo[node] = len(order)
        left, right = child[node]
        if left < 0 and right < 0:
            order.append(nodeid[node] - g0)
        for c in (left, right):
            if c >= 0:
                visit(c)
        hi[node] = len(order)

    visit(0)
    if sorted(order) != list(range(ng)):
        raise ValueError("the world body's tree does not hold each of its geoms once (a geom without "
                         "contype and conaffinity?): it cannot be refitted")
    return WorldTree(slice(adr, adr + num), np.array(order), np.stack([lo, hi], axis=1).ravel())


def refit_world_bvh(model, tree: WorldTree, leaf: np.ndarray) -> None:
    """Write the world body's tree boxes for geom boxes ``leaf`` (n, 6), each (min xyz, max xyz) in the
    world frame, in geom order (see :func:`world_tree` for ``tree``)."""
    n = len(leaf)
    padded = np.empty((n + 1, 6))  # a spare row: reduceat's slice starts must be < len
    padded[:n] = leaf[tree.order]
    lo = np.minimum.reduceat(padded[:, :3], tree.bounds)[::2]
    hi = np.maximum.reduceat(padded[:, 3:], tree.bounds)[::2]
    boxes = model.bvh_aabb[tree.nodes]
    np.add(hi, lo, out=boxes[:, :3])
    boxes[:, :3] *= 0.5   # (centre, half size), as the compiler stores them
    np.subtract(hi, lo, out=boxes[:, 3:])
    boxes[:, 3:] *= 0.5
