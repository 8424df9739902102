"""The driver loops, stepped one at a time in this process (``InlineBackend``: real workers, envs and
learner, no Ray), and the setup that comes before them."""

from __future__ import annotations

import os

import pytest

os.environ.setdefault("OMP_NUM_THREADS", "1")

import torch  # noqa: E402

torch.set_num_threads(1)

from cluster.config import registry  # noqa: E402
from cluster.config.loader import config_from_dict  # noqa: E402
from cluster.outputs import tags  # noqa: E402
from cluster.outputs.tb import read_scalars  # noqa: E402
from cluster.runtime.backend import InlineBackend  # noqa: E402
from cluster.runtime.loops import AsyncLoop, SyncLoop, mean_metrics  # noqa: E402
from cluster.runtime.prepare import prepare, set_aside_abandoned  # noqa: E402
from cluster.runtime.run import Run  # noqa: E402

SMALL = {"hidden_sizes": [16]}
TRPO = {
    "env": {"id": "Pendulum-v1"},
    "algo": {"name": "trpo", "policy_net": SMALL, "value_net": SMALL, "value_epochs": 1},
    "workers": {"num_workers": 2, "envs_per_worker": 2},
    "train": {"total_steps": 400, "steps_per_iteration": 200},
    "checkpoint": {"every": 0},
}
DDPG = {
    "env": {"id": "Pendulum-v1"},
    "algo": {"name": "ddpg", "actor_net": SMALL, "critic_net": SMALL, "batch_size": 16,
             "learning_starts": 32},
    "exploration": {"kind": "gaussian", "gaussian": {"sigma": 0.2}},
    "workers": {"num_workers": 2, "envs_per_worker": 1},
    "train": {"total_steps": 200, "steps_per_iteration": 80, "chunk_steps": 20},
    "checkpoint": {"every": 0},
}


def start(raw: dict, run_dir, resume=None) -> Run:
    return Run(prepare(config_from_dict(raw), run_dir, resume), InlineBackend(), progress=False)


def test_the_registry_names_the_loop_of_each_algorithm():
    assert registry.entry("trpo").loop_class is SyncLoop and registry.entry("ddpg").loop_class is AsyncLoop
    assert registry.entry("ppo").loop_class is SyncLoop
    for e in registry.ALGORITHMS.values():
        e.check()  # each loop suits its algorithm (on-policy or not)
    with pytest.raises(ValueError, match="algo.name: 'sac' is not one of 'trpo', 'ddpg', 'ppo'"):
        registry.entry("sac")


def test_sync_loop_step_is_one_iteration_of_one_batch_per_worker(tmp_path):
    run = start(TRPO, tmp_path)
    try:
        loop = SyncLoop(run)
        assert loop.steps_per_env == 50 and not loop.done()
        loop.step()
        assert (run.counters.iteration, run.counters.total_steps, run.counters.updates) == (1, 200, 1)
        assert run.learner_get(run.learner.get_weights.remote())[0] == 1  # one update: weights version 1
        loop.step()
        assert loop.done() and run.counters.total_steps == 400
        loop.finish()  # the last update's deferred value fit is logged at its step
        run.logger.flush()
        scalars = read_scalars(tmp_path)
        assert [s for s, _ in scalars[tags.loss_tag("value_loss")]] == [200, 400]
        assert [s for s, _ in scalars[tags.ENV_STEPS_PER_SEC]] == [200, 400]
    finally:
        run.close()


def test_async_loop_steps_chunk_by_chunk_and_ends_at_the_total(tmp_path):
    run = start(DDPG, tmp_path)
    try:
        loop = AsyncLoop(run)
        assert len(loop.in_flight) == 2  # every worker has one chunk in flight from the start
        loop.step()
        assert run.counters.total_steps == 20 and run.counters.iteration == 0
        steps = 1
        while not loop.done():
            loop.step()
            steps += 1
        loop.finish()
        # 200 steps in chunks of 20 steps x 1 env: exactly 10 accepted chunks; iterations end every 80 steps
        assert steps == 10 and run.counters.total_steps == 200 and run.counters.updates == 10
        assert run.counters.iteration == 3  # at 80, 160 and the last chunk
        state = run.learner_get(run.learner.state_dict.remote())
        assert state["algo"]["counters"]["env_steps"] == 200
    finally:
        run.close()


def test_a_resumed_run_continues_the_counters_and_the_learner(tmp_path):
    run = start(TRPO, tmp_path)
    try:
        SyncLoop(run).step()
        ckpt = run.checkpoint()
    finally:
        run.close()
    resumed = start(TRPO, tmp_path, resume=ckpt)
    try:
        assert resumed.counters.total_steps == 200 and resumed.counters.resumes == 1
        assert resumed.learner_get(resumed.learner.get_weights.remote())[0] == 1
        # env seeds of a resume come from a named stream, not the first start's seed
        assert resumed.setup.worker_spec.base_seed != run.setup.worker_spec.base_seed
        loop = SyncLoop(resumed)
        loop.step()
        assert loop.done() and resumed.counters.iteration == 2
    finally:
        resumed.close()


def test_prepare_checks_every_level_writes_nothing_and_its_setup_follows_a_copy_and_a_smaller_cluster(
        tmp_path):
    import shutil

    from cluster.errors import ConfigError

    climb = {"env": {"id": "climb/AntSlope-v0", "max_episode_steps": 50}, "algo": TRPO["algo"],
             "workers": {"num_workers": 2, "envs_per_worker": 2}, "train": TRPO["train"],
             "curriculum": {"kind": "threshold",
                            "threshold": {"levels": [{"slope_deg": 9}, {"slope_deg": 95}]}}}
    with pytest.raises(ConfigError, match=r"rejected the level \{'slope_deg': 95\}"):
        prepare(config_from_dict(climb), tmp_path / "bad")
    assert not (tmp_path / "bad").exists()  # the check comes before anything is written

    run_dir = tmp_path / "run"
    run_dir.mkdir()
    run = start({**TRPO, "checkpoint": {"every": 1}}, run_dir)
    try:
        loop = SyncLoop(run)
        loop.step()
        loop.step()
    finally:
        run.close()
    first, second = (run_dir / "checkpoints" / f"ckpt_00000{i}.pt" for i in (1, 2))
    assert first.is_file() and second.is_file()
    cfg = config_from_dict(TRPO)
    setup = prepare(cfg, run_dir, first)
    assert second.is_file() and setup.last_checkpoint == first  # preparing a branch moves nothing ...
    copy = tmp_path / "copy"
    shutil.copytree(run_dir, copy)
    moved = setup.moved_to(copy)
    assert moved.run_dir == copy and moved.last_checkpoint == copy / "checkpoints" / first.name
    set_aside_abandoned(moved)  # ... starting it sets the copy's newer checkpoint aside, not the run's
    assert not (copy / "checkpoints" / second.name).exists() and second.is_file()
    # a resume onto a cluster that holds one of the two workers (batch 200 over 2 envs)
    assert setup.fitted_to([{"CPU": 8.0}]) is setup
    small = setup.fitted_to([{"CPU": 1.0}])
    assert small.cfg.workers.num_workers == 1 and small.worker_spec.base_seed == setup.worker_spec.base_seed


def test_mean_metrics_skips_non_finite_values():
    assert mean_metrics([{"a": 1.0, "b": float("nan")}, {"a": 3.0, "b": 2.0}]) == {"a": 2.0, "b": 2.0}


PERF_EVERY_ITERATION = (tags.COLLECT_SEC, tags.SAMPLE_SEC, tags.LEARNER_STEP_SEC, tags.VALUE_FIT_SEC,
                        tags.LOGGING_SEC, tags.CHECKPOINT_SEC, tags.EVAL_START_SEC, tags.WORKER_CPU_SEC,
                        tags.LEARNER_CPU_SEC, tags.LEARNER_CPU_SHARE, tags.DRIVER_RSS_MB, tags.WORKER_RSS_MB,
                        tags.LEARNER_RSS_MB, tags.HOST_LOAD, tags.HOST_BUSY, tags.HOST_STEAL)


def test_every_iteration_records_what_explains_its_speed(tmp_path):
    raw = {**TRPO, "checkpoint": {"every": 2}, "logging": {"eval_every": 1, "eval_episodes": 1}}
    run = start(raw, tmp_path)
    try:
        loop = SyncLoop(run)
        while not loop.done():
            loop.step()
        loop.finish()
        run.poll_background(wait=True)
        run.logger.flush()
        scalars = read_scalars(tmp_path)
        for tag in PERF_EVERY_ITERATION:
            assert [s for s, _ in scalars[tag]] == [200, 400], tag
        last = {tag: scalars[tag][-1][1] for tag in PERF_EVERY_ITERATION}
        assert 0 < last[tags.LEARNER_CPU_SHARE] < 1 and last[tags.WORKER_CPU_SEC] > 0
        assert 0 <= last[tags.HOST_STEAL] <= last[tags.HOST_BUSY] <= 1
        assert last[tags.DRIVER_RSS_MB] > 50 and last[tags.LEARNER_RSS_MB] > 50  # torch is in both
        assert last[tags.COLLECT_SEC] >= last[tags.SAMPLE_SEC] > 0
        assert scalars[tags.CHECKPOINT_SEC][-1][1] > 0 == scalars[tags.CHECKPOINT_SEC][0][1]  # due at 2 only
        # each evaluation job's own seconds, at the step it started; its CPU counted in the run's share
        assert [s for s, _ in scalars[tags.EVAL_SEC]] == [200, 400]
        assert all(v > 0 for _, v in scalars[tags.EVAL_CPU_SEC])
        assert [s for s, _ in scalars[tags.EVAL_CPU_SHARE]] == [200, 400]
        assert all(0 < v < 1 for _, v in scalars[tags.EVAL_CPU_SHARE])
    finally:
        run.close()


def test_the_async_loop_records_cpu_memory_and_host(tmp_path):
    run = start(DDPG, tmp_path)
    try:
        loop = AsyncLoop(run)
        while not loop.done():
            loop.step()
        loop.finish()
        run.logger.flush()
        scalars = read_scalars(tmp_path)
        for tag in (tags.WORKER_CPU_SEC, tags.LEARNER_CPU_SEC, tags.LEARNER_CPU_SHARE, tags.WORKER_RSS_MB,
                    tags.LEARNER_RSS_MB, tags.HOST_BUSY):
            assert len(scalars[tag]) == 3, tag
        assert tags.loss_tag("rss") not in scalars and "learner/rss" not in scalars
    finally:
        run.close()


def test_ppo_runs_the_sync_loop_and_starts_from_a_trpo_run(tmp_path):
    for name in ("trpo", "ppo"):
        (tmp_path / name).mkdir()
    source = start(TRPO, tmp_path / "trpo")
    try:
        SyncLoop(source).step()
        ckpt = source.checkpoint()
    finally:
        source.close()
    raw = {**TRPO, "algo": {"name": "ppo", "policy_net": SMALL, "value_net": SMALL, "n_epochs": 2,
                            "minibatch_size": 50},
           "transfer": {"checkpoint": str(ckpt), "freeze": ["pi.net.trunk"]}}
    run = start(raw, tmp_path / "ppo")
    try:
        assert run.frozen and all(name.startswith("pi.net.trunk") for name in run.frozen)
        loop = SyncLoop(run)
        while not loop.done():
            loop.step()
        loop.finish()
        run.logger.flush()
        scalars = read_scalars(tmp_path / "ppo")
        assert [s for s, _ in scalars[tags.loss_tag("clip_fraction")]] == [200, 400]
        assert [v for _, v in scalars[tags.loss_tag("gradient_steps")]] == [8.0, 8.0]  # 2 epochs x 4 x 50
        assert 0 < scalars[tags.LEARNER_CPU_SHARE][-1][1] < 1
    finally:
        run.close()


def test_tensorboard_has_the_config_at_every_start_and_an_hparams_row(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from cluster.outputs.tb import read_text

    raw = {**TRPO, "name": "hp", "algo": {**TRPO["algo"], "max_kl": 0.02}, "checkpoint": {"every": 1}}
    run = start(raw, tmp_path)
    try:
        SyncLoop(run).step()
        ckpt = run.checkpoint()
    finally:
        run.close()
    resumed = start({**raw, "train": {**raw["train"], "total_steps": 600}}, tmp_path, resume=ckpt)
    resumed.close()
    texts = read_text(tmp_path)
    assert len(texts) == 2 and "total_steps: 600" in texts[-1] and "total_steps: 400" in texts[0]
    acc = EventAccumulator(str(tmp_path))
    acc.Reload()
    plugin = acc.PluginTagToContent("hparams")
    session = next(v for k, v in plugin.items() if "session_start" in k)
    assert b"max_kl" in session and b"Pendulum-v1" in session and b"train.seed" in session
    experiment = next(v for k, v in plugin.items() if k.endswith("experiment"))
    assert tags.EVAL_MAX_LEVEL_CLIMBED.encode() in experiment


def test_a_finished_run_evaluates_its_final_weights_and_says_what_it_climbed(tmp_path):
    from cluster.runtime.driver import run_loop

    raw = {**TRPO, "logging": {"eval_every": 3, "eval_episodes": 1}}  # 2 iterations: no periodic eval
    run = start(raw, tmp_path)
    try:
        assert run.summary(False)["eval_climbed"] == "no evaluation yet (logging.eval_every 3)"
        assert run_loop(run) is False
        text = run.summary(False)["eval_climbed"]
        assert text.endswith("(evaluation at env step 400: the top in >= half of its episodes)"), text
    finally:
        run.close()
    assert [s for s, _ in read_scalars(tmp_path)[tags.EVAL_RETURN]] == [400]  # closed: the events are on disk


def test_a_checkpoint_is_written_once_checkpoint_every_minutes_have_passed(tmp_path):
    from cluster.outputs.checkpoint import list_checkpoints

    raw = {**TRPO, "train": {"total_steps": 600, "steps_per_iteration": 200},
           "checkpoint": {"every": 0, "every_minutes": 1.0}}
    (tmp_path / "timed").mkdir()
    (tmp_path / "off").mkdir()
    run = start(raw, tmp_path / "timed")
    try:
        loop = SyncLoop(run)
        loop.step()
        run.after_iteration()
        assert list_checkpoints(tmp_path / "timed") == []  # the first iteration ended within a minute
        run.checkpoints.saved_at -= 61.0  # as if the iteration had taken a minute longer
        loop.step()
        run.after_iteration()
        assert [p.name for p in list_checkpoints(tmp_path / "timed")] == ["ckpt_000002.pt"]
        loop.step()
        run.after_iteration()  # within a minute of that checkpoint: none
        assert len(list_checkpoints(tmp_path / "timed")) == 1
    finally:
        run.close()
    off = start({**raw, "checkpoint": {"every": 0, "every_minutes": 0}}, tmp_path / "off")
    try:
        off.checkpoints.saved_at -= 3600.0
        SyncLoop(off).step()
        off.after_iteration()
        assert list_checkpoints(tmp_path / "off") == []
    finally:
        off.close()
