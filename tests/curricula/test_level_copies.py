"""Every scheduler hands out levels as independent copies: what one env (or the caller) does to its level
dict, nested values included, never reaches another env's level or the scheduler's own."""

from __future__ import annotations

import pytest

from curricula.config import (
    FixedConfig,
    LearningProgressConfig,
    ScheduleConfig,
    TerrainLevelsConfig,
    ThresholdConfig,
)
from curricula.factory import make_curriculum

NESTED = {"heights": [0.1, 0.2], "course": {"segments": [{"kind": "flat"}]}}
LEVELS = ({"slope_deg": 0.0, **NESTED}, {"slope_deg": 9.0, **NESTED})
CONFIGS = {
    "fixed": FixedConfig(level=dict(LEVELS[0])),
    "threshold": ThresholdConfig(levels=LEVELS),
    "terrain_levels": TerrainLevelsConfig(levels=LEVELS),
    "schedule": ScheduleConfig(steps=(0, 100), levels=LEVELS),
    "learning_progress": LearningProgressConfig(base=dict(NESTED)),
}


def _spoil(level: dict) -> None:
    level["heights"].append(99.0)
    level["course"]["segments"][0]["kind"] = "pothole"
    level["course"]["extra"] = True
    level["slope_deg"] = -1.0


@pytest.mark.parametrize("kind", sorted(CONFIGS))
def test_levels_handed_out_share_nothing(kind):
    cur = make_curriculum(kind, CONFIGS[kind], 3, seed=0)
    before = [cur.level_for(i) for i in range(3)]
    _spoil(cur.level_for(0))
    for level in cur.levels():
        _spoil(level)
    for level in cur.all_levels():
        _spoil(level)
    for level in cur.eval_levels():
        _spoil(level)
    assert [cur.level_for(i) for i in range(3)] == before
    assert before[0]["heights"] == [0.1, 0.2] and before[0]["course"] == NESTED["course"]
    a, b = cur.level_for(1), cur.level_for(1)
    assert a is not b and a["course"] is not b["course"] and a["heights"] is not b["heights"]


@pytest.mark.parametrize("kind", sorted(CONFIGS))
def test_the_config_levels_are_not_shared_with_the_scheduler(kind):
    config = CONFIGS[kind]
    cur = make_curriculum(kind, config, 2, seed=0)
    before, all_before = cur.level_for(0), cur.all_levels()
    source = (config.level if kind == "fixed" else config.base if kind == "learning_progress"
              else config.levels[0])
    source["heights"].append(7.0)
    try:
        assert cur.level_for(0) == before and cur.all_levels() == all_before
    finally:
        source["heights"].pop()
