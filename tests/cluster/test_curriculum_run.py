"""The curriculum inside a run, stepped in this process (``InlineBackend``: real workers, climb envs and
learner, no Ray): what the curriculum is fed, what the envs get, what TensorBoard shows, resuming."""

from __future__ import annotations

import os

import pytest

os.environ.setdefault("OMP_NUM_THREADS", "1")

import torch  # noqa: E402

torch.set_num_threads(1)

from cluster.config.loader import config_from_dict  # noqa: E402
from cluster.errors import ConfigError  # noqa: E402
from cluster.outputs import tags  # noqa: E402
from cluster.outputs.tb import read_scalars  # noqa: E402
from cluster.runtime.backend import InlineBackend  # noqa: E402
from cluster.runtime.factory import check_env  # noqa: E402
from cluster.runtime.loops import SyncLoop  # noqa: E402
from cluster.runtime.prepare import prepare  # noqa: E402
from cluster.runtime.run import Run  # noqa: E402

SMALL = {"hidden_sizes": [8]}
SLOPES = [{"slope_deg": 0.0}, {"slope_deg": 9.0}, {"slope_deg": 18.0}]


def climb_run(curriculum: dict, total: int = 320, **train) -> dict:
    """2 workers x 2 envs of the 9 degree slope course, 8-step episodes, tiny TRPO."""
    return {
        "env": {"id": "climb/AntSlope-v0", "kwargs": {"course": "slope-9"}, "max_episode_steps": 8},
        "algo": {"name": "trpo", "policy_net": SMALL, "value_net": SMALL, "value_epochs": 1},
        "workers": {"num_workers": 2, "envs_per_worker": 2},
        "train": {"total_steps": total, "steps_per_iteration": 80, **train},
        "checkpoint": {"every": 0},
        "curriculum": curriculum,
    }


def start(raw: dict, run_dir, resume=None) -> Run:
    return Run(prepare(config_from_dict(raw), run_dir, resume), InlineBackend(), progress=False)


def env_slopes(run: Run) -> list[float]:
    """The slope each env's course has now, env_id order (read from the envs themselves)."""
    out = []
    for slot in run.pool.slots:
        for env in slot.actor._instance.collector.envs:
            course = env.unwrapped.course
            out.append(max(course.segment_slope_deg(i) for i in range(len(course.segments))))
    return out


def test_episode_records_carry_the_global_env_id_and_their_level(tmp_path):
    raw = climb_run({"kind": "fixed", "fixed": {"level": {"slope_deg": 9.0}}})
    run = start(raw, tmp_path)
    seen = []
    original = run.curriculum.update

    def spy(episodes, env_step):
        seen.extend(episodes)
        original(episodes, env_step)

    run.curriculum.update = spy
    try:
        SyncLoop(run).step()  # 20 steps per env: two 8-step episodes each
    finally:
        run.close()
    assert sorted({ep["env_id"] for ep in seen}) == [0, 1, 2, 3]  # worker 1's envs are 2 and 3, not 0 and 1
    assert all(ep["level"] == {"slope_deg": 9.0} for ep in seen)
    assert all(0.0 <= ep["progress"] <= 1.0 for ep in seen)


def test_an_easy_threshold_moves_every_env_up_and_the_envs_get_the_new_slope(tmp_path):
    raw = climb_run({"kind": "threshold", "threshold": {"levels": SLOPES, "statistic": "progress",
                                                        "window": 4, "promote": 0.0}})
    run = start(raw, tmp_path)
    try:
        assert run.curriculum.values() == [0.0] * 4
        loop = SyncLoop(run)
        loop.step()
        assert run.curriculum.values() == [9.0] * 4  # 8 episodes at level 0 filled the window
        loop.step()  # the envs start their next episodes on the new course
        assert env_slopes(run) == [9.0] * 4  # (a promotion to 18 after this step applies at the next reset)
        while not loop.done():
            loop.step()
        run.logger.flush()
    finally:
        run.close()
    scalars = read_scalars(tmp_path)
    assert scalars[tags.CURRICULUM_LEVEL_MEAN][-1][1] == 18.0
    assert [v for _, v in scalars[tags.CURRICULUM_LEVEL_MIN]][0] == 9.0
    assert tags.curriculum_success_tag(0.0) in scalars
    assert tags.curriculum_metric_tag("level_index") in scalars


def test_a_resumed_run_keeps_every_envs_level_and_the_scheduler_state(tmp_path):
    raw = climb_run({"kind": "terrain_levels", "terrain_levels": {
        "levels": SLOPES, "promote_progress": 0.01, "demote_progress": 0.0, "initial_levels": 3}})
    run = start(raw, tmp_path)
    try:
        assert set(run.curriculum.values()) == {0.0, 9.0, 18.0}  # spread over the lowest three levels
        SyncLoop(run).step()
        levels, state = run.curriculum.levels(), run.curriculum.state_dict()
        stats = run.level_stats.state_dict()
        ckpt = run.checkpoint()
    finally:
        run.close()
    resumed = start(raw, tmp_path, resume=ckpt)
    try:
        assert resumed.curriculum.levels() == levels
        assert resumed.curriculum.state_dict() == state
        assert resumed.level_stats.state_dict() == stats
        assert [slot.actor._instance._levels for slot in resumed.pool.slots] == [levels[:2], levels[2:]]
    finally:
        resumed.close()


def test_every_level_is_checked_against_the_env_before_any_actor(tmp_path):
    raw = climb_run({"kind": "threshold", "threshold": {"levels": [{"slope_deg": 9.0}, {"slop_deg": 18.0}]}})
    with pytest.raises(ConfigError, match=r"curriculum.threshold: climb/AntSlope-v0 rejected the level "
                                          r"\{'slop_deg': 18.0\}"):
        check_env(config_from_dict(raw))


def test_levels_are_checked_whole_as_the_run_applies_them(tmp_path):
    """A groove-depth level after a course switch: the collector sends it with ``course: None`` (the env's
    own grooved course), so the check must too; a groove depth on a course without grooves stays refused."""
    raw = climb_run({"kind": "threshold", "threshold": {"levels": [{"course": "steps-small"},
                                                                   {"groove_depth": 0.2}]}})
    raw["env"]["kwargs"] = {"course": "grooved-18"}
    check_env(config_from_dict(raw))
    raw["curriculum"]["threshold"]["levels"] = [{"groove_depth": 0.2, "course": "steps-small"}]
    with pytest.raises(ConfigError, match="groove_depth"):
        check_env(config_from_dict(raw))


def test_terrain_levels_replays_reach_the_envs_as_lower_slopes(tmp_path):
    """Envs spread over 0, 9 and 18 degrees; with replay_fraction 0.9 an env above 0 degrees spends most
    iterations at a lower slope (read from the envs' own courses; the unit tests show they move nothing)."""
    raw = climb_run({"kind": "terrain_levels", "terrain_levels": {
        "levels": SLOPES, "promote_progress": 0.01, "demote_progress": 0.0, "initial_levels": 3,
        "replay_fraction": 0.9}}, total=800)
    run = start(raw, tmp_path)
    try:
        loop, lower, indices = SyncLoop(run), 0, [list(run.curriculum.indices)]
        while not loop.done():
            loop.step()
            own = [SLOPES[i]["slope_deg"] for i in indices[-1]]  # the levels the envs were sent last time
            lower += sum(slope < mine for slope, mine in zip(env_slopes(run), own, strict=True))
            indices.append(list(run.curriculum.indices))
        run.logger.flush()
    finally:
        run.close()
    assert lower > 0 and run.curriculum.replays > 0
    assert tags.curriculum_metric_tag("replays") in read_scalars(tmp_path)
