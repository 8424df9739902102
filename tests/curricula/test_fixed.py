"""FixedLevel, the Curriculum base and the kind factory (pure Python, milliseconds)."""

import copy

import pytest

from curricula.base import Curriculum
from curricula.factory import KINDS, make_curriculum
from curricula.fixed import FixedLevel

EPISODES = [
    {"return": 10.0, "length": 100, "success": False, "max_height": 0.4, "max_distance": 2.0},
    {"return": 30.0, "length": 400, "success": True, "max_height": 1.4, "max_distance": 9.0},
]


def test_fixed_level_hands_out_copies_of_the_same_options():
    cur = FixedLevel({"slope_deg": 18.0, "course": "grooved-18"})
    levels = cur.levels(3)
    assert levels == [{"slope_deg": 18.0, "course": "grooved-18"}] * 3
    levels[0]["slope_deg"] = 45.0  # a worker mutating its level must not change the curriculum
    assert cur.level_for(0) == {"slope_deg": 18.0, "course": "grooved-18"}
    assert cur.level_for(0) is not cur.level_for(0)


def test_fixed_level_does_not_alias_the_constructor_argument():
    options = {"slope_deg": 9.0}
    cur = FixedLevel(options)
    options["slope_deg"] = 27.0
    assert cur.level_for(5) == {"slope_deg": 9.0}


def test_update_counts_episodes_and_leaves_the_level():
    cur = FixedLevel({"slope_deg": 9.0})
    cur.update(EPISODES)
    cur.update([])
    assert cur.episodes_seen == 2
    assert cur.level_for(1) == {"slope_deg": 9.0}
    assert cur.level_value == 9.0


def test_level_value_reads_the_value_key_or_zero():
    assert FixedLevel({}).level_value == 0.0
    assert FixedLevel({"course": "flat"}).level_value == 0.0
    assert FixedLevel({"difficulty": 3}, value_key="difficulty").level_value == 3.0
    assert FixedLevel({"slope_deg": True}).level_value == 0.0  # a bool is not a level number


def test_state_dict_round_trip_restores_options_and_count():
    a = FixedLevel({"slope_deg": 27.0})
    a.update(EPISODES)
    state = a.state_dict()
    assert state == copy.deepcopy(state)  # plain containers only
    b = FixedLevel({})
    b.load_state_dict(state)
    assert b.level_for(0) == {"slope_deg": 27.0}
    assert b.episodes_seen == 2
    assert b.level_value == 27.0


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: FixedLevel(["slope_deg"]), "options"),
        (lambda: FixedLevel({1: 2.0}), "options"),
        (lambda: FixedLevel({}, value_key=""), "value_key"),
        (lambda: FixedLevel({}).level_for(-1), r"env_index: -1 is outside \[0, inf\)"),
        (lambda: FixedLevel({}).level_for(1.0), "env_index"),
        (lambda: FixedLevel({}).levels(0), r"num_envs: 0 is outside \[1, inf\)"),
        (lambda: FixedLevel({}).update({"return": 1.0}), "episode_stats"),
        (lambda: FixedLevel({}).load_state_dict({"kind": "linear"}), "kind must be 'fixed'"),
    ],
)
def test_bad_input_raises_value_error_naming_the_field(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_base_class_is_abstract_and_levels_come_for_free():
    with pytest.raises(TypeError):
        Curriculum()

    class Alternating(Curriculum):
        """A two-level test curriculum: even envs flat, odd envs sloped."""

        def update(self, episode_stats):
            pass

        def level_for(self, env_index):
            return {"slope_deg": 0.0 if env_index % 2 == 0 else 18.0}

        @property
        def level_value(self):
            return 9.0

        def state_dict(self):
            return {}

        def load_state_dict(self, state):
            pass

    assert Alternating().levels(3) == [{"slope_deg": 0.0}, {"slope_deg": 18.0}, {"slope_deg": 0.0}]


def test_factory_builds_every_kind_and_rejects_unknown_ones():
    assert "fixed" in KINDS
    cur = make_curriculum("fixed", {"slope_deg": 9.0})
    assert isinstance(cur, FixedLevel) and cur.level_for(0) == {"slope_deg": 9.0}
    assert make_curriculum("fixed").level_for(0) == {}
    with pytest.raises(ValueError, match="kind: 'nope' is not one of"):
        make_curriculum("nope")
    with pytest.raises(ValueError, match="params"):
        make_curriculum("fixed", {}, {"rate": 2})
