"""What every scheduler shares through the base class: the value key it was given, the env count of a
per-env state, states that share nothing with the scheduler, and the num_envs check."""

from __future__ import annotations

import copy

import pytest

from curricula.config import (
    FixedConfig,
    LearningProgressConfig,
    ScheduleConfig,
    TerrainLevelsConfig,
    ThresholdConfig,
)
from curricula.factory import make_curriculum
from curricula.threshold import ThresholdCurriculum
from tests.curricula.records import episode

LEVELS = ({"slope_deg": 0.0, "depth": 0.1, "heights": [0.1]},
          {"slope_deg": 9.0, "depth": 0.3, "heights": [0.2]})
CONFIGS = {
    "fixed": FixedConfig(level=dict(LEVELS[0])),
    "threshold": ThresholdConfig(levels=LEVELS, window=2),
    "terrain_levels": TerrainLevelsConfig(levels=LEVELS),
    "schedule": ScheduleConfig(steps=(0, 100), levels=LEVELS),
    "learning_progress": LearningProgressConfig(ranges={"slope_deg": (0.0, 9.0), "depth": (0.1, 0.3)},
                                                base={"heights": [0.1]}, fit_every=4, history=10),
}
PER_ENV = ("terrain_levels", "learning_progress")


def _make(kind, num_envs=3, value_key="slope_deg"):
    return make_curriculum(kind, CONFIGS[kind], num_envs, value_key=value_key, seed=0)


def _play(cur, rounds=3):
    """A few rounds of one episode per env at its level (half of them successful), as the driver feeds."""
    for r in range(rounds):
        cur.update([episode(i, level, success=(i + r) % 2 == 0, progress=0.9 * ((i + r) % 2))
                    for i, level in enumerate(cur.levels())], env_step=50 * (r + 1))


@pytest.mark.parametrize("kind", sorted(CONFIGS))
def test_values_read_the_value_key_given(kind):
    cur = _make(kind, value_key="depth")
    assert cur.value_key == "depth"
    assert cur.values() == [level["depth"] for level in cur.levels()]


@pytest.mark.parametrize("kind", PER_ENV)
def test_a_per_env_state_loads_into_another_env_count_env_by_env(kind):
    """A resume on a smaller (or larger) cluster: env j continues saved env j mod N."""
    saved = _make(kind, num_envs=4)
    _play(saved)
    state = saved.state_dict()
    assert state["num_envs"] == 4
    for n in (3, 6):
        cur = _make(kind, num_envs=n)
        cur.load_state_dict(state)
        assert cur.levels() == [saved.levels()[j % 4] for j in range(n)]
        assert cur.state_dict()["num_envs"] == n
    broken = {**state, saved.per_env_keys[0]: state[saved.per_env_keys[0]][:2]}
    with pytest.raises(ValueError, match="entries for the 4 envs it was saved for"):
        _make(kind, num_envs=3).load_state_dict(broken)


def _spoil(value):
    """Change every list and dict inside a state in place."""
    if isinstance(value, dict):
        for key in list(value):
            if isinstance(value[key], dict | list):
                _spoil(value[key])
            elif isinstance(value[key], float) and key != "kind":
                value[key] = -7.5
    elif isinstance(value, list):
        for i, item in enumerate(value):
            if isinstance(item, dict | list):
                _spoil(item)
            elif isinstance(item, float):
                value[i] = -7.5
        value.append(-7.5)


@pytest.mark.parametrize("kind", sorted(CONFIGS))
def test_states_share_nothing_with_the_scheduler(kind):
    cur = _make(kind)
    _play(cur)
    reference = copy.deepcopy(cur.state_dict())
    _spoil(cur.state_dict())  # what state_dict returned
    assert cur.state_dict() == reference
    loaded = _make(kind)
    given = copy.deepcopy(reference)
    loaded.load_state_dict(given)
    _spoil(given)  # what load_state_dict was given
    assert loaded.state_dict() == reference
    assert loaded.levels() == cur.levels()


@pytest.mark.parametrize("num_envs", [0, True, 2.5, "3"])
def test_num_envs_must_be_a_positive_int(num_envs):
    with pytest.raises(ValueError, match=r"^num_envs: .* is outside \[1, inf\)$"):
        ThresholdCurriculum(ThresholdConfig(levels=LEVELS), num_envs)
