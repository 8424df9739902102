"""LevelStats and level_names: per-level success rates and first passes, two rungs of one slope apart."""

import copy
import math

import pytest

from cluster.outputs import tags
from cluster.runtime.evaluate import eval_scalars
from curricula.base import level_names
from curricula.stats import LevelStats
from tests.curricula.records import episode, is_plain

RUNG = {"slope_deg": 36.0, "start_x": 2.0, "groove_depth": 0.2}
LADDER = [{"slope_deg": 30.0, "start_x": 2.0}, RUNG, {"slope_deg": 36.0, "start_x": 2.0},
          {"slope_deg": 40.0, "start_x": 2.0}]


def test_a_name_is_the_value_and_what_tells_two_levels_of_one_value_apart():
    assert level_names(LADDER, "slope_deg") == ["30", "36_groove_depth_0.2", "36", "40"]
    two = [{"slope_deg": 36.0, "groove_width": 0.25}, {"slope_deg": 36.0, "groove_depth": 0.2}]
    assert level_names(two, "slope_deg") == ["36_groove_width_0.25", "36_groove_depth_0.2"]
    assert level_names([{"slope_deg": 9.0}, {"slope_deg": 9.0}], "slope_deg") == ["9", "9"]  # equal levels
    assert level_names([{"course": "steps-18"}, {"course": "slope-18"}], "slope_deg") == [
        "0_course_steps-18", "0_course_slope-18"]
    ranges = [{"slope_deg": 36.0, "groove_depth": (0.2, 0.3)}, {"slope_deg": 36.0, "groove_depth": 0.1}]
    assert level_names(ranges, "slope_deg") == ["36_groove_depth_0.2-0.3", "36_groove_depth_0.1"]


def test_rates_first_passes_and_the_highest_passed_level():
    stats = LevelStats(window=2)
    assert math.isnan(stats.highest_passed) and stats.success_rates() == {}
    stats.record([episode(0, {"slope_deg": 9.0}, success=True), episode(1, {"slope_deg": 0.0})], env_step=100)
    stats.record([episode(0, {"slope_deg": 9.0}), episode(0, {"slope_deg": 9.0})], env_step=200)
    assert stats.success_rates() == {"0": 0.0, "9": 0.0}  # the window holds the last two
    assert stats.first_passed == {"9": 100} and stats.newly_passed() == [("9", 100)]
    assert stats.newly_passed() == [] and stats.highest_passed == 9.0


def test_two_rungs_of_one_slope_are_counted_apart():
    stats = LevelStats(levels=LADDER)
    stats.record([episode(0, RUNG, success=True), episode(1, LADDER[2]), episode(2, LADDER[0], success=True)],
                 env_step=50)
    assert stats.success_rates() == {"30": 1.0, "36_groove_depth_0.2": 1.0, "36": 0.0}
    assert list(stats.success_rates()) == ["30", "36", "36_groove_depth_0.2"]  # by value, then name
    assert stats.first_passed == {"30": 50, "36_groove_depth_0.2": 50} and stats.highest_passed == 36.0
    assert tags.curriculum_success_tag("36_groove_depth_0.2") == "curriculum/success_rate/36_groove_depth_0.2"
    assert tags.curriculum_success_tag(36.0) == "curriculum/success_rate/36"


def test_continuous_levels_are_binned():
    stats = LevelStats(bin_width=5.0)
    stats.record([episode(0, {"slope_deg": 11.2}, success=True), episode(1, {"slope_deg": 9.1})], env_step=10)
    assert stats.success_rates() == {"10": 0.5}


def test_state_round_trip_and_a_state_from_before_level_names():
    stats = LevelStats(levels=LADDER)
    stats.record([episode(0, RUNG, success=True), episode(1, LADDER[3])], env_step=70)
    state = copy.deepcopy(stats.state_dict())
    assert is_plain(state)
    twin = LevelStats(levels=LADDER)
    twin.load_state_dict(state)
    assert twin.state_dict() == stats.state_dict() and twin.highest_passed == 36.0
    old = {"recent": [[0.0, [False]], [9.0, [True, False]]], "first_passed": [[9.0, 1234]]}  # keyed by value
    twin.load_state_dict(old)
    assert twin.success_rates() == {"0": 0.0, "9": 0.5} and twin.first_passed == {"9": 1234}
    assert twin.highest_passed == 9.0


@pytest.mark.parametrize("bad, match", [({"window": 0}, r"window: 0"), ({"bin_width": -1.0}, "bin_width")])
def test_bad_arguments_are_refused(bad, match):
    with pytest.raises(ValueError, match=match):
        LevelStats(**bad)


def test_eval_scalars_give_two_rungs_of_one_slope_their_own_tags():
    result = {"mean": {"max_distance": 2.0, "success": 0.5},
              "levels": [(RUNG, {"max_distance": 3.0, "success": 1.0}),
                         (LADDER[2], {"max_distance": 1.0, "success": 0.0})]}
    out = eval_scalars(result, "slope_deg")
    assert out[tags.eval_level_tag("max_distance", "36_groove_depth_0.2")] == 3.0
    assert out["eval/max_distance/36"] == 1.0 and out[tags.EVAL_MAX_LEVEL_CLIMBED] == 36.0
