"""Curriculum kinds by name, for the config's ``curriculum`` section.

``KINDS`` maps a kind to its config dataclass (``curricula.config``) and its class; adding a scheduler
is a module in curricula/ plus one line here (and its config field in
``cluster.config.sections.CurriculumConfig``).
Each class is constructed as ``Class(config, num_envs, value_key=..., seed=...)``.
"""

from __future__ import annotations

from curricula.base import Curriculum
from curricula.config import (
    FixedConfig,
    LearningProgressConfig,
    ScheduleConfig,
    TerrainLevelsConfig,
    ThresholdConfig,
)
from curricula.fixed import FixedLevel
from curricula.learning_progress import LearningProgressCurriculum
from curricula.schedule import ScheduleCurriculum
from curricula.terrain_levels import TerrainLevelsCurriculum
from curricula.threshold import ThresholdCurriculum

__all__ = ["KINDS", "make_curriculum"]

KINDS: dict[str, tuple[type, type[Curriculum]]] = {
    "fixed": (FixedConfig, FixedLevel),
    "threshold": (ThresholdConfig, ThresholdCurriculum),
    "terrain_levels": (TerrainLevelsConfig, TerrainLevelsCurriculum),
    "schedule": (ScheduleConfig, ScheduleCurriculum),
    "learning_progress": (LearningProgressConfig, LearningProgressCurriculum),
}
"""Kind -> (config dataclass, curriculum class)."""


def make_curriculum(kind: str, config, num_envs: int, value_key: str = "slope_deg",
                    seed: int = 0) -> Curriculum:
    """Build the curriculum ``kind`` from its config dataclass for ``num_envs`` envs.

    ``seed`` seeds the kinds that draw levels at random (each keeps its generator in its state).

    Raises:
        ValueError: unknown kind, or a config of another kind.
    """
    if kind not in KINDS:
        raise ValueError(f"kind: {kind!r} is not one of {', '.join(map(repr, sorted(KINDS)))}")
    config_class, cls = KINDS[kind]
    if not isinstance(config, config_class):
        raise ValueError(f"{kind}: {config!r:.60} is not a {config_class.__name__}")
    return cls(config, num_envs, value_key=value_key, seed=seed)
