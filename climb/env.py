"""The Ant climbing environment (Gymnasium API) on any :class:`~climb.courses.Course`.

Long file: one env class, whose reset (options, spawn), step (physics, termination, reward terms,
info) and level changes share its state; the course geometry, layouts and compiled terrain live in
their own modules (courses, segments, geometry, layout, terrain).

Reward (the thesis, section 4.5, eq. for the steps/slope experiments)::

    r = w_fwd * v_fwd + w_up * v_up - w_ctrl * |u|^2 - w_contact * |clip(f_ext)|^2 + r_healthy

with ``v_fwd`` the torso velocity along +x (the course direction), ``v_up`` along world z, ``u``
the action and ``f_ext`` MuJoCo's per-body external contact wrenches ``cfrc_ext`` clipped to
``contact_force_range`` (as Gymnasium's Ant does). ``reward_mode="forward"`` drops ``v_up``
(thesis 4.8's second reward); ``"sparse"`` pays ``milestone_reward`` each time the torso first
passes a new multiple of ``milestone_spacing`` metres of progress along x (dense terms are still
reported in ``info`` but not paid).

Observation, shape ``(27 + 1 + n_terrain_samples [+ 78],)``, float64:

=====================  ======  ==============================================================
qpos[2:]               13      torso z, torso quaternion, 8 joint angles (Ant-v5 order)
qvel                   14      torso linear + angular velocity, 8 joint velocities
height above surface   1       torso z minus the surface height under the torso (grooves and
                               potholes filled in: ``Course.surface_height``)
terrain ahead          n       true terrain height at x + start + spacing*i (grooves, holes
                               visible; start: ``terrain_sample_start``, one spacing by default)
                               minus the surface height under the torso
cfrc_ext (optional)    78      clipped external contact wrenches of the 13 non-world bodies
=====================  ======  ==============================================================

Termination (``terminated=True``): the torso geom touches anything; torso height above the
local surface leaves ``healthy_height_range`` (Ant-v5's world-z rule would end every climb after
0.25 m of altitude, so height is measured from the surface under the torso, with grooves and
potholes filled in so that walking over a deep groove is not "too high"; on a slope segment along
the surface normal, i.e. the vertical height times cos(slope), so that an Ant standing normally on
a 45 degree slope is as healthy as on flat ground); non-finite physics
(``info["unstable"]``, see :meth:`ClimbAntEnv.step`); success (torso x passes the course end);
optionally all four feet off the ground for more than ``max_airborne_steps`` steps (thesis 4.5);
optionally no new progress of ``stall_distance`` along x within ``stall_steps`` steps
(``info["stalled"]``: standing still ends the episode rather than collecting the healthy reward).
Time limits are the registration's ``max_episode_steps`` (truncation, never termination).

``reset(options=...)`` keys (all optional; the result stays in force for later resets):

* ``"course"``: preset name, :class:`~climb.courses.Course` or course dict: switch course (``None``:
  back to the env's own, the one it was made with).
* ``"slope_deg"``: float in (-90, 90): set every slope segment of the current base course to this
  angle (flat and step segments unchanged; preset grooves follow the presets' 36 degree foothold rule,
  :meth:`~climb.courses.Course.with_slope`). ``None`` restores the base course's own angles.
* ``"friction"``: float in (0, 10]: terrain friction (default: the course's, 1.5). ``None`` restores it.
* ``"groove_depth"``: float in (0, 0.45] m: the depth of every groove (grooved slopes, and potholes
  segments with grooves), applied after ``slope_deg`` (so it overrides the foothold rule's depth).
* ``"groove_width"``: float in (0, 2] m and below the grooves' spacing: the width of every groove
  (along the surface), applied after ``slope_deg`` like ``groove_depth``.
* ``"groove_spacing"``: float in (w, 100] m, w the widest groove of the course at its current slope
  (or ``groove_width``): the spacing of those grooves. Changing it changes the number of grooves, hence
  the terrain's structure: such a level is compiled (below).
* ``"pothole_depth"``: float in (0, 0.45] m: the depth of every pothole.
* ``"start_x"``: float, or a range ``[low, high]`` drawn at every reset: spawn x (``None`` restores the
  course's ``spawn_x``); on a slope the Ant spawns pitched into it.

Each continuous option (``slope_deg``, ``friction``, ``groove_depth``, ``groove_width``, ``groove_spacing``,
``pothole_depth``) also takes a range ``[low, high]``: every reset then draws the value uniformly from it
with the env's own generator (terrain randomized within a level, as legged_gym randomizes friction and
terrain per episode), until an option replaces it. A range is checked at both ends, and every corner of a
level's ranges must fit the course (``groove_width`` at its widest below ``groove_spacing`` at its
narrowest). A range of ``groove_spacing`` changes the terrain's structure from episode to episode: each
draw is compiled (about 5 ms, cached) instead of edited in place.

Each ``None`` restores the course's own value. A value outside its range, an option the course has
no segment for (``groove_depth`` on ``slope-18``; also a kept one after a ``"course"`` switch: pass
``None`` with it) or an unknown key raises ``ValueError`` naming the option, and leaves the env's
level as it was. A curriculum level is such a dict, e.g. ``{"slope_deg": 18.0, "friction": 0.8}``.

Level changes are cheap: a level whose terrain has the structure of the current one (the same boxes
in the same roles: a new slope angle, friction, groove width or depth, pothole depth) moves the terrain
geoms of the env's own model in place (:func:`climb.terrain.edit_terrain`: the same model fields and the same
trajectories as a fresh compile of that level), without compiling. A level of another structure (another
course, or a ``groove_spacing`` that changes the number of grooves) is compiled (cached per course
variant, :func:`climb.terrain.compile_course`), and the env keeps the models of its last
``MODEL_SLOTS`` structures, so alternating between a few courses compiles each of them once.

``info`` at every step (and at reset) carries ``progress``: ``max_distance`` as a fraction of the
course from the episode's start x to its end, in [0, 1] (1.0 on success), besides positions, heights,
``max_height``, ``max_distance``, the segment, ``success`` and each reward term.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from typing import Any

import gymnasium
import mujoco
import numpy as np
from gymnasium import spaces

from climb.config import REWARD_MODES, EnvConfig, invalid_option
from climb.courses import Course, get_course
from climb.levels import (
    LEVEL_RANGES,
    RESET_OPTION_KEYS,
    check_level_option,
    corners,
    course_at_level,
)
from climb.terrain import CompiledCourse, compile_course, edit_terrain, terrain_signature

__all__ = ["LEVEL_RANGES", "MODEL_SLOTS", "REWARD_MODES", "RESET_OPTION_KEYS", "SPAWN_CLEARANCE",
           "ClimbAntEnv", "EnvConfig", "reward_terms"]

_BAD_WARNINGS = (int(mujoco.mjtWarning.mjWARN_BADQACC), int(mujoco.mjtWarning.mjWARN_BADQPOS),
                 int(mujoco.mjtWarning.mjWARN_BADQVEL))
#: Segment kinds whose surface is an inclined plane (spawn pitch, health check along its normal).
_SLOPED_KINDS = ("slope", "grooved-slope", "potholes")
#: Torso height above the local surface at spawn (the Ant-v5 model's initial 0.75 m).
SPAWN_CLEARANCE = 0.75
#: Models of this many terrain structures are kept per env (the current one included).
MODEL_SLOTS = 4

try:  # np.interp's Python wrapper (complex-number checks) costs more than the lookup itself
    from numpy._core.multiarray import interp as _interp
except ImportError:  # pragma: no cover - NumPy < 2
    def _interp(x, xp, fp, left, right):
        return np.interp(x, xp, fp, left=left, right=right)


def _check_start_x_option(v: Any) -> float | tuple[float, float] | None:
    """The ``start_x`` reset option: None, a number, or a range ``[low, high]`` every reset draws from."""
    if v is None:
        return None
    if isinstance(v, (list, tuple)) and len(v) == 2 and all(_is_number(x) for x in v):
        lo, hi = float(v[0]), float(v[1])
        if lo > hi:
            raise ValueError(f"start_x: the range {list(v)!r} has low > high")
        return (lo, hi) if lo < hi else lo
    if not _is_number(v):
        raise ValueError(f"start_x={v!r} must be a number in [-2, course length) or None, or a range "
                         "[low, high] of such numbers")
    return float(v)


def _is_number(v: Any) -> bool:
    return not isinstance(v, bool) and isinstance(v, (int, float))


def _check_start_x(x0: float, course: Course) -> None:
    if not -2.0 <= x0 < course.length:
        raise ValueError(f"start_x: {x0!r} is outside [-2, {course.length:.3f}) of course {course.name!r}")


def reward_terms(cfg: EnvConfig, dx: float, dz: float, dt: float, action: np.ndarray,
                 cfrc_ext: np.ndarray | None, healthy: bool,
                 out: np.ndarray | None = None) -> dict[str, float]:
    """Dense reward terms (thesis 4.5) as a dict, each already weighted and signed.

    Args:
        dx, dz: torso displacement along x and world z over the step (m); dt: step duration (s).
        action: shape (8,); cfrc_ext: shape (nbody, 6) or None (then the contact term is 0).
        out: optional scratch array shaped like cfrc_ext (avoids an allocation per step).
    """
    up_w = 0.0 if cfg.reward_mode == "forward" else cfg.up_reward_weight
    contact = 0.0
    if cfrc_ext is not None and cfg.contact_cost_weight:
        lo, hi = cfg.contact_force_range
        # Plain ufuncs: np.clip's Python wrapper costs more than the arithmetic at this size.
        f = np.minimum(np.maximum(cfrc_ext, lo, out=out), hi, out=out).ravel()
        contact = -cfg.contact_cost_weight * float(np.dot(f, f))
    return {
        "reward_forward": cfg.forward_reward_weight * dx / dt,
        "reward_up": up_w * dz / dt,
        "reward_ctrl": -cfg.ctrl_cost_weight * float(np.dot(action, action)),
        "reward_contact": contact,
        "reward_healthy": cfg.healthy_reward if healthy else 0.0,
    }


class ClimbAntEnv(gymnasium.Env):
    """Ant (Gymnasium Ant-v5 robot) climbing a course along +x. See the module docstring.

    Args:
        course: preset name (see ``climb.courses.PRESETS``), Course or course dict.
        slope_deg: if given, every slope segment of ``course`` is set to this angle.
        friction: if given, replaces the course's terrain friction (0, 10].
        render_mode: None or "rgb_array" (headless with MUJOCO_GL=egl).
        **kwargs: any :class:`EnvConfig` field.

    Action: Box(-1, 1, (8,)) joint torques (gear 150). ``dt`` = 0.01 * frame_skip (0.05 s default).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}
    #: False: every level change compiles its course variant (cached), as before in-place edits existed;
    #: for benchmarks and for ruling the edits out when a physics difference is suspected.
    in_place_edits = True

    def __init__(self, course: str | Course | dict = "flat", slope_deg: float | None = None,
                 friction: float | None = None, render_mode: str | None = None, **kwargs: Any) -> None:
        super().__init__()
        self.cfg = EnvConfig.from_kwargs(kwargs)
        if render_mode not in (None, "rgb_array"):
            raise invalid_option("render_mode", render_mode, "None or 'rgb_array'")
        self.render_mode = render_mode
        fps = int(round(1.0 / (0.01 * self.cfg.frame_skip)))
        self.metadata = {"render_modes": ["rgb_array"], "render_fps": fps}
        self._base_course = self._own_course = get_course(course)
        self._level: dict[str, float | tuple[float, float] | None] = dict.fromkeys(LEVEL_RANGES)
        for name, v in (("slope_deg", slope_deg), ("friction", friction)):
            self._level[name] = None if v is None else check_level_option(name, v)
        self._variants: OrderedDict[tuple, Course] = OrderedDict()
        # models of other terrain structures seen before: signature -> (compiled copy, its data, its course)
        self._models: OrderedDict[tuple, tuple[CompiledCourse, mujoco.MjData, Course]] = OrderedDict()
        self._start_x = self.cfg.start_x
        self._renderer = None
        for corner in corners(self._level):
            self._course_variant(self._base_course, corner)  # every draw of a range fits the course
        self._load_course(self._course_variant(self._base_course, self._draw(self._level)))

        n_obs = 27 + 1 + self.cfg.n_terrain_samples + (78 if self.cfg.include_cfrc_ext_in_observation else 0)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(n_obs,), dtype=np.float64)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(8,), dtype=np.float32)
        # x offsets of the terrain samples: 0 (under the torso) then the samples ahead.
        spacing, start = self.cfg.terrain_sample_spacing, self.cfg.terrain_sample_start
        first = spacing if start is None else start
        # [0: under the torso (replaced by the torso's height above the surface), then the samples]
        self._sample_dx = np.concatenate([[0.0], first + spacing * np.arange(self.cfg.n_terrain_samples)])
        self._init_qpos = self.model.qpos0.copy()
        self._init_qvel = np.zeros(self.model.nv)
        self._x_start, self._inv_span = 0.0, 0.0
        self._episode_reset_state()

    # ---------------------------------------------------------------------------------- course
    def _course_variant(self, base: Course, level: dict[str, float | None]) -> Course:
        """``base`` at ``level`` (checked option values); ValueError if the course cannot take them."""
        key = (base, *level.values())
        c = self._variants.get(key)
        if c is None:
            c = course_at_level(base, level)
            self._variants[key] = c
            if len(self._variants) > 64:  # a continuous curriculum rarely repeats a level
                self._variants.popitem(last=False)
        else:
            self._variants.move_to_end(key)
        return c

    def _load_course(self, course: Course) -> None:
        """Make ``course`` the env's terrain: in place when it has the current structure (see the module
        docstring), else from a kept model of its structure, else compiled."""
        current = getattr(self, "course", None)
        if current == course:
            return
        sig = terrain_signature(course)
        cc: CompiledCourse | None = getattr(self, "_compiled", None)
        own = getattr(self, "_owns_model", False)  # a private copy (the compile cache's models are shared)
        if self.in_place_edits and own and (cc.signature is sig or cc.signature == sig):
            edit_terrain(cc, course)  # same model and data; the reset's mj_forward places the new terrain
        else:
            slot = self._models.pop(sig, None) if self.in_place_edits else None
            if slot is not None:
                new_cc, data, at = slot
                if at != course:
                    edit_terrain(new_cc, course)
            else:
                new_cc = compile_course(course)
                if self.in_place_edits:
                    new_cc = new_cc.copy()
                data = mujoco.MjData(new_cc.model)
            if own and self.in_place_edits:
                self._models[cc.signature] = (cc, self.data, current)
                while len(self._models) > MODEL_SLOTS - 1:
                    self._models.popitem(last=False)
            self._set_model(new_cc, data)
            self._owns_model = self.in_place_edits
        self.course = course
        prof = course.profile
        self._xp, self._zp, self._below = prof.xp, prof.zp, prof.below
        self._sxp, self._szp = course.surface_profile.xp, course.surface_profile.zp
        self._seg_x0 = course.segment_x0
        self._seg_slope = [course.segment_slope_deg(i) for i in range(len(course.segments))]
        # cos of the surface angle under each segment: the health check measures the torso's height along
        # the surface normal (a standing Ant is 0.75 m from a 45 degree slope but 1.06 m above it)
        self._seg_cos = [math.cos(math.radians(seg.angle_deg)) if seg.kind in _SLOPED_KINDS else 1.0
                         for seg in course.segments]

    def _set_model(self, cc: CompiledCourse, data: mujoco.MjData) -> None:
        self.model = cc.model
        self.data = data
        self._compiled = cc
        self._torso_geom = cc.torso_geom
        self._foot_geoms = cc.foot_geoms
        self._warn_number = self.data.warning.number  # a live view of the per-kind warning counters
        self._qpos, self._qvel = self.data.qpos, self.data.qvel  # views: valid as long as self.data is
        self._cfrc_buf = np.empty_like(self.data.cfrc_ext)
        if self._renderer is not None:  # it was made for the other model
            self._renderer.close()
            self._renderer = None

    def _height(self, x):
        return np.interp(x, self._xp, self._zp, left=self._below, right=self._below)

    def _surface(self, x: float) -> float:
        """Surface height under x with grooves/potholes filled in (the reference of "height above")."""
        return float(_interp(x, self._sxp, self._szp, self._below, self._below))

    @property
    def dt(self) -> float:
        return self.model.opt.timestep * self.cfg.frame_skip

    # ---------------------------------------------------------------------------------- reset
    def _apply_options(self, options: dict[str, Any] | None) -> None:
        if not options:
            return
        unknown = sorted(set(options) - set(RESET_OPTION_KEYS))
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown}; allowed: {list(RESET_OPTION_KEYS)}")
        # Validate everything before changing anything: a bad option leaves the env's level as it was.
        base = self._base_course
        if "course" in options:
            base = self._own_course if options["course"] is None else get_course(options["course"])
        level = dict(self._level)
        for name in LEVEL_RANGES.keys() & options.keys():
            v = options[name]
            level[name] = None if v is None else check_level_option(name, v)
        start_x = _check_start_x_option(options["start_x"]) if "start_x" in options else self._start_x
        for corner in corners(level):  # also checks kept values against a new course
            course = self._course_variant(base, corner)
            for x0 in (course.spawn_x,) if start_x is None else np.atleast_1d(start_x):  # also a kept one
                _check_start_x(float(x0), course)
        self._base_course, self._level, self._start_x = base, level, start_x

    @property
    def _ranged(self) -> bool:
        return any(isinstance(v, tuple) for v in self._level.values())

    def _draw(self, level: dict[str, Any]) -> dict[str, float | None]:
        """``level`` with each range replaced by a uniform draw from the env's generator (in
        ``LEVEL_RANGES`` order, so a seed gives the same terrains)."""
        rng = self.np_random
        return {name: float(rng.uniform(*v)) if isinstance(v, tuple) else v for name, v in level.items()}

    def _episode_reset_state(self) -> None:
        self._max_height = -np.inf
        self._max_distance = 0.0
        self._milestones = 0
        self._airborne = 0
        self._stall_mark = 0.0  # max distance when the stall count last restarted
        self._stall_count = 0
        self._landed = False  # no foot has touched the ground yet this episode (the spawn drop)
        self._warn_count = self._warning_count()

    def _warning_count(self) -> int:
        w = self._warn_number
        return int(w[_BAD_WARNINGS[0]]) + int(w[_BAD_WARNINGS[1]]) + int(w[_BAD_WARNINGS[2]])

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self._apply_options(options)
        if options or self._ranged:
            self._load_course(self._course_variant(self._base_course, self._draw(self._level)))
        course = self.course
        x0 = course.spawn_x if self._start_x is None else self._start_x
        if isinstance(x0, tuple):  # a spawn range: drawn after the terrain, from the same generator
            x0 = float(self.np_random.uniform(*x0))
        _check_start_x(float(x0), course)
        seg = course.segments[course.segment_index(x0)]
        sloped = seg.kind in _SLOPED_KINDS and x0 >= 0.0  # x < 0: the flat apron before the course
        a = math.radians(seg.angle_deg) if sloped else 0.0
        # Spawn as on flat ground but with the body pitched into the local slope (clearance measured
        # along the surface normal), so a passive Ant lands on its feet on any preset.
        h = self._surface(x0)
        qpos = self._init_qpos.copy()
        qpos[0] = x0 - SPAWN_CLEARANCE * math.sin(a)
        qpos[1] = 0.0
        qpos[2] = h + SPAWN_CLEARANCE * math.cos(a)
        qpos[3:7] = (math.cos(-0.5 * a), 0.0, math.sin(-0.5 * a), 0.0)
        s = self.cfg.reset_noise_scale
        rng = self.np_random
        qpos += rng.uniform(-s, s, size=self.model.nq)
        qvel = self._init_qvel + s * rng.standard_normal(self.model.nv)
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = qpos
        self.data.qvel[:] = qvel
        mujoco.mj_forward(self.model, self.data)
        self._episode_reset_state()
        self._x_start = float(self._qpos[0])
        self._max_height = float(self._qpos[2])
        self._success_x = course.length
        span = course.length - self._x_start
        self._inv_span = 1.0 / span if span > 1e-9 else 1e12  # spawned at the end: any progress is all of it
        self._hrange = self.cfg.healthy_height_range
        self._dt = self.dt
        info = self._info_base(float(self._qpos[0]), float(self._qpos[2]))
        info.update({"success": False, "unstable": False, "torso_contact": False, "healthy": True,
                     "stalled": False, "reward_forward": 0.0, "reward_up": 0.0, "reward_ctrl": 0.0,
                     "reward_contact": 0.0, "reward_healthy": 0.0})
        if self.cfg.reward_mode == "sparse":
            info["reward_sparse"] = 0.0
        return self._obs(), info

    # ---------------------------------------------------------------------------------- step
    def _heights(self, x: float) -> np.ndarray:
        """True terrain heights at x and at the samples, shape (1 + n_terrain_samples,)."""
        return _interp(self._sample_dx + x, self._xp, self._zp, self._below, self._below)

    def _obs(self, hs: np.ndarray | None = None, surface: float | None = None) -> np.ndarray:
        x = self._qpos[0]
        if hs is None:
            hs = self._heights(x)
        if surface is None:
            surface = self._surface(x)
        # [torso height above the surface, terrain ahead relative to the surface under the torso]
        tail = hs - surface
        tail[0] = self._qpos[2] - surface
        parts = [self._qpos[2:], self._qvel, tail]
        if self.cfg.include_cfrc_ext_in_observation:
            lo, hi = self.cfg.contact_force_range
            parts.append(np.clip(self.data.cfrc_ext[1:], lo, hi).ravel())
        return np.concatenate(parts)

    def _segment(self, x: float) -> int:
        """Index of the course segment under x (0 before the course starts)."""
        seg = int(self._seg_x0.searchsorted(x, side="right")) - 1
        return 0 if seg < 0 else seg

    def _info_base(self, x: float, z: float, terrain: float | None = None,
                   surface: float | None = None, seg: int | None = None) -> dict[str, Any]:
        if terrain is None:
            terrain = float(self._height(x))
        if surface is None:
            surface = self._surface(x)
        if seg is None:
            seg = self._segment(x)
        return {"x_position": x, "x_progress": x - self._x_start, "height": z, "terrain_height": terrain,
                "surface_height": surface, "height_above_terrain": z - surface,
                "max_height": self._max_height,
                "max_distance": self._max_distance, "progress": min(1.0, self._max_distance * self._inv_span),
                "segment_index": seg,
                "segment_slope_deg": self._seg_slope[seg]}

    def step(self, action):
        """Advance ``frame_skip`` physics steps.

        Non-finite physics (NaN/inf state or MuJoCo's bad-qpos/qvel/qacc warnings, after which MuJoCo
        silently resets the state) ends the episode with ``info["unstable"]=True``, zero reward and a
        finite observation; nothing raises.
        """
        d, m, qpos, cfg = self.data, self.model, self._qpos, self.cfg
        x_before, z_before = float(qpos[0]), float(qpos[2])
        a = np.asarray(action, dtype=np.float64)
        if not math.isfinite(float(np.dot(a.ravel(), a.ravel()))):
            # MuJoCo would zero the controls with a warning, but the control cost would be NaN/inf.
            return self._unstable_step(x_before, z_before)
        d.ctrl[:] = a
        mujoco.mj_step(m, d, nstep=cfg.frame_skip)
        need_cfrc = cfg.contact_cost_weight != 0.0 or cfg.include_cfrc_ext_in_observation
        if need_cfrc:
            # cfrc_ext is only filled by the RNE post-constraint pass (not part of mj_step).
            mujoco.mj_rnePostConstraint(m, d)
        x, z = float(qpos[0]), float(qpos[2])
        # A NaN/inf (or a huge value) anywhere makes these dot products non-finite: two cheap BLAS calls
        # instead of two isfinite passes.
        if (self._warning_count() != self._warn_count
                or not math.isfinite(float(np.dot(qpos, qpos)) + float(np.dot(self._qvel, self._qvel)))):
            return self._unstable_step(x_before, z_before)

        hs = self._heights(x)
        sfc = self._surface(x)
        seg = self._segment(x)
        above = (z - sfc) * (self._seg_cos[seg] if x >= 0.0 else 1.0)  # along the surface normal
        healthy = self._hrange[0] <= above <= self._hrange[1]
        torso_contact, feet_contact = self._contacts()
        self._track_feet(z, feet_contact)
        terms = reward_terms(cfg, x - x_before, z - z_before, self._dt, a, d.cfrc_ext if need_cfrc else None,
                             healthy, self._cfrc_buf)
        success = x >= self._success_x
        reward = self._reward(terms, x, z, success)
        stalled = False
        if cfg.stall_steps:
            if self._max_distance >= self._stall_mark + cfg.stall_distance:
                self._stall_mark, self._stall_count = self._max_distance, 0
            else:
                self._stall_count += 1
                stalled = self._stall_count >= cfg.stall_steps
        terminated = bool(success
                          or (torso_contact and cfg.terminate_on_torso_contact)
                          or (not healthy and cfg.terminate_when_unhealthy)
                          or (cfg.max_airborne_steps and self._airborne > cfg.max_airborne_steps)
                          or stalled)
        info = self._info_base(x, z, float(hs[0]), sfc, seg)
        info.update(terms)
        info["success"] = bool(success)
        if success:
            info["progress"] = 1.0
        info["unstable"] = False
        info["torso_contact"] = torso_contact
        info["healthy"] = healthy
        info["stalled"] = stalled
        return self._obs(hs, sfc), float(reward), terminated, False, info

    def _contacts(self) -> tuple[bool, bool]:
        """(torso touches anything, a foot touches anything) for the current contacts."""
        d = self.data
        if not d.ncon:
            return False, False
        con = d.contact
        g = con.geom
        # A contact is active (exerts force) when dist < margin - gap; geoms at rest sit inside the
        # 1 cm margin of ant.xml, at a small positive distance, so dist <= 0 would miss them.
        touching = con.dist < con.includemargin
        tg = self._torso_geom
        torso_contact = bool(np.any(touching & ((g[:, 0] == tg) | (g[:, 1] == tg))))
        feet_contact = True  # only looked at when the airborne rule or the landing needs it
        if self.cfg.max_airborne_steps or not self._landed:
            feet_contact = bool(np.any(touching[:, None] & np.isin(g, self._foot_geoms)))
        return torso_contact, feet_contact

    def _track_feet(self, z: float, feet_contact: bool) -> None:
        """The landing after the spawn drop, then the count of steps without foot contact."""
        if not self._landed and feet_contact:
            # Touch-down after the spawn drop: from here the airborne rule applies and max_height counts
            # (the drop from the spawn height is not climbing).
            self._landed = True
            self._max_height = z
        if self.cfg.max_airborne_steps and self._landed:
            self._airborne = 0 if feet_contact else self._airborne + 1

    def _reward(self, terms: dict[str, float], x: float, z: float, success: bool) -> float:
        """This step's reward from the dense ``terms`` (or the sparse milestones, added to ``terms``);
        updates the episode's max distance and height first."""
        cfg = self.cfg
        progress = x - self._x_start
        if progress > self._max_distance:
            self._max_distance = progress
        if z > self._max_height:
            self._max_height = z
        if cfg.reward_mode == "sparse":
            reached = int(self._max_distance // cfg.milestone_spacing)
            sparse = cfg.milestone_reward * max(reached - self._milestones, 0)
            self._milestones = max(reached, self._milestones)
            terms["reward_sparse"] = sparse
            reward = sparse
        else:
            reward = (terms["reward_forward"] + terms["reward_up"] + terms["reward_ctrl"]
                      + terms["reward_contact"] + terms["reward_healthy"])
        if success:
            reward += cfg.success_reward
        return reward

    def _unstable_step(self, x_before: float, z_before: float):
        obs = np.nan_to_num(self._obs(), nan=0.0, posinf=0.0, neginf=0.0)
        info = self._info_base(float(np.nan_to_num(x_before)), float(np.nan_to_num(z_before)))
        info.update({"success": False, "unstable": True, "torso_contact": False, "healthy": False,
                     "stalled": False, "reward_forward": 0.0, "reward_up": 0.0, "reward_ctrl": 0.0,
                     "reward_contact": 0.0, "reward_healthy": 0.0})
        if self.cfg.reward_mode == "sparse":
            info["reward_sparse"] = 0.0
        self._warn_count = self._warning_count()
        return obs, 0.0, True, False, info

    # ---------------------------------------------------------------------------------- render
    def render(self):
        if self.render_mode is None:
            gymnasium.logger.warn("render() called with render_mode=None; pass render_mode='rgb_array'.")
            return None
        if self._renderer is None:
            from climb.render import TrackingRenderer

            self._renderer = TrackingRenderer(self.model, self._compiled.torso_body, self.cfg.width,
                                              self.cfg.height, self.cfg.camera_distance,
                                              self.cfg.camera_elevation, self.cfg.camera_azimuth)
        return self._renderer.render(self.data)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
