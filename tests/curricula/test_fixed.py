"""FixedLevel, the Curriculum base and the kind factory (pure Python, milliseconds)."""

import copy
import dataclasses

import pytest

from curricula.base import Curriculum, level_value
from curricula.config import (
    FixedConfig,
    LearningProgressConfig,
    ScheduleConfig,
    TerrainLevelsConfig,
    ThresholdConfig,
)
from curricula.factory import KINDS, SCHEDULERS, make_curriculum
from curricula.fixed import FixedLevel
from tests.curricula.records import episode, is_plain

EPISODES = [episode(0, {"slope_deg": 18.0}, progress=0.2, max_height=0.4, max_distance=2.0),
            episode(2, {"slope_deg": 18.0}, success=True, progress=1.0, max_height=1.4, max_distance=9.0)]


def fixed(level, num_envs=3, **kwargs):
    return FixedLevel(FixedConfig(level=level), num_envs, **kwargs)


def test_fixed_level_hands_out_copies_of_the_same_options():
    cur = fixed({"slope_deg": 18.0, "course": "grooved-18"})
    levels = cur.levels()
    assert levels == [{"slope_deg": 18.0, "course": "grooved-18"}] * 3
    levels[0]["slope_deg"] = 45.0  # a worker mutating its level must not change the curriculum
    assert cur.level_for(0) == {"slope_deg": 18.0, "course": "grooved-18"}
    assert cur.level_for(0) is not cur.level_for(0)
    assert cur.all_levels() == cur.eval_levels() == [{"slope_deg": 18.0, "course": "grooved-18"}]


def test_fixed_level_does_not_alias_the_config():
    options = {"slope_deg": 9.0}
    cur = fixed(options)
    options["slope_deg"] = 27.0
    assert cur.level_for(2) == {"slope_deg": 9.0}


def test_update_counts_episodes_and_leaves_the_level():
    cur = fixed({"slope_deg": 9.0})
    cur.update(EPISODES, env_step=400)
    cur.update([], env_step=800)
    assert cur.episodes_seen == 2
    assert cur.level_for(1) == {"slope_deg": 9.0}
    assert cur.values() == [9.0, 9.0, 9.0] and cur.metrics() == {}


def test_level_value_reads_the_value_key_or_zero():
    assert level_value({}, "slope_deg") == 0.0
    assert level_value({"course": "flat"}, "slope_deg") == 0.0
    assert level_value({"slope_deg": True}, "slope_deg") == 0.0  # a bool is not a level number
    assert fixed({"difficulty": 3}, value_key="difficulty").values() == [3.0] * 3


def test_state_dict_round_trip_restores_options_and_count():
    a = fixed({"slope_deg": 27.0})
    a.update(EPISODES, env_step=0)
    state = a.state_dict()
    assert is_plain(state) and state == copy.deepcopy(state)
    b = fixed({})
    b.load_state_dict(state)
    assert b.level_for(0) == {"slope_deg": 27.0}
    assert b.episodes_seen == 2 and b.state_dict() == state


@pytest.mark.parametrize("call, match", [
    (lambda: FixedConfig(level=["slope_deg"]), "level"),
    (lambda: FixedConfig(level={1: 2.0}), "level"),
    (lambda: fixed({}, value_key=""), "value_key"),
    (lambda: fixed({}, num_envs=0), r"num_envs: 0 is outside \[1, inf\)"),
    (lambda: fixed({}).level_for(-1), r"env_id: -1 is outside \[0, 3\)"),
    (lambda: fixed({}).level_for(3), r"env_id: 3 is outside \[0, 3\)"),
    (lambda: fixed({}).level_for(1.0), "env_id"),
    (lambda: fixed({}).load_state_dict({"kind": "linear"}), "kind must be 'fixed'"),
])
def test_bad_input_raises_value_error_naming_the_field(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_base_class_is_abstract_and_levels_come_for_free():
    with pytest.raises(TypeError):
        Curriculum(2)

    class Alternating(Curriculum):
        """A two-level test curriculum: even envs flat, odd envs sloped."""

        def _setup(self, seed):
            pass

        def update(self, episodes, env_step):
            pass

        def level_for(self, env_id):
            return {"slope_deg": 0.0 if env_id % 2 == 0 else 18.0}

        def all_levels(self):
            return [{"slope_deg": 0.0}, {"slope_deg": 18.0}]

        def state_dict(self):
            return {}

        def load_state_dict(self, state):
            pass

    cur = Alternating(None, 3)  # no config_class: any config
    assert cur.levels() == [{"slope_deg": 0.0}, {"slope_deg": 18.0}, {"slope_deg": 0.0}]
    assert cur.values() == [0.0, 18.0, 0.0] and cur.eval_levels() == cur.all_levels()
    assert cur.metrics() == {}


CONFIGS = {"fixed": FixedConfig(level={"slope_deg": 9.0}), "threshold": ThresholdConfig(),
           "terrain_levels": TerrainLevelsConfig(), "schedule": ScheduleConfig(),
           "learning_progress": LearningProgressConfig()}


@pytest.mark.parametrize("kind", sorted(CONFIGS))
def test_factory_builds_every_kind(kind):
    cur = make_curriculum(kind, CONFIGS[kind], 4, value_key="slope_deg", seed=1)
    assert type(cur) is KINDS[kind] and cur.kind == kind and isinstance(CONFIGS[kind], cur.config_class)
    assert len(cur.levels()) == 4 and all(isinstance(level, dict) for level in cur.all_levels())
    assert is_plain(cur.state_dict()) and all(isinstance(v, float) for v in cur.metrics().values())


def test_factory_rejects_unknown_kinds_and_configs_of_another_kind():
    assert sorted(KINDS) == sorted(CONFIGS)
    with pytest.raises(ValueError, match="kind: 'nope' is not one of"):
        make_curriculum("nope", FixedConfig(), 1)
    with pytest.raises(ValueError, match="threshold: .* is not a ThresholdConfig"):
        make_curriculum("threshold", FixedConfig(), 1)


def test_every_scheduler_is_registered_once_by_its_own_kind_and_config_class():
    """KINDS is built from the classes: a kind named twice, or a class that names no kind or config class of
    its own, would shadow another."""
    assert len(KINDS) == len(SCHEDULERS) and "base" not in KINDS
    configs = [cls.config_class for cls in SCHEDULERS]
    assert len(set(configs)) == len(configs) and object not in configs
    assert all(dataclasses.is_dataclass(c) for c in configs)
    with pytest.raises(ValueError, match="fixed: .* is not a FixedConfig"):
        FixedLevel(ThresholdConfig(), 2)  # the class's own constructor refuses it too


def test_a_level_for_every_env_resumes_with_another_env_count():
    """Kinds whose level is the same for every env keep no per-env state; terrain_levels does."""
    small = fixed({"slope_deg": 9.0}, num_envs=2)
    small.update([], 0)
    big = fixed({}, num_envs=8)
    big.load_state_dict(small.state_dict())
    assert big.levels() == [{"slope_deg": 9.0}] * 8
    assert not FixedLevel.per_env_keys
