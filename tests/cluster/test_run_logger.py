"""The run's logger and counters, driven with plain dicts: no actor, no Ray (``cluster.runtime.run_logger``,
``cluster.runtime.counters``)."""

from __future__ import annotations

import math

from cluster.config.loader import config_from_dict
from cluster.outputs import tags
from cluster.outputs.tb import read_scalars, read_text
from cluster.runtime.counters import Counters
from cluster.runtime.factory import make_run_curriculum
from cluster.runtime.run_logger import RunLogger, curriculum_scalars
from curricula.stats import LevelStats

RAW = {"workers": {"num_workers": 2, "envs_per_worker": 2},
       "train": {"total_steps": 400, "steps_per_iteration": 200}}


def parts(tmp_path, step=0, resumed=False):
    cfg = config_from_dict(RAW)
    curriculum = make_run_curriculum(cfg)
    stats = LevelStats(cfg.curriculum.value_key, bin_width=curriculum.value_bin,
                       levels=() if curriculum.value_bin else curriculum.all_levels())
    return cfg, curriculum, stats, RunLogger(cfg, tmp_path, step, resumed=resumed, progress=False)


def test_counters_count_the_accepted_samples():
    c = Counters(total_steps=100, episodes=1)
    metas = [{"steps": 50, "unstable_resets": 1, "episodes": [{"return": 1.0}]},
             {"steps": 50, "unstable_resets": 0, "episodes": [{"return": 3.0}, {"return": 5.0}]}]
    assert c.count(metas) == [{"return": 1.0}, {"return": 3.0}, {"return": 5.0}]
    assert (c.total_steps, c.episodes, c.unstable_resets) == (200, 4, 1)
    assert Counters.from_dict(c.to_dict()) == c


def test_an_iteration_is_written_at_the_counters_step(tmp_path):
    cfg, curriculum, stats, logger = parts(tmp_path)
    counters = Counters(iteration=1, total_steps=200, episodes=2, worker_restarts=1)
    episodes = [{"return": 2.0, "length": 10}, {"return": 4.0, "length": 30}]
    metas = [{"steps": 100, "cpu_time": 0.5, "rss": 2**21, "sample_time": 0.3}] * 2
    try:
        logger.iteration(counters, curriculum, stats, episodes, {"value_loss": 0.5, tags.LEARNER_RSS: 2**22},
                         update_time=0.1, iteration_time=2.0, steps=200, alive=2, metas=metas,
                         timings={tags.COLLECT_SEC: 1.5}, learner_cpu=0.25)
        logger.driver_times(200, eval_start=0.01, checkpoint=0.0)
        logger.flush()
        last = {tag: values[-1] for tag, values in read_scalars(tmp_path).items()}
        assert last[tags.ENV_STEPS_PER_SEC] == (200, 100.0) and last[tags.EPISODIC_RETURN] == (200, 3.0)
        assert last[tags.EPISODES] == (200, 2.0) and last[tags.WORKERS_RESTARTS] == (200, 1.0)
        assert last[tags.loss_tag("value_loss")] == (200, 0.5) and last[tags.LEARNER_RSS_MB] == (200, 4.0)
        assert last[tags.WORKER_CPU_SEC] == (200, 1.0) and last[tags.COLLECT_SEC] == (200, 1.5)
        assert last[tags.CURRICULUM_LEVEL_MEAN] == (200, curriculum_scalars(curriculum, stats)[
            tags.CURRICULUM_LEVEL_MEAN])
        assert tags.LOGGING_SEC in last and tags.CHECKPOINT_SEC in last
        progress = logger.progress_metrics(counters, level_mean=0.0)
        assert progress["env_steps"] == 200 and progress["episode_return"] == 3.0
        assert math.isnan(progress["eval_return"])
        assert logger.summary()["mean_return"] == 3.0
        assert logger.summary()["eval_climbed"] == "no evaluation (logging.eval_every 0)"
        assert "total_steps: 400" in read_text(tmp_path)[0]
    finally:
        logger.close()


def test_deferred_work_and_evaluations_are_written_where_they_belong(tmp_path):
    cfg, curriculum, stats, logger = parts(tmp_path)
    try:
        finished = {tags.UPDATE_TIME: 0.7, tags.UPDATE_CPU: 0.6, "value_loss": 0.25}
        assert logger.deferred(dict(finished), None) == (0.7, 0.6)  # no update pending: nothing logged
        assert logger.deferred(dict(finished), 200) == (0.7, 0.6)
        level = curriculum.level_for(0)
        means = {"return": 9.0, "success": 1.0}
        result = {"mean": means, "levels": [(level, means)]}
        logger.background_job("evaluation", 200, result, wall=1.5, cpu=1.0)
        logger.background_job("video", 200, None, wall=0.1, cpu=0.1)  # a video that rendered nothing
        logger.flush()
        scalars = read_scalars(tmp_path)
        assert scalars[tags.loss_tag("value_loss")] == [(200, 0.25)]  # float32 in the event file
        assert scalars[tags.EVAL_RETURN] == [(200, 9.0)] and scalars[tags.EVAL_SEC] == [(200, 1.5)]
        assert logger.last_eval == {"return": 9.0, "success": 1.0, "step": 200}
        assert logger.summary()["eval_climbed"].endswith("(evaluation at env step 200: the top in >= half of "
                                                         "its episodes)")
    finally:
        logger.close()
