"""Compile a :class:`~climb.courses.Course` and the Ant into a MuJoCo model with MjSpec, and move the
terrain of a compiled model to another course of the same structure without compiling.

The Ant is Gymnasium's bundled ``ant.xml`` (the Ant-v5 robot: RK4, 0.01 s timestep, gear 150);
its floor plane is removed and the course's boxes are added to the world body, which then holds the
terrain geoms only. Compiled models are cached per course (courses are frozen and hashable; a small
LRU), so switching back to a course seen before costs no recompilation.

In-place edits (:func:`edit_terrain`): courses with the same :func:`terrain_signature` (the same
number of boxes, each of the same role) compile to models that differ only in real-valued terrain
fields. MuJoCo documents ``geom_pos`` / ``geom_quat`` / ``geom_size`` / ``geom_rbound`` /
``geom_aabb`` as unsafe to change alone, because the compiler derives more from them; an edit
therefore writes everything a compile derives from the terrain:

1. the boxes' ``geom_pos``, ``geom_quat``, ``geom_size``, ``geom_friction``, ``geom_rgba`` (from
   :func:`terrain_arrays`, the same numbers :func:`make_spec` hands the compiler);
2. what the compiler derives per geom: ``geom_aabb`` (a box's local box is its half sizes),
   ``geom_rbound`` (its half diagonal), ``geom_sameframe`` (whether the box's frame is the world's, up
   to the compiler's 1e-6; the kinematics then copy the body's frame instead of composing);
3. the boxes of the world body's collision tree, ``bvh_aabb``, refitted on the tree's shape
   (:mod:`climb.bvh`: a valid tree for the moved geoms; the contacts MuJoCo finds, and their order, do
   not depend on its shape);
4. the model statistics that depend on the terrain, ``stat.center`` and ``stat.extent`` (the centre and
   size of the bounding box of bodies, joints, sites and geoms at ``qpos0``: the box of the Ant's part
   is computed once per compile, ``CompiledCourse.ant_box``). Nothing else the compiler computes at
   ``qpos0`` (inertias, ``dof_invweight0``, ``stat.meansize``...) involves the world body's geoms.

The edited model then equals a fresh compile of the new course in every numeric field but the world
tree's (whose shape stays that of the compile the model came from) and its name, and steps the same
trajectories (tests/climb/test_level_change.py compares all fields, the tree's boxes against the geoms
they must hold, and trajectories).
"""

from __future__ import annotations

import copy
import functools
import os
from dataclasses import dataclass, replace

import gymnasium
import mujoco
import numpy as np

from climb.bvh import WorldTree, refit_world_bvh, world_tree
from climb.courses import Course

ANT_XML = os.path.join(os.path.dirname(gymnasium.__file__), "envs", "mujoco", "assets", "ant.xml")
FOOT_GEOMS = ("left_ankle_geom", "right_ankle_geom", "third_ankle_geom", "fourth_ankle_geom")
TERRAIN_PREFIX = "terrain_"
#: Geom group of the terrain (the Ant's geoms are in group 0); visible in the default render options.
TERRAIN_GROUP = 2
_ROLE_RGBA = {"surface": (0.55, 0.6, 0.65, 1.0), "floor": (0.35, 0.3, 0.3, 1.0),
              "apron": (0.45, 0.55, 0.45, 1.0)}


#: Compiled models kept per course; a level change that keeps the structure never gets here.
COMPILE_CACHE_SIZE = 16


@dataclass(frozen=True)
class CompiledCourse:
    """A compiled model plus the ids the environment needs every step.

    Attributes:
        model: the MjModel (shared through the compile cache, so read-only: an env that edits it in
            place works on its own copy, :meth:`copy`; each env owns its MjData).
        torso_body: body id of the torso; ``torso_geom``: geom id of the torso sphere.
        foot_geoms: geom ids of the four lower legs, shape (4,).
        terrain_geoms: (first, last+1) geom id range of the terrain boxes: the world body's geoms.
        signature: :func:`terrain_signature` of the course it was compiled for.
    """

    model: mujoco.MjModel
    torso_body: int
    torso_geom: int
    foot_geoms: np.ndarray
    terrain_geoms: tuple[int, int]
    signature: tuple[str, ...] = ()
    ant_box: tuple[tuple[float, ...], tuple[float, ...]] = ((), ())
    """(min xyz, max xyz) of everything but the terrain at ``qpos0``, as ``stat`` takes it."""
    tree: WorldTree | None = None
    """The shape of the world body's collision tree (:func:`climb.bvh.world_tree`)."""

    def copy(self) -> CompiledCourse:
        """The same with a private copy of the model (``mj_copyModel``), safe to edit in place."""
        return replace(self, model=copy.copy(self.model))


def terrain_signature(course: Course) -> tuple[str, ...]:
    """The structure of a course's terrain: the role of each box, in order.

    Two courses with the same signature compile to the same geoms (same number, order, type and
    integer attributes), so one's model can be edited in place into the other's (:func:`edit_terrain`).
    """
    return course.box_roles()


def terrain_arrays(course: Course) -> dict[str, np.ndarray]:
    """Per terrain box, the geom values handed to the compiler: ``pos`` (n, 3), ``quat`` (n, 4),
    ``size`` (n, 3) half sizes, ``rgba`` (n, 4); and ``friction`` (3,) (sliding, torsional, rolling)."""
    arr = course.box_array()
    n = len(arr)
    half = -0.5 * arr[:, 4]  # a box's own x axis is (cos a, 0, sin a): a rotation about world y by -a
    zeros = np.zeros(n)
    return {
        "pos": np.stack([arr[:, 0], zeros, arr[:, 1]], axis=1),
        "quat": np.stack([np.cos(half), zeros, np.sin(half), zeros], axis=1),
        "size": np.stack([arr[:, 2], np.full(n, 0.5 * course.width), arr[:, 3]], axis=1),
        "rgba": np.array([_ROLE_RGBA[role] for role in terrain_signature(course)]),
        "friction": np.array([course.friction, 0.005, 0.0001]),
    }


def make_spec(course: Course) -> mujoco.MjSpec:
    """MjSpec of the Ant on ``course`` (not compiled), for callers that want to edit it further."""
    spec = mujoco.MjSpec.from_file(ANT_XML)
    spec.modelname = f"ant_climb_{course.name}"
    spec.delete(spec.geom("floor"))
    t = terrain_arrays(course)
    friction = t["friction"].tolist()
    for i, (pos, quat, size, rgba) in enumerate(zip(t["pos"].tolist(), t["quat"].tolist(), t["size"].tolist(),
                                                    t["rgba"].tolist(), strict=True)):
        spec.worldbody.add_geom(
            name=f"{TERRAIN_PREFIX}{i}", type=mujoco.mjtGeom.mjGEOM_BOX, size=size, pos=pos, quat=quat,
            # priority makes the terrain's friction the contact friction even when it is lower than the
            # Ant's own 1.0 (MuJoCo would otherwise take the maximum of the two).
            friction=friction, priority=1, conaffinity=1, contype=1, condim=3, rgba=rgba,
            group=TERRAIN_GROUP)
    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 960
    return spec


@functools.lru_cache(maxsize=COMPILE_CACHE_SIZE)
def compile_course(course: Course) -> CompiledCourse:
    """Compile (cached) the Ant on ``course``."""
    model = make_spec(course).compile()
    geom_ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"{TERRAIN_PREFIX}{i}")
                for i in range(len(course.boxes()))]
    lo, hi = min(geom_ids), max(geom_ids) + 1
    # edit_terrain relies on this: the world body holds exactly the terrain boxes, in order
    assert (lo, hi - lo) == (model.body_geomadr[0], model.body_geomnum[0]) and geom_ids == list(range(lo, hi))
    return CompiledCourse(
        model=model,
        torso_body=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "torso"),
        torso_geom=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "torso_geom"),
        foot_geoms=np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in FOOT_GEOMS]),
        terrain_geoms=(lo, hi),
        signature=terrain_signature(course),
        ant_box=_ant_box(model, hi),
        tree=world_tree(model),
    )


def _ant_box(model: mujoco.MjModel, first_ant_geom: int) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Bounding box (min xyz, max xyz) at ``qpos0`` of the bodies, joint anchors, sites and non-terrain
    geoms (each a sphere of its ``geom_rbound``): the part of the ``stat`` box no terrain edit changes."""
    d = mujoco.MjData(model)  # at qpos0
    mujoco.mj_kinematics(model, d)
    r = model.geom_rbound[first_ant_geom:, None]
    if np.any(r <= 0):
        raise ValueError("the Ant's geoms must have a bounding radius (no planes or height fields)")
    gx = d.geom_xpos[first_ant_geom:]
    pts = np.concatenate([d.xpos[1:], d.xipos[1:], d.xanchor, d.site_xpos])
    lo = np.minimum(pts.min(axis=0), (gx - r).min(axis=0))
    hi = np.maximum(pts.max(axis=0), (gx + r).max(axis=0))
    return tuple(lo.tolist()), tuple(hi.tolist())


_BODY = int(mujoco.mjtSameFrame.mjSAMEFRAME_BODY)
_BODYROT = int(mujoco.mjtSameFrame.mjSAMEFRAME_BODYROT)


def edit_terrain(cc: CompiledCourse, course: Course) -> None:
    """Move the terrain of ``cc.model`` (a private copy, :meth:`CompiledCourse.copy`) to ``course`` in place.

    ``course`` must have ``cc.signature``. See the module docstring for what is written; afterwards the
    model equals ``compile_course(course).model`` in every numeric field but the world body's collision
    tree (valid, of the old shape). An MjData of the model keeps
    the old terrain poses (``geom_xpos``) until its next ``mj_forward`` (a reset does one).

    Written column by column straight from the course's box array with :func:`terrain_arrays`'s formulas
    (a curriculum runs this at every reset, and its cost is mostly the number of NumPy calls). What the
    signature fixes is not written: the roles (``geom_rgba``), the zero centres of the local boxes.
    """
    if terrain_signature(course) != cc.signature:
        raise ValueError(f"course {course.name!r} has another terrain structure than the compiled model; "
                         "compile it instead")
    m = cc.model
    lo, hi = cc.terrain_geoms
    arr = course.box_array()
    half = -0.5 * arr[:, 4]
    pos, quat, size = m.geom_pos[lo:hi], m.geom_quat[lo:hi], m.geom_size[lo:hi]
    pos[:, 0], pos[:, 2] = arr[:, 0], arr[:, 1]          # y stays 0
    quat[:, 0], quat[:, 2] = np.cos(half), np.sin(half)  # x and z stay 0
    size[:, 0], size[:, 1], size[:, 2] = arr[:, 2], 0.5 * course.width, arr[:, 3]
    m.geom_aabb[lo:hi, 3:] = size                        # a box's local box: centre 0, its half sizes
    m.geom_friction[lo:hi] = (course.friction, 0.005, 0.0001)
    sq = size * size
    r = np.sqrt(sq[:, 0] + sq[:, 1] + sq[:, 2])          # the compiler's order of the sum
    m.geom_rbound[lo:hi] = r
    # each box's world box (a box turned by a about y spans c*hl + |s|*ht along x, |s|*hl + c*ht along z),
    # 1 nm wider than exact so that rounding never makes a box of the collision tree too small
    c, s = np.cos(arr[:, 4]), np.abs(np.sin(arr[:, 4]))
    leaf = np.empty((len(arr), 6))
    ex = c * arr[:, 2] + s * arr[:, 3] + 1e-9
    ez = s * arr[:, 2] + c * arr[:, 3] + 1e-9
    leaf[:, 0], leaf[:, 3] = arr[:, 0] - ex, arr[:, 0] + ex
    leaf[:, 2], leaf[:, 5] = arr[:, 1] - ez, arr[:, 1] + ez
    leaf[:, 1], leaf[:, 4] = -size[:, 1] - 1e-9, size[:, 1] + 1e-9
    # geom_sameframe as the compiler decides it (frames equal to 1e-6): a box turned by less than that is
    # taken as level (BODYROT), one also centred at the origin as the body's frame itself (BODY)
    eps = 1e-6
    rot = (np.abs(quat[:, 2]) < eps) & (np.abs(np.abs(quat[:, 0]) - 1.0) < eps)
    sameframe = m.geom_sameframe[lo:hi]
    np.multiply(rot, _BODYROT, out=sameframe, casting="unsafe")
    null = rot & (np.abs(pos[:, 0]) < eps) & (np.abs(pos[:, 2]) < eps)
    x, z = pos[:, 0], pos[:, 2]
    if null.any():  # the kinematics put such a geom at the body's origin
        sameframe[null] = _BODY
        x, z = np.where(null, 0.0, x), np.where(null, 0.0, z)
    refit_world_bvh(m, cc.tree, leaf)
    # stat's box (MuJoCo's setStat: every geom a sphere of its rbound, at its place at qpos0, which for the
    # world body's geoms is geom_pos; y is 0 for all), with the Ant's part of it
    rmax = float(r.max())
    (a_lo, a_hi) = cc.ant_box
    box_lo = (min(a_lo[0], float((x - r).min())), min(a_lo[1], -rmax), min(a_lo[2], float((z - r).min())))
    box_hi = (max(a_hi[0], float((x + r).max())), max(a_hi[1], rmax), max(a_hi[2], float((z + r).max())))
    stat = m.stat
    stat.center[:] = [(a + b) * 0.5 for a, b in zip(box_lo, box_hi, strict=True)]
    if box_hi[0] > box_lo[0]:
        stat.extent = max(1e-5, *(b - a for a, b in zip(box_lo, box_hi, strict=True)))
    stat.extent = max(stat.extent, 2 * stat.meansize)


def ray_height(model: mujoco.MjModel, data: mujoco.MjData, x: float, y: float = 0.0,
               z_from: float = 100.0) -> float:
    """Height of the first terrain surface hit by a vertical ray cast down at (x, y); NaN if none."""
    geomid = np.zeros(1, dtype=np.int32)
    groups = np.zeros(6, dtype=np.uint8)
    groups[TERRAIN_GROUP] = 1  # terrain only: the Ant's own geoms never block the ray
    d = mujoco.mj_ray(model, data, np.array([x, y, z_from]), np.array([0.0, 0.0, -1.0]), groups, True, -1,
                      geomid)
    return float("nan") if d < 0 else z_from - d
