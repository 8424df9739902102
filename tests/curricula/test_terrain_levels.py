"""TerrainLevelsCurriculum: a level per env, moved by that env's own episodes (legged_gym style)."""

import copy

import pytest

from curricula.config import TerrainLevelsConfig
from curricula.terrain_levels import TerrainLevelsCurriculum
from tests.curricula.records import episode, is_plain

LEVELS = [{"slope_deg": float(d)} for d in (0, 9, 18, 27)]


def make(num_envs=4, seed=0, **kwargs):
    kwargs.setdefault("levels", LEVELS)
    return TerrainLevelsCurriculum(TerrainLevelsConfig(**kwargs), num_envs, seed=seed)


def run(cur, env_id, progress=None, success=False):
    """One episode of ``env_id`` at its current level."""
    cur.update([episode(env_id, cur.level_for(env_id), success=success, progress=progress)], env_step=0)


def test_promotes_demotes_and_holds_by_progress():
    cur = make(promote_progress=0.8, demote_progress=0.2)
    run(cur, 0, progress=0.8)  # >= promote_progress
    assert cur.indices == [1, 0, 0, 0]
    run(cur, 0, progress=0.5)  # in between
    assert cur.indices == [1, 0, 0, 0]
    run(cur, 0, progress=0.19)
    assert cur.indices == [0, 0, 0, 0]
    run(cur, 0, progress=0.0)  # not below the first level
    assert cur.indices == [0, 0, 0, 0]
    run(cur, 2, progress=0.3, success=True)  # a success promotes whatever the progress
    assert cur.indices == [0, 0, 1, 0]
    assert cur.level_for(2) == {"slope_deg": 9.0} and cur.values() == [0.0, 0.0, 9.0, 0.0]


def test_a_list_of_promote_progress_gives_each_level_its_own():
    cur = make(num_envs=2, promote_progress=[0.5, 0.9, 0.9, 0.9], demote_progress=0.1)
    run(cur, 0, progress=0.5)  # level 0 promotes at 0.5
    assert cur.indices == [1, 0]
    run(cur, 0, progress=0.8)  # level 1 needs 0.9
    assert cur.indices == [1, 0]
    run(cur, 0, progress=0.9)
    assert cur.indices == [2, 0]
    assert cur.config.promotion_thresholds() == (0.5, 0.9, 0.9, 0.9)
    assert make(promote_progress=0.7).config.promotion_thresholds() == (0.7,) * 4


def test_missing_progress_reads_success_as_one_and_failure_as_zero():
    cur = make()
    run(cur, 1, success=True)
    run(cur, 1, success=True)
    run(cur, 1, success=False)
    assert cur.indices[1] == 1


def test_each_env_moves_by_its_own_episodes_only():
    cur = make()
    cur.update([episode(3, LEVELS[0], progress=1.0), episode(1, LEVELS[0], progress=0.5)], env_step=0)
    assert cur.indices == [0, 0, 0, 1]


def test_a_stale_episode_from_before_a_change_does_not_move_the_env_again():
    cur = make()
    batch = [episode(0, LEVELS[0], progress=1.0) for _ in range(3)]  # all three started at level 0
    cur.update(batch, env_step=0)
    assert cur.indices[0] == 1
    cur.update([episode(0, LEVELS[0], progress=0.0)], env_step=0)  # a stale failure does not demote
    assert cur.indices[0] == 1


def test_promoted_past_the_top_an_env_goes_to_a_random_level():
    cur = make(num_envs=64, initial_levels=4, seed=3)
    tops = [i for i in range(64) if cur.indices[i] == 3]
    cur.update([episode(i, LEVELS[3], progress=1.0) for i in tops], env_step=0)
    after = [cur.indices[i] for i in tops]
    assert set(after) <= {0, 1, 2, 3} and len(set(after)) >= 3  # spread over the levels
    assert cur.wraps == len(tops)
    again = make(num_envs=64, initial_levels=4, seed=3)
    again.update([episode(i, LEVELS[3], progress=1.0) for i in tops], env_step=0)
    assert again.indices == cur.indices  # the kind's own seeded generator
    other = make(num_envs=64, initial_levels=4, seed=4)
    other.update([episode(i, LEVELS[3], progress=1.0) for i in tops], env_step=0)
    assert other.indices != cur.indices


def test_initial_levels_are_spread_evenly_over_the_lowest_ones():
    assert make(num_envs=5).indices == [0] * 5
    cur = make(num_envs=7, initial_levels=3)
    assert cur.indices == [0, 1, 2, 0, 1, 2, 0]
    assert cur.levels()[:3] == LEVELS[:3]


def test_metrics_report_the_fraction_at_the_top():
    cur = make(num_envs=4, initial_levels=4)
    metrics = cur.metrics()
    assert metrics["top_fraction"] == 0.25 and metrics["mean_level_index"] == 1.5


def test_level_for_hands_out_copies():
    cur = make()
    level = cur.level_for(0)
    level["slope_deg"] = 45.0
    assert cur.level_for(0) == {"slope_deg": 0.0}
    cur.all_levels()[0]["slope_deg"] = 45.0
    assert cur.eval_levels() == LEVELS


def test_state_round_trip_is_exact_generator_included():
    a = make(num_envs=8, initial_levels=4, seed=7)
    for i in range(8):
        run(a, i, progress=1.0)
    state = a.state_dict()
    assert is_plain(state)
    b = make(num_envs=8, initial_levels=4, seed=99)  # another seed: the state's generator wins
    b.load_state_dict(copy.deepcopy(state))
    assert b.state_dict() == state
    for step in range(40):
        env_id, progress = step % 8, (1.0, 1.0, 0.0, 0.5)[step % 4]
        run(a, env_id, progress=progress)
        run(b, env_id, progress=progress)
        assert b.indices == a.indices
    assert a.wraps > 0 and b.state_dict() == a.state_dict()


def test_a_state_loads_into_a_ladder_with_rungs_inserted_each_env_keeping_its_level():
    a = make(initial_levels=4)  # envs at 0, 9, 18, 27
    run(a, 1, progress=1.0)  # env 1 to 18
    rung = {"slope_deg": 22.0, "groove_depth": 0.2}
    b = make(levels=LEVELS[:3] + [rung] + LEVELS[3:])
    b.load_state_dict(copy.deepcopy(a.state_dict()))
    assert b.levels() == a.levels() and b.indices == [0, 2, 2, 4] and b.promotions == 1
    run(b, 2, progress=1.0)
    assert b.level_for(2) == rung


def test_a_state_of_other_levels_is_refused():
    with pytest.raises(ValueError, match=r"the saved level \{'slope_deg': 27.0\} of an env is not one"):
        make(levels=LEVELS[:3]).load_state_dict(make(initial_levels=4).state_dict())
    with pytest.raises(ValueError, match="kind must be 'terrain_levels'"):
        make().load_state_dict({"kind": "threshold", "num_envs": 4})


@pytest.mark.parametrize("kwargs, match", [
    ({"levels": []}, "levels: "),
    ({"levels": [{1: 0.0}]}, r"levels\[0\]"),
    ({"promote_progress": 1.2}, r"promote_progress: 1.2 is outside \[0, 1\]"),
    ({"demote_progress": -0.5}, r"demote_progress: -0.5 is outside \[0, 1\]"),
    ({"promote_progress": 0.3, "demote_progress": 0.3}, "demote_progress: 0.3 must be below"),
    ({"promote_progress": [0.5, 0.8]}, "promote_progress: 2 values for 4 levels"),
    ({"promote_progress": [0.5, 0.8, 1.5, 0.8]}, r"promote_progress\[2\]: 1.5 is outside \[0, 1\]"),
    ({"promote_progress": [0.5, 0.8, 0.2, 0.8], "demote_progress": 0.2},
     "demote_progress: 0.2 must be below"),
    ({"initial_levels": 0}, r"initial_levels: 0 is outside \[1, inf\)"),
    ({"initial_levels": 5}, r"initial_levels: 5 is outside \[1, 4\]"),
    ({"replay_fraction": -0.1}, r"replay_fraction: -0.1 is outside \[0, 1\]"),
    ({"replay_fraction": 1.0}, r"replay_fraction: 1 is outside \[0, 1\)"),
])
def test_bad_config_is_refused_naming_the_field(kwargs, match):
    kwargs.setdefault("levels", LEVELS)
    with pytest.raises(ValueError, match=match):
        TerrainLevelsConfig(**kwargs)


def test_bad_update_is_refused_naming_the_field():
    with pytest.raises(ValueError, match=r"episodes\[1\].env_id"):
        make().update([episode(0, LEVELS[0]), episode(-1, LEVELS[0])], env_step=0)
    cur = make()
    with pytest.raises(ValueError, match=r"episodes\[1\].progress: 'far'"):
        cur.update([episode(0, LEVELS[0], progress=1.0), episode(1, LEVELS[0], progress="far")], 0)
    assert cur.indices == [0, 0, 0, 0]  # a bad batch changes nothing


def test_promotions_and_demotions_count_the_moves():
    cur = make(num_envs=1)
    for progress, index in ((0.9, 1), (0.9, 2), (0.5, 2), (0.1, 1), (0.1, 0), (0.1, 0)):
        run(cur, 0, progress=progress)
        assert cur.indices == [index]
    assert (cur.promotions, cur.demotions, cur.wraps) == (2, 2, 0)


def test_progress_at_demote_progress_holds_the_level():
    cur = make(num_envs=1, demote_progress=0.2)
    run(cur, 0, progress=0.9)
    run(cur, 0, progress=0.2)
    assert cur.indices == [1]


def test_the_level_below_the_top_promotes_to_the_top():
    cur = make(num_envs=1)
    for _ in range(3):
        run(cur, 0, progress=1.0)
    assert cur.indices == [3] and cur.wraps == 0
    assert cur.metrics() == {"mean_level_index": 3.0, "top_fraction": 1.0, "wraps": 0.0}


def test_a_stale_episode_first_in_a_batch_does_not_hide_the_others():
    cur = make(num_envs=2)
    cur.update([episode(0, LEVELS[2], progress=1.0), episode(1, LEVELS[0], progress=1.0)], env_step=0)
    assert cur.indices == [0, 1]


def test_replays_run_at_a_lower_level_move_nothing_and_survive_a_state_round_trip():
    cur = make(num_envs=2, replay_fraction=0.5, promote_progress=0.8, demote_progress=0.1, seed=3)
    for _ in range(3):
        run(cur, 0, progress=0.9)  # env 0 climbs to 27 degrees (replays in between move nothing)
        if cur.replay[0] is not None:
            assert cur.level_for(0) == LEVELS[cur.replay[0]] and cur.replay[0] < cur.indices[0]
            run(cur, 0, progress=0.0)  # a failed replay does not demote
            assert cur.replay[0] is None
    seen, counted = [], 0
    for _ in range(200):  # at the top (27 degrees) without passing it: rule 4 never fires
        level = cur.level_for(0)
        seen.append(level["slope_deg"])
        counted += level == LEVELS[cur.indices[0]]
        run(cur, 0, progress=0.5)
    assert cur.indices[0] == 3 and cur.wraps == 0
    assert {0.0, 9.0, 18.0} <= set(seen) and 0.2 < 1 - counted / 200 < 0.45  # p / (1 + p) = 1/3 replays
    assert cur.metrics()["replays"] == cur.replays > 50
    state = cur.state_dict()
    assert is_plain(state)
    twin = make(num_envs=2, replay_fraction=0.5, promote_progress=0.8, demote_progress=0.1, seed=9)
    twin.load_state_dict(copy.deepcopy(state))
    assert twin.state_dict() == state
    for _ in range(20):
        run(cur, 0, progress=0.5)
        run(twin, 0, progress=0.5)
    assert twin.state_dict() == cur.state_dict()


def test_no_replay_by_default_and_a_state_from_before_replays_loads():
    cur = make(initial_levels=4)
    for _ in range(50):
        run(cur, 3, progress=0.5)
    assert cur.replays == 0 and cur.replay == [None] * 4
    state = cur.state_dict()
    del state["replay"], state["replays"]  # a checkpoint written before rule 5
    other = make(initial_levels=4, replay_fraction=0.2)
    other.load_state_dict(state)
    assert other.indices == cur.indices and other.replay == [None] * 4


def test_a_replay_hands_an_env_only_levels_strictly_below_its_own():
    cur = make(num_envs=4, replay_fraction=0.9, promote_progress=0.8, demote_progress=0.1, seed=11,
               initial_levels=len(LEVELS))
    for step in range(1, 300):
        cur.update([episode(e, cur.level_for(e), progress=[0.9, 0.5, 0.05][(step + e) % 3])
                    for e in range(4)], 1000 * step)
        for e in range(4):
            if cur.replay[e] is not None:
                assert LEVELS.index(cur.level_for(e)) < cur.indices[e]
    assert cur.replays > 50


def test_replay_first_fraction_sends_that_share_of_replays_to_the_first_level():
    """An env at the top of many rungs: a uniform replay picks the flat 1 time in 3 here; with
    replay_first_fraction 0.5 about 1/2 + 1/2 * 1/3 = 2/3 of the replays are the flat, with 1 all of them."""
    def flat_share(q):
        cur = make(num_envs=1, replay_fraction=0.9, replay_first_fraction=q, initial_levels=1, seed=5)
        cur.indices[0] = 3
        flats = replays = 0
        for _ in range(600):
            run(cur, 0, progress=0.5)  # holds at 27 degrees, a replay about every other update
            if cur.replay[0] is not None:
                replays += 1
                flats += cur.replay[0] == 0
        return flats / replays, replays

    share, replays = flat_share(0.0)
    assert replays > 200 and 0.25 < share < 0.42
    assert 0.58 < flat_share(0.5)[0] < 0.76
    assert flat_share(1.0)[0] == 1.0


def test_replay_first_fraction_0_draws_what_runs_before_it_drew():
    """The default must not change the generator's stream of runs that predate the option: the numbers are
    those the curriculum gave before it had one (commit a909681)."""
    cur = make(num_envs=3, replay_fraction=0.5, seed=2, initial_levels=4)
    for step in range(100):
        cur.update([episode(e, cur.level_for(e), progress=[0.9, 0.5, 0.05][(step + e) % 3])
                    for e in range(3)], step)
    assert (cur.indices, cur.replays) == ([2, 1, 1], 82)


def test_replay_first_fraction_outside_0_1_is_refused_by_name():
    with pytest.raises(ValueError, match="replay_first_fraction"):
        TerrainLevelsConfig(levels=LEVELS, replay_first_fraction=1.5)
