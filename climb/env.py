"""The Ant climbing environment (Gymnasium API) on any :class:`~climb.courses.Course`.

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
terrain ahead          n       true terrain height at x + spacing*(i+1) (grooves, holes visible)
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
optionally all four feet off the ground for more than ``max_airborne_steps`` steps (thesis 4.5).
Time limits are the registration's ``max_episode_steps`` (truncation, never termination).

``reset(options=...)`` keys (all optional; the result stays in force for later resets):

* ``"course"``: preset name, :class:`~climb.courses.Course` or course dict: switch course.
* ``"slope_deg"``: float in (-90, 90): set every slope segment of the current base course to this
  angle (flat and step segments unchanged; preset grooves follow the presets' 36 degree foothold rule,
  :meth:`~climb.courses.Course.with_slope`). ``None`` restores the base course's own angles.
* ``"friction"``: float in (0, 10]: terrain friction (default: the course's, 1.5). ``None`` restores it.
* ``"start_x"``: float: spawn x (``None`` restores the course's ``spawn_x``).

A curriculum level is such a dict, e.g. ``{"slope_deg": 18.0}``.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import gymnasium
import mujoco
import numpy as np
from gymnasium import spaces

from climb.config import REWARD_MODES, EnvConfig, invalid_option
from climb.courses import Course, get_course
from climb.terrain import CompiledCourse, compile_course

__all__ = ["REWARD_MODES", "RESET_OPTION_KEYS", "SPAWN_CLEARANCE", "ClimbAntEnv", "EnvConfig", "reward_terms"]

_BAD_WARNINGS = (int(mujoco.mjtWarning.mjWARN_BADQACC), int(mujoco.mjtWarning.mjWARN_BADQPOS),
                 int(mujoco.mjtWarning.mjWARN_BADQVEL))
#: Segment kinds whose surface is an inclined plane (spawn pitch, health check along its normal).
_SLOPED_KINDS = ("slope", "grooved-slope", "potholes")
#: Torso height above the local surface at spawn (the Ant-v5 model's initial 0.75 m).
SPAWN_CLEARANCE = 0.75
RESET_OPTION_KEYS = ("course", "slope_deg", "friction", "start_x")

try:  # np.interp's Python wrapper (complex-number checks) costs more than the lookup itself
    from numpy._core.multiarray import interp as _interp
except ImportError:  # pragma: no cover - NumPy < 2
    def _interp(x, xp, fp, left, right):
        return np.interp(x, xp, fp, left=left, right=right)


def _check_slope(v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not -90.0 < v < 90.0:
        raise ValueError(f"slope_deg: {v!r} is outside (-90, 90)")
    return float(v)


def _check_start_x(x0: float, course: Course) -> None:
    if not -2.0 <= x0 < course.length:
        raise ValueError(f"start_x: {x0!r} is outside [-2, {course.length:.3f}) of course {course.name!r}")


def _check_friction(v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0.0 < v <= 10.0:
        raise ValueError(f"friction: {v!r} is outside (0, 10]")
    return float(v)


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

    def __init__(self, course: str | Course | dict = "flat", slope_deg: float | None = None,
                 friction: float | None = None, render_mode: str | None = None, **kwargs: Any) -> None:
        super().__init__()
        self.cfg = EnvConfig.from_kwargs(kwargs)
        if render_mode not in (None, "rgb_array"):
            raise invalid_option("render_mode", render_mode, "None or 'rgb_array'")
        self.render_mode = render_mode
        fps = int(round(1.0 / (0.01 * self.cfg.frame_skip)))
        self.metadata = {"render_modes": ["rgb_array"], "render_fps": fps}
        self._base_course = get_course(course)
        self._slope_deg = None if slope_deg is None else _check_slope(slope_deg)
        self._friction = None if friction is None else _check_friction(friction)
        self._variants: dict[tuple, Course] = {}
        self._start_x = self.cfg.start_x
        self._renderer = None
        self._load_course(self._current_course())

        n_obs = 27 + 1 + self.cfg.n_terrain_samples + (78 if self.cfg.include_cfrc_ext_in_observation else 0)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(n_obs,), dtype=np.float64)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(8,), dtype=np.float32)
        # x offsets of the terrain samples: 0 (under the torso) then the samples ahead.
        self._sample_dx = self.cfg.terrain_sample_spacing * np.arange(0, self.cfg.n_terrain_samples + 1)
        self._init_qpos = self.model.qpos0.copy()
        self._init_qvel = np.zeros(self.model.nv)
        self._episode_reset_state()

    # ---------------------------------------------------------------------------------- course
    def _current_course(self) -> Course:
        return self._course_variant(self._base_course, self._slope_deg, self._friction)

    def _course_variant(self, base: Course, slope_deg: float | None, friction: float | None) -> Course:
        key = (base, slope_deg, friction)
        c = self._variants.get(key)
        if c is None:  # building a Course computes its height profile: do it once per level
            c = base
            if slope_deg is not None:
                c = c.with_slope(slope_deg)
            if friction is not None:
                c = replace(c, friction=friction)
            if len(self._variants) > 256:
                self._variants.clear()
            self._variants[key] = c
        return c

    def _load_course(self, course: Course) -> None:
        if getattr(self, "course", None) == course:
            return
        cc: CompiledCourse = compile_course(course)
        self.course = course
        self.model = cc.model
        self.data = mujoco.MjData(cc.model)
        self._compiled = cc
        self._torso_geom = cc.torso_geom
        self._foot_geoms = cc.foot_geoms
        prof = course.profile
        self._xp, self._zp, self._below = prof.xp, prof.zp, prof.below
        self._sxp, self._szp = course.surface_profile.xp, course.surface_profile.zp
        self._warn_number = self.data.warning.number  # a live view of the per-kind warning counters
        self._qpos, self._qvel = self.data.qpos, self.data.qvel  # views: valid as long as self.data is
        self._cfrc_buf = np.empty_like(self.data.cfrc_ext)
        self._seg_x0 = np.array([course.segment_bounds(i)[0] for i in range(len(course.segments))])
        self._seg_slope = [course.segment_slope_deg(i) for i in range(len(course.segments))]
        # cos of the surface angle under each segment: the health check measures the torso's height along
        # the surface normal (a standing Ant is 0.75 m from a 45 degree slope but 1.06 m above it)
        self._seg_cos = [math.cos(math.radians(seg.angle_deg)) if seg.kind in _SLOPED_KINDS else 1.0
                         for seg in course.segments]
        if self._renderer is not None:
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
        base = get_course(options["course"]) if "course" in options else self._base_course
        slope, friction, start_x = self._slope_deg, self._friction, self._start_x
        if "slope_deg" in options:
            slope = None if options["slope_deg"] is None else _check_slope(options["slope_deg"])
        if "friction" in options:
            friction = None if options["friction"] is None else _check_friction(options["friction"])
        if "start_x" in options:
            start_x = options["start_x"]
            if start_x is not None and (isinstance(start_x, bool) or not isinstance(start_x, (int, float))):
                raise ValueError(f"start_x={start_x!r} must be a number in [-2, course length) or None")
        course = self._course_variant(base, slope, friction)
        _check_start_x(course.spawn_x if start_x is None else float(start_x), course)  # also a kept one
        self._base_course, self._slope_deg, self._friction, self._start_x = base, slope, friction, start_x
        self._load_course(course)

    def _episode_reset_state(self) -> None:
        self._max_height = -np.inf
        self._max_distance = 0.0
        self._milestones = 0
        self._airborne = 0
        self._landed = False  # no foot has touched the ground yet this episode (the spawn drop)
        self._warn_count = self._warning_count()

    def _warning_count(self) -> int:
        w = self._warn_number
        return int(w[_BAD_WARNINGS[0]]) + int(w[_BAD_WARNINGS[1]]) + int(w[_BAD_WARNINGS[2]])

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self._apply_options(options)
        course = self.course
        x0 = course.spawn_x if self._start_x is None else float(self._start_x)
        _check_start_x(x0, course)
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
        self._hrange = self.cfg.healthy_height_range
        self._dt = self.dt
        info = self._info_base(float(self._qpos[0]), float(self._qpos[2]))
        info.update({"success": False, "unstable": False, "torso_contact": False, "healthy": True,
                     "reward_forward": 0.0, "reward_up": 0.0, "reward_ctrl": 0.0, "reward_contact": 0.0,
                     "reward_healthy": 0.0})
        if self.cfg.reward_mode == "sparse":
            info["reward_sparse"] = 0.0
        return self._obs(), info

    # ---------------------------------------------------------------------------------- step
    def _heights(self, x: float) -> np.ndarray:
        """True terrain heights at x and the samples ahead, shape (1 + n_terrain_samples,)."""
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
                "max_distance": self._max_distance, "segment_index": seg,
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
        terminated = bool(success
                          or (torso_contact and cfg.terminate_on_torso_contact)
                          or (not healthy and cfg.terminate_when_unhealthy)
                          or (cfg.max_airborne_steps and self._airborne > cfg.max_airborne_steps))
        info = self._info_base(x, z, float(hs[0]), sfc, seg)
        info.update(terms)
        info["success"] = bool(success)
        info["unstable"] = False
        info["torso_contact"] = torso_contact
        info["healthy"] = healthy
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
                     "reward_forward": 0.0, "reward_up": 0.0, "reward_ctrl": 0.0, "reward_contact": 0.0,
                     "reward_healthy": 0.0})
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
