"""Curriculum kinds by name, for the config's ``curriculum`` section: the one place a kind is registered.

Each scheduler class declares its ``kind`` (the name) and its ``config_class`` (its dataclass in
``curricula.config``); ``SCHEDULERS`` lists the classes and ``KINDS`` is built from it. Adding a
scheduler is its config dataclass, a module in curricula/ with a :class:`~curricula.base.Curriculum`
subclass (naming both, implementing ``_setup`` and the interface; the constructor is the base class's),
and its class here. ``cluster.config.sections.CurriculumConfig`` takes its ``kind`` choices from
``KINDS``; the kind's typed sub-section there (a field named after it, of its config class) is the one
thing to add by hand, and tests/cluster/test_config.py fails until the fields match ``KINDS``.
Each class is constructed as ``Class(config, num_envs, value_key=..., seed=...)``.
"""

from __future__ import annotations

from curricula.base import VALUE_KEY, Curriculum
from curricula.fixed import FixedLevel
from curricula.learning_progress import LearningProgressCurriculum
from curricula.schedule import ScheduleCurriculum
from curricula.terrain_levels import TerrainLevelsCurriculum
from curricula.threshold import ThresholdCurriculum

__all__ = ["KINDS", "SCHEDULERS", "make_curriculum"]

#: Every curriculum kind's class, in the order of ``CurriculumConfig``'s sub-sections (a test checks both).
SCHEDULERS: tuple[type[Curriculum], ...] = (
    FixedLevel,
    ThresholdCurriculum,
    TerrainLevelsCurriculum,
    ScheduleCurriculum,
    LearningProgressCurriculum,
)

KINDS: dict[str, type[Curriculum]] = {cls.kind: cls for cls in SCHEDULERS}
"""Kind -> curriculum class (its config dataclass is ``KINDS[kind].config_class``)."""


def make_curriculum(kind: str, config, num_envs: int, value_key: str = VALUE_KEY,
                    seed: int = 0) -> Curriculum:
    """Build the curriculum ``kind`` from its config dataclass for ``num_envs`` envs.

    ``seed`` seeds the kinds that draw levels at random (each keeps its generator in its state).

    Raises:
        ValueError: unknown kind, or a config of another kind.
    """
    if kind not in KINDS:
        raise ValueError(f"kind: {kind!r} is not one of {', '.join(map(repr, sorted(KINDS)))}")
    return KINDS[kind](config, num_envs, value_key=value_key, seed=seed)
