"""Every tunable of the climbing environment, validated (:class:`EnvConfig`).

Each field is a ``gymnasium.make`` keyword of every ``climb/...`` id; :class:`climb.env.ClimbAntEnv`
holds one. Invalid values and unknown keys raise ``ValueError`` naming the field.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

#: ``EnvConfig.reward_mode`` values (see the reward in :mod:`climb.env`).
REWARD_MODES = ("climb", "forward", "sparse")


def invalid_option(name: str, value: Any, allowed: str) -> ValueError:
    """The error for an option outside its allowed values: ``name=value is invalid; allowed: ...``."""
    return ValueError(f"{name}={value!r} is invalid; allowed: {allowed}")


@dataclass(frozen=True)
class EnvConfig:
    """Every tunable of :class:`~climb.env.ClimbAntEnv` (all accepted as ``gymnasium.make`` kwargs)."""

    reward_mode: str = "climb"
    """"climb" (v_fwd + v_up, thesis 4.5-4.8), "forward" (v_fwd only, thesis 4.8) or "sparse"."""
    forward_reward_weight: float = 1.0
    """Weight of the torso velocity along +x (m/s)."""
    up_reward_weight: float = 1.0
    """Weight of the torso velocity along world z (m/s); unused in "forward" mode."""
    ctrl_cost_weight: float = 0.5
    """Weight of |action|^2 (thesis: 0.5)."""
    contact_cost_weight: float = 0.5e-5
    """Weight of |clip(cfrc_ext)|^2 (thesis: 0.5e-5)."""
    contact_force_range: tuple[float, float] = (-1.0, 1.0)
    """Clip range for cfrc_ext in the cost and the optional observation."""
    healthy_reward: float = 1.0
    """Alive bonus paid every step the Ant is healthy (thesis: 1.0)."""
    success_reward: float = 0.0
    """One-off bonus when the torso passes the end of the course."""
    milestone_spacing: float = 1.0
    """Sparse mode: metres of x progress between paid milestones, (0, 100]."""
    milestone_reward: float = 1.0
    """Sparse mode: reward per new milestone."""
    healthy_height_range: tuple[float, float] = (0.2, 1.0)
    """Allowed torso height above the local terrain (m; along the surface normal on slopes), thesis 4.4:
    (0.2, 1.0)."""
    terminate_when_unhealthy: bool = True
    """End the episode when the torso height leaves healthy_height_range."""
    terminate_on_torso_contact: bool = True
    """End the episode when the torso geom touches anything (thesis 4.5-4.9)."""
    max_airborne_steps: int = 0
    """End the episode when more than this many consecutive steps have no foot contact; 0 disables (thesis
    4.5). Counted from the first foot contact of the episode: the spawn drop before it is not jumping."""
    stall_steps: int = 0
    """End the episode when the Ant's best progress along x has not grown by ``stall_distance`` within this
    many consecutive steps (``info["stalled"]``); 0 disables, [0, 100000]. Standing still then ends the
    episode instead of collecting the healthy reward until the time limit."""
    stall_distance: float = 0.1
    """Progress along x (m) that resets the stall count, (0, 100]."""
    n_terrain_samples: int = 5
    """Number of terrain heights ahead in the observation, [0, 100]."""
    terrain_sample_spacing: float = 0.5
    """Spacing of the terrain samples ahead along x (m), (0, 10]."""
    terrain_sample_start: float | None = None
    """Where the first terrain sample lies along x from the torso (m), [-5, 5]; negative values put samples
    under and behind the Ant (its feet reach about 0.8 m from the torso), as a legged robot's height scan
    does. None: one spacing ahead (samples at x + spacing * (i + 1))."""
    include_cfrc_ext_in_observation: bool = False
    """Append the clipped cfrc_ext of the 13 bodies (78 values), as Ant-v5 can."""
    reset_noise_scale: float = 0.1
    """Uniform qpos noise / Gaussian qvel noise scale at reset, [0, 1] (Ant-v5: 0.1)."""
    frame_skip: int = 5
    """MuJoCo steps (0.01 s each) per env step, [1, 100]; dt = 0.01 * frame_skip."""
    start_x: float | None = None
    """Spawn x; None uses the course's spawn_x."""
    width: int = 480
    """Rendered image width (pixels), [16, 1280]."""
    height: int = 360
    """Rendered image height (pixels), [16, 960]."""
    camera_distance: float = 4.5
    """Tracking camera distance from the torso (m)."""
    camera_elevation: float = -15.0
    """Tracking camera elevation (degrees)."""
    camera_azimuth: float = 90.0
    """Tracking camera azimuth (degrees); 90 views the course from the side (-y)."""

    def __post_init__(self) -> None:
        if self.reward_mode not in REWARD_MODES:
            raise invalid_option("reward_mode", self.reward_mode, f"one of {REWARD_MODES}")
        for name in ("forward_reward_weight", "up_reward_weight", "ctrl_cost_weight", "contact_cost_weight",
                     "healthy_reward", "success_reward", "milestone_reward"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise invalid_option(name, v, "a finite number in [0, inf)")
        for name, lo, hi in (("milestone_spacing", 0.0, 100.0), ("terrain_sample_spacing", 0.0, 10.0),
                             ("stall_distance", 0.0, 100.0)):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not lo < v <= hi:
                raise invalid_option(name, v, f"({lo}, {hi}]")
        for name in ("contact_force_range", "healthy_height_range"):
            v = getattr(self, name)
            if (not isinstance(v, (tuple, list)) or len(v) != 2
                    or not all(isinstance(a, (int, float)) for a in v) or not v[0] < v[1]):
                raise invalid_option(name, v, "a pair (low, high) with low < high")
            object.__setattr__(self, name, (float(v[0]), float(v[1])))
        for name, lo, hi in (("max_airborne_steps", 0, 100000), ("stall_steps", 0, 100000),
                             ("n_terrain_samples", 0, 100),
                             ("frame_skip", 1, 100), ("width", 16, 1280), ("height", 16, 960)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
                raise invalid_option(name, v, f"an integer in [{lo}, {hi}]")
        start = self.terrain_sample_start
        if start is not None and (isinstance(start, bool) or not isinstance(start, (int, float))
                                  or not -5.0 <= start <= 5.0):
            raise invalid_option("terrain_sample_start", start, "None or a number in [-5, 5]")
        if not 0.0 <= self.reset_noise_scale <= 1.0:
            raise invalid_option("reset_noise_scale", self.reset_noise_scale, "[0, 1]")
        for name in ("terminate_when_unhealthy", "terminate_on_torso_contact",
                     "include_cfrc_ext_in_observation"):
            if not isinstance(getattr(self, name), bool):
                raise invalid_option(name, getattr(self, name), "True or False")

    @classmethod
    def from_kwargs(cls, kwargs: dict[str, Any]) -> EnvConfig:
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(kwargs) - known)
        if unknown:
            raise ValueError(f"unknown environment option(s) {unknown}; allowed: {sorted(known)}")
        return cls(**kwargs)
