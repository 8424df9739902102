"""ThresholdCurriculum: one level for all envs, promoted / demoted by a window of episodes at it."""

import copy

import pytest

from curricula.config import ThresholdConfig
from curricula.threshold import ThresholdCurriculum
from tests.curricula.records import episode, is_plain

LEVELS = [{"slope_deg": 0.0}, {"slope_deg": 9.0}, {"slope_deg": 18.0}]


def make(num_envs=4, **kwargs):
    kwargs.setdefault("levels", LEVELS)
    return ThresholdCurriculum(ThresholdConfig(**kwargs), num_envs)


def at(cur, progress, n, env_id=0, **kwargs):
    """``n`` episodes at ``cur``'s current level, each with this progress."""
    return [episode(env_id, cur.level_for(env_id), progress=progress, **kwargs) for _ in range(n)]


def test_promotes_when_the_full_window_reaches_the_threshold():
    cur = make(window=3, promote=0.5)
    cur.update(at(cur, 0.1, 2), env_step=100)
    assert cur.index == 0 and cur.metrics()["window_fill"] == pytest.approx(2 / 3)  # not full yet
    cur.update(at(cur, 0.9, 1), env_step=200)
    assert cur.index == 0  # (0.1, 0.1, 0.9): 0.37
    cur.update(at(cur, 0.9, 1), env_step=300)
    assert cur.index == 1  # (0.1, 0.9, 0.9): 0.63
    assert cur.levels() == [{"slope_deg": 9.0}] * 4
    assert cur.metrics()["level_index"] == 1.0


def test_the_window_mean_is_compared_with_promote_inclusively():
    cur = make(window=2, promote=0.5)
    cur.update(at(cur, 0.25, 1) + at(cur, 0.75, 1), env_step=0)
    assert cur.index == 1


def test_a_sliding_window_keeps_only_the_last_episodes():
    cur = make(window=3, promote=0.7)
    cur.update(at(cur, 0.0, 3), env_step=0)  # full, mean 0
    cur.update(at(cur, 1.0, 2), env_step=0)  # (0, 1, 1): 0.67 < 0.7
    assert cur.index == 0 and cur.metrics()["window_mean"] == pytest.approx(2 / 3)
    cur.update(at(cur, 1.0, 1), env_step=0)  # (1, 1, 1)
    assert cur.index == 1
    assert cur.metrics()["window_mean"] == 0.0 and cur.metrics()["window_fill"] == 0.0  # cleared


def test_the_success_statistic_ignores_progress():
    cur = make(window=2, promote=0.5, statistic="success")
    cur.update(at(cur, 1.0, 2, success=False), env_step=0)
    assert cur.index == 0
    cur.update(at(cur, 0.0, 2, success=True), env_step=0)
    assert cur.index == 1


def test_missing_progress_counts_a_success_as_one_and_a_failure_as_zero():
    cur = make(window=2, promote=0.5)  # statistic progress, but a non-climb env reports none
    cur.update([episode(0, LEVELS[0], success=True), episode(1, LEVELS[0], success=False)], env_step=0)
    assert cur.index == 1


def test_only_episodes_at_the_current_level_count():
    cur = make(window=2, promote=0.5)
    cur.update(at(cur, 1.0, 2), env_step=0)
    assert cur.index == 1
    stale = [episode(k, LEVELS[0], progress=1.0) for k in range(4)]  # started before the promotion
    cur.update(stale, env_step=0)
    assert cur.index == 1 and cur.metrics()["window_fill"] == 0.0
    # inside one batch: after the promotion, the rest of the batch ran at the old level
    cur = make(window=2, promote=0.5)
    cur.update([episode(k, LEVELS[0], progress=1.0) for k in range(4)], env_step=0)
    assert cur.index == 1


def test_demotes_below_demote_and_never_below_the_first_level():
    cur = make(window=2, promote=0.8, demote=0.2)
    cur.update(at(cur, 0.0, 4), env_step=0)
    assert cur.index == 0
    cur.update(at(cur, 1.0, 2), env_step=0)
    assert cur.index == 1
    cur.update(at(cur, 0.5, 2), env_step=0)  # between the thresholds: stays
    assert cur.index == 1
    cur.update(at(cur, 0.1, 2), env_step=0)
    assert cur.index == 0 and cur.demotions == 1


def test_without_demote_it_never_steps_back():
    cur = make(window=1, promote=0.5)
    cur.update(at(cur, 1.0, 1), env_step=0)
    cur.update(at(cur, 0.0, 10), env_step=0)
    assert cur.index == 1


def test_stays_at_the_last_level():
    cur = make(window=1, promote=0.5)
    for _ in range(5):
        cur.update(at(cur, 1.0, 1), env_step=0)
    assert cur.index == 2 and cur.level_for(3) == {"slope_deg": 18.0}


def test_eval_and_all_levels_are_every_level_and_copies():
    cur = make()
    assert cur.all_levels() == LEVELS and cur.eval_levels() == LEVELS
    cur.all_levels()[0]["slope_deg"] = 45.0
    level = cur.level_for(0)
    level["slope_deg"] = 45.0
    assert cur.level_for(0) == {"slope_deg": 0.0} and cur.all_levels() == LEVELS
    assert cur.values() == [0.0] * 4


def test_state_round_trip_is_exact():
    a = make(window=3, promote=0.6, demote=0.3)
    a.update(at(a, 1.0, 3) + at(a, 0.5, 1), env_step=0)
    a.update(at(a, 0.7, 2), env_step=0)
    state = a.state_dict()
    assert is_plain(state)
    b = make(window=3, promote=0.6, demote=0.3)
    b.load_state_dict(copy.deepcopy(state))
    assert b.state_dict() == state and b.metrics() == a.metrics()
    for progress in (0.9, 0.0, 0.0, 0.0, 0.8, 0.8, 0.8):
        a.update(at(a, progress, 1), env_step=0)
        b.update(at(b, progress, 1), env_step=0)
        assert b.levels() == a.levels()
    assert b.state_dict() == a.state_dict()


def test_a_state_of_other_levels_or_another_kind_is_refused():
    state = make().state_dict()
    with pytest.raises(ValueError, match="levels"):
        make(levels=LEVELS[:2]).load_state_dict(state)
    with pytest.raises(ValueError, match="kind must be 'threshold'"):
        make().load_state_dict({"kind": "fixed"})
    other = make(num_envs=2)  # one level for every env: a resume with another env count keeps it
    other.load_state_dict(state)
    assert other.state_dict()["index"] == state["index"]


@pytest.mark.parametrize("kwargs, match", [
    ({"levels": []}, "levels: "),
    ({"levels": [{"slope_deg": 0.0}, 9.0]}, r"levels\[1\]"),
    ({"statistic": "return"}, "statistic: 'return'"),
    ({"window": 0}, r"window: 0 is outside \[1, inf\)"),
    ({"window": 2.5}, "window: 2.5 is not an integer"),
    ({"promote": 1.5}, r"promote: 1.5 is outside \[0, 1\]"),
    ({"promote": float("nan")}, "promote: nan"),
    ({"demote": -0.1}, r"demote: -0.1 is outside \[0, 1\]"),
    ({"promote": 0.5, "demote": 0.5}, "demote: 0.5 must be below promote"),
])
def test_bad_config_is_refused_naming_the_field(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ThresholdConfig(**kwargs)


@pytest.mark.parametrize("episodes, env_step, match", [
    ([episode(4, LEVELS[0])], 0, r"episodes\[0\].env_id: 4 is outside \[0, 4\)"),
    ([{"env_id": 0, "success": True}], 0, r"episodes\[0\].level"),
    ({"env_id": 0}, 0, "episodes: "),
    ([], -1, r"env_step: -1 is outside \[0, inf\)"),
])
def test_bad_update_is_refused_naming_the_field(episodes, env_step, match):
    with pytest.raises(ValueError, match=match):
        make().update(episodes, env_step)


def test_promotions_and_demotions_count_the_moves():
    cur = make(window=1, promote=0.5, demote=0.2)
    for progress, index in ((0.9, 1), (0.9, 2), (0.9, 2), (0.1, 1), (0.1, 0), (0.1, 0)):
        cur.update(at(cur, progress, 1), env_step=0)
        assert cur.index == index
    assert (cur.promotions, cur.demotions) == (2, 2)  # held at the top and at the bottom: no move


def test_the_window_mean_is_compared_with_demote_strictly():
    cur = make(window=2, promote=0.8, demote=0.5)
    cur.update(at(cur, 0.9, 2), env_step=0)
    assert cur.index == 1
    cur.update(at(cur, 0.25, 1) + at(cur, 0.75, 1), env_step=0)
    assert cur.index == 1 and cur.demotions == 0  # mean 0.5 is not below 0.5
    cur.update(at(cur, 0.2, 1), env_step=0)
    assert cur.index == 0  # (0.75, 0.2)


def test_a_stale_episode_first_in_a_batch_does_not_hide_the_others():
    cur = make(window=2, promote=0.5)
    stale = episode(0, LEVELS[1], progress=0.0)
    cur.update([stale, *at(cur, 0.9, 2)], env_step=0)
    assert cur.index == 1


def test_a_loaded_window_keeps_its_length():
    a = make(window=3, promote=0.5)
    a.update(at(a, 1.0, 1) + at(a, 0.0, 1), env_step=0)
    b = make(window=3, promote=0.5)
    b.load_state_dict(copy.deepcopy(a.state_dict()))
    for cur in (a, b):
        cur.update(at(cur, 0.0, 1), env_step=0)  # (1, 0, 0): stays
        cur.update(at(cur, 1.0, 2), env_step=0)  # (0, 0, 1) then (0, 1, 1): promoted
    assert a.index == b.index == 1 and b.state_dict() == a.state_dict()
