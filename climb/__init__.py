"""Ant climbing environments (Gymnasium) and their terrain courses.

``import climb`` registers the environment ids below; every id accepts the keyword arguments of
:class:`climb.config.EnvConfig` plus ``course=`` / ``slope_deg=`` / ``friction=`` / ``render_mode=`` through
``gymnasium.make``. This package imports nothing from the rest of the toolkit (no torch, no Ray).
"""

from __future__ import annotations

import gymnasium

from climb.courses import (
    PRESETS,
    Course,
    Flat,
    GroovedSlope,
    Potholes,
    Slope,
    Steps,
    get_course,
)

#: id -> (default kwargs, max_episode_steps). 5000 steps for the multi-slope courses as in thesis 4.8.
ENV_IDS: dict[str, tuple[dict, int]] = {
    "climb/AntFlat-v0": ({"course": "flat"}, 1000),
    "climb/AntSteps-v0": ({"course": "steps-small"}, 1000),
    "climb/AntSlope-v0": ({"course": "slope-18"}, 1000),
    "climb/AntGroovedSlope-v0": ({"course": "grooved-18"}, 1000),
    "climb/AntMultiSlope-v0": ({"course": "multi-slope"}, 5000),
    "climb/AntPotholes-v0": ({"course": "multi-slope-potholes"}, 5000),
    "climb/AntClimb-v0": ({"course": "flat"}, 1000),
}


def _register() -> None:
    for env_id, (kwargs, steps) in ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point="climb.env:ClimbAntEnv", kwargs=dict(kwargs),
                               max_episode_steps=steps)


_register()

__all__ = ["ENV_IDS", "PRESETS", "Course", "Flat", "GroovedSlope", "Potholes", "Slope", "Steps", "get_course"]
