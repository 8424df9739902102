"""ScheduleCurriculum: levels by env step, piecewise constant or linearly interpolated."""

import copy

import pytest

from curricula.config import ScheduleConfig
from curricula.schedule import ScheduleCurriculum
from tests.curricula.records import episode, is_plain

STEPS = [0, 1000, 3000]
LEVELS = [{"slope_deg": 0.0, "course": "flat", "friction": 1},
          {"slope_deg": 20.0, "course": "grooved", "friction": 2},
          {"slope_deg": 40.0, "course": "steep"}]


def make(interpolate=False, num_envs=3):
    return ScheduleCurriculum(ScheduleConfig(steps=STEPS, levels=LEVELS, interpolate=interpolate), num_envs)


def at(cur, env_step):
    cur.update([], env_step)
    return cur.level_for(0)


def test_each_level_holds_from_its_step_to_the_next():
    cur = make()
    assert cur.level_for(0) == LEVELS[0]  # before any update: the first level
    assert at(cur, 999) == LEVELS[0]
    assert at(cur, 1000) == LEVELS[1]
    assert at(cur, 2999) == LEVELS[1]
    assert at(cur, 3000) == LEVELS[2] and at(cur, 10**9) == LEVELS[2]
    assert cur.levels() == [LEVELS[2]] * 3 and cur.metrics() == {"level_index": 2.0}
    assert at(cur, 10) == LEVELS[0]  # a function of env_step only (a run resumed from an earlier checkpoint)


def test_interpolation_moves_the_numbers_both_levels_set_and_keeps_the_rest():
    cur = make(interpolate=True)
    assert at(cur, 0) == {"slope_deg": 0.0, "course": "flat", "friction": 1.0}
    assert at(cur, 250) == {"slope_deg": 5.0, "course": "flat", "friction": 1.25}
    # friction is not set by the last level: it stays at level 1's value
    assert at(cur, 2000) == {"slope_deg": 30.0, "course": "grooved", "friction": 2}
    assert at(cur, 5000) == LEVELS[2]
    assert cur.values() == [40.0] * 3
    assert cur.value_bin == 4.0 and make().value_bin == 0.0  # continuous values are binned for the stats


def test_episodes_are_checked_but_do_not_move_the_level():
    cur = make()
    cur.update([episode(1, LEVELS[0], success=True, progress=1.0)], env_step=5)
    assert cur.level_for(1) == LEVELS[0]
    with pytest.raises(ValueError, match=r"episodes\[0\].env_id: 3"):
        cur.update([episode(3, LEVELS[0])], env_step=5)
    with pytest.raises(ValueError, match="env_step: 1.5"):
        cur.update([], env_step=1.5)


def test_all_levels_are_the_listed_ones_and_level_for_hands_out_copies():
    cur = make(interpolate=True)
    assert cur.all_levels() == LEVELS and cur.eval_levels() == LEVELS
    level = at(cur, 500)
    level["slope_deg"] = 90.0
    assert cur.level_for(0)["slope_deg"] == 10.0
    cur.all_levels()[0]["course"] = "x"
    assert cur.all_levels() == LEVELS


def test_state_round_trip_is_exact():
    a = make(interpolate=True)
    a.update([], 1234)
    state = a.state_dict()
    assert is_plain(state)
    b = make(interpolate=True)
    b.load_state_dict(copy.deepcopy(state))
    assert b.levels() == a.levels() and b.state_dict() == state
    for step in (1500, 2999, 4000):
        assert at(a, step) == at(b, step)
    with pytest.raises(ValueError, match="kind must be 'schedule'"):
        b.load_state_dict({"kind": "threshold"})


@pytest.mark.parametrize("kwargs, match", [
    ({"steps": [], "levels": []}, "levels: "),
    ({"steps": [0, 10], "levels": [{}]}, "steps: 2 entries but levels has 1"),
    ({"steps": [5], "levels": [{}]}, "steps: .* must start at 0 and increase"),
    ({"steps": [0, 10, 10], "levels": [{}, {}, {}]}, "steps: .* must start at 0 and increase"),
    ({"steps": [0, 20, 10], "levels": [{}, {}, {}]}, "steps: .* must start at 0 and increase"),
    ({"steps": [0, 1.5], "levels": [{}, {}]}, r"steps\[1\]: 1.5 is not an integer"),
    ({"steps": 0, "levels": [{}]}, "steps: 0 must be a list"),
    ({"steps": [0], "levels": [{}], "interpolate": "yes"}, "interpolate: 'yes' is not a bool"),
])
def test_bad_config_is_refused_naming_the_field(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ScheduleConfig(**kwargs)


def test_interpolated_schedule_starts_at_its_first_level_and_bins_its_range():
    cur = ScheduleCurriculum(ScheduleConfig(steps=(0, 10), levels=({"slope_deg": 10.0}, {"slope_deg": 30.0}),
                                            interpolate=True), 1)
    assert cur.level_for(0) == {"slope_deg": 10.0} and cur.state_dict()["env_step"] == 0
    assert cur.value_bin == pytest.approx(2.0)  # (30 - 10) / 10


@pytest.mark.parametrize("env_step", [-1, 5.5, True, "5"])
def test_a_state_with_a_bad_env_step_is_refused(env_step):
    cur = make()
    state = {**cur.state_dict(), "env_step": env_step}
    with pytest.raises(ValueError, match=r"^state: env_step .* is outside \[0, inf\)$"):
        cur.load_state_dict(state)
    cur.load_state_dict(make().state_dict())  # env_step 0 is a valid state
    assert cur.env_step == 0 and cur.level_for(0) == LEVELS[0]
