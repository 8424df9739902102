"""Placement over several Ray nodes, and the loss of a node, on real Ray nodes of this one machine.

The fast tests check the placement rules without Ray (how many workers the nodes hold, the options, what
``workers.json`` records). The slow ones start a Ray cluster of several nodes in this machine
(``ray.cluster_utils.Cluster``: each node its own raylet and object store, with logical CPUs and GPUs)
and train the default experiment shrunk to a few thousand env steps:

* the two rollout workers go to the two nodes (``workers.placement: spread``) and the run finishes;
* the second node is removed mid-run (its processes killed, as in a crash): its worker comes back on the
  head node and the run ends with the same step count, iterations, updates and curriculum state as the
  undisturbed run of the same seed (the restarted worker draws fresh random streams, so its episodes, the
  returns and the weights differ);
* a worker whose restart no node has room for is left out after ``workers.recovery_timeout_s`` (the run
  goes on with the other) and comes back when a node with room joins;
* the learner goes to the driver's node although another node is idler (Ray's default would pick that one);
* a batch accepted from a worker on another node reaches the learner although that node is lost right
  after (``Learner.prefetch``), while one that was not handed over is reported as lost;
* the node holding the learner (there because it alone has the GPU that ``train.device: cuda`` asks
  for) is removed: the run stops with the message naming its last checkpoint and the resume command,
  and the resumed run finishes on the remaining node.

Batches are above Ray's 100 KiB inline limit (384 steps x 33 observations), so they live in the object
store of their worker's node, as in a real run.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("OMP_NUM_THREADS", "1")

import torch  # noqa: E402

torch.set_num_threads(1)

from cluster.config.loader import config_from_dict, load_config  # noqa: E402
from cluster.errors import ConfigError, WorkersLostError  # noqa: E402
from cluster.outputs import tags  # noqa: E402
from cluster.outputs.checkpoint import checkpoint_path, list_checkpoints, load_checkpoint  # noqa: E402
from cluster.outputs.tb import read_scalars  # noqa: E402
from cluster.runtime.backend import InlineBackend, RayBackend  # noqa: E402
from cluster.runtime.driver import RAY_MESSAGES_FILE, LearnerDiedError, train  # noqa: E402
from cluster.runtime.placement import check_nodes_hold_workers, workers_that_fit  # noqa: E402
from cluster.runtime.prepare import prepare  # noqa: E402
from cluster.runtime.run import Run  # noqa: E402
from tests.cluster.test_faults import TrainThread, wait_for, workers_file  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
#: env steps per iteration and in all; 384 steps per worker and iteration: 128 KiB batches
ITERATION, TOTAL = 768, 4 * 768


def tiny_climb(*extra: str):
    """configs/ant_slope_threshold_trpo.yaml (TRPO, AntSlope) shrunk; the curriculum is a schedule (levels
    by env step), so its state depends on the step count alone."""
    return load_config(REPO / "configs/ant_slope_threshold_trpo.yaml", [
        f"train.total_steps={TOTAL}", f"train.steps_per_iteration={ITERATION}",
        "workers.num_workers=2", "workers.envs_per_worker=1", "workers.cpus_per_worker=1",
        "env.max_episode_steps=50", "logging.eval_every=0", "logging.video_every=0",
        "algo.policy_net.hidden_sizes=[8]", "algo.value_net.hidden_sizes=[8]", "algo.value_epochs=1",
        "checkpoint.every=1", "checkpoint.keep=10",
        "curriculum.kind=schedule", f"curriculum.schedule.steps=[0, {TOTAL // 2}]",
        "curriculum.schedule.levels=[{slope_deg: 0.0, start_x: 2.0}, {slope_deg: 10.0, start_x: 2.0}]",
        *extra,
    ])


# -- without Ray ----------------------------------------------------------------------------------------


def test_workers_that_fit_counts_what_each_node_holds():
    two_nodes = [{"CPU": 3.0, "rollout": 2.0}, {"CPU": 3.0}]
    assert workers_that_fit(two_nodes, {"CPU": 1.0}) == 6
    assert workers_that_fit(two_nodes, {"CPU": 2.0}) == 2  # 6 CPUs in all, but one worker per node
    assert workers_that_fit(two_nodes, {"CPU": 1.0, "rollout": 1.0}) == 2
    assert workers_that_fit(two_nodes, {"CPU": 0.5}) == 12
    assert workers_that_fit([{"CPU": 0.3 * 10}], {"CPU": 0.3}) == 10  # float sums do not lose one
    assert workers_that_fit([], {"CPU": 1.0}) == 0


def test_a_worker_that_fits_no_node_is_refused_with_what_the_nodes_have():
    check_nodes_hold_workers([{"CPU": 3.0}, {"CPU": 3.0}], 2, {"CPU": 2.0})
    with pytest.raises(ValueError, match=r"3 workers that each need \{CPU: 2\}.* hold only 2 of them "
                                         r"\(per node: CPU: 3; CPU: 3\)"):
        check_nodes_hold_workers([{"CPU": 3.0}, {"CPU": 3.0}], 3, {"CPU": 2.0})
    with pytest.raises(ValueError, match=r"hold only 0 of them \(per node: CPU: 8, rollout: 0\)"):
        check_nodes_hold_workers([{"CPU": 8.0}], 1, {"CPU": 1.0, "rollout": 1.0})


def test_placement_and_resources_options_are_checked():
    cfg = tiny_climb("workers.placement=default", "workers.resources={rollout: 1}")
    assert cfg.workers.placement == "default" and cfg.workers.resources == {"rollout": 1.0}
    assert tiny_climb().workers.placement == "spread" and tiny_climb().workers.resources == {}
    with pytest.raises(ConfigError, match="workers.placement: 'pack' is not one of 'spread', 'default'"):
        config_from_dict({"workers": {"placement": "pack"}})
    with pytest.raises(ConfigError, match="workers.resources: 'GPU' is not a custom resource name"):
        config_from_dict({"workers": {"resources": {"GPU": 1}}})
    with pytest.raises(ConfigError, match=r"workers.resources.rollout: 0.0 is outside \(0, inf\)"):
        config_from_dict({"workers": {"resources": {"rollout": 0}}})


def test_a_run_whose_custom_resource_no_node_has_starts_no_actor(tmp_path, monkeypatch):
    started = []
    backend = InlineBackend(cpus=8)
    monkeypatch.setattr(backend, "start_actor", lambda *a, **k: started.append(a) or None)
    with pytest.raises(ValueError, match=r"2 workers that each need \{CPU: 1, rollout: 1\}"):
        Run(prepare(tiny_climb("workers.resources={rollout: 1}"), tmp_path), backend, progress=False)
    assert started == []


def test_workers_file_names_the_node_and_host_of_every_actor(tmp_path):
    run = Run(prepare(tiny_climb(), tmp_path), InlineBackend(), progress=False)
    try:
        info = workers_file(tmp_path)
        host = os.uname().nodename
        assert info["learner"] == {"pid": os.getpid(), "device": "cpu", "hostname": host, "node_id": None}
        assert info["learner_pid"] == os.getpid() and "driver_node_id" in info
        assert [(w["index"], w["hostname"], w["node_id"]) for w in info["workers"]] == [(0, host, None),
                                                                                       (1, host, None)]
    finally:
        run.close()


def test_the_pool_hands_over_accepted_batches_only(tmp_path):
    run = Run(prepare(tiny_climb("workers.num_workers=1"), tmp_path), InlineBackend(), progress=False)
    kept = []
    run.pool._keep_batch = lambda ref, node: kept.append((ref, node))
    try:
        batch_ref, meta_ref = run.pool.submit(0, 8)
        assert run.pool.fetch_meta(0, meta_ref, expect_version=0) is None  # no weights yet: dropped
        assert kept == []
        version_ref, weights_ref = run.weights()
        run.pool.set_weights(weights_ref, run.learner_get(version_ref))
        batch_ref, meta_ref = run.pool.submit(0, 8)
        assert run.pool.fetch_meta(0, meta_ref, expect_version=0) is not None
        assert kept == [(batch_ref, None)] and run.pool._batches == {}
    finally:
        run.close()


# -- several Ray nodes ----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def cluster():
    """A head node (the driver's; 4 logical CPUs) that the tests add worker nodes to."""
    import ray
    from ray.cluster_utils import Cluster

    c = Cluster(initialize_head=True, head_node_args={"num_cpus": 4, "include_dashboard": False})
    try:
        ray.init(address=c.address, log_to_driver=False)
        c.head_id = ray.get_runtime_context().get_node_id()
        yield c
    finally:
        ray.shutdown()
        c.shutdown()


@pytest.fixture
def second_node(cluster):
    """A worker node with 2 logical CPUs, removed after the test unless the test removed it."""
    node = cluster.add_node(num_cpus=2)
    yield node
    if node in cluster.worker_nodes:
        cluster.remove_node(node)


def nodes_of(info: dict) -> list[str]:
    return [w["node_id"] for w in info["workers"]]


#: what a lost node may change: the restarted worker's fresh random streams change the episodes
RANDOM_COUNTERS = ("wall_time", "episodes", "unstable_resets", "worker_restarts")


def counted(counters: dict) -> dict:
    """The counters that a lost node must not change."""
    return {k: v for k, v in counters.items() if k not in RANDOM_COUNTERS}


@pytest.fixture(scope="module")
def undisturbed(cluster, tmp_path_factory):
    """The run on two nodes, untouched: (summary, workers.json, final checkpoint state, run folder)."""
    node = cluster.add_node(num_cpus=2)
    try:
        run_dir = tmp_path_factory.mktemp("undisturbed")
        result = train(tiny_climb(), run_dir, progress=False)
        return result, workers_file(run_dir), load_checkpoint(run_dir), run_dir
    finally:
        cluster.remove_node(node)


@pytest.mark.slow
@pytest.mark.timeout(180)
def test_the_workers_go_to_both_nodes_and_the_run_finishes(cluster, undisturbed):
    result, info, state, _ = undisturbed
    assert result["total_steps"] == TOTAL and result["iterations"] == 4 and result["worker_restarts"] == 0
    assert len(set(nodes_of(info))) == 2 and cluster.head_id in nodes_of(info)  # one worker per node
    assert info["learner"]["node_id"] == cluster.head_id == info["driver_node_id"]
    assert state["learner"]["algo"]["iterations"] == 4


@pytest.mark.slow
@pytest.mark.timeout(180)
def test_a_lost_node_s_worker_comes_back_on_the_other_and_nothing_is_lost(cluster, second_node, undisturbed,
                                                                         tmp_path):
    run_dir = tmp_path / "run"
    thread = TrainThread(tiny_climb(), run_dir)
    thread.start()
    wait_for(lambda: checkpoint_path(run_dir, 1).exists() or not thread.is_alive(), what="first checkpoint")
    assert thread.is_alive(), f"run ended before the node was removed: {thread.error or thread.result}"
    before = workers_file(run_dir)
    lost = [w["index"] for w in before["workers"] if w["node_id"] == second_node.node_id]
    assert len(lost) == 1 and before["learner"]["node_id"] == cluster.head_id
    cluster.remove_node(second_node, allow_graceful=False)  # its raylet and workers killed at once
    thread.join(timeout=150)
    assert thread.error is None, repr(thread.error)
    ref_result, _, ref_state, ref_dir = undisturbed
    for key in ("total_steps", "iterations", "updates", "resumes", "interrupted"):
        assert thread.result[key] == ref_result[key], key
    assert thread.result["worker_restarts"] == 1
    after = workers_file(run_dir)
    assert nodes_of(after) == [cluster.head_id, cluster.head_id] and after["restarts"] == 1
    assert after["workers"][lost[0]]["pid"] != before["workers"][lost[0]]["pid"]
    state = load_checkpoint(run_dir)
    assert state["learner"]["algo"]["iterations"] == 4  # one update per iteration, none lost or doubled
    assert state["curriculum"] == ref_state["curriculum"]
    assert counted(state["counters"]) == counted(ref_state["counters"])
    level = tags.CURRICULUM_LEVEL_MEAN
    assert read_scalars(run_dir)[level] == read_scalars(ref_dir)[level]
    assert read_scalars(run_dir)[tags.WORKERS_RESTARTS][-1] == (TOTAL, 1.0)


@pytest.mark.slow
@pytest.mark.timeout(240)
def test_a_worker_no_node_has_room_for_is_left_out_until_a_node_joins(cluster, tmp_path, caplog, capsys):
    """Shrink, then grow: each worker needs a `far` resource, one per node. The node of one is lost and no
    node has room for its restart: after workers.recovery_timeout_s the run goes on with the other (half
    the envs per iteration), then a new node joins, the worker comes back on it and the run ends at its
    total, nothing lost."""
    import logging

    import ray

    nodes = [cluster.add_node(num_cpus=1, resources={"far": 1}) for _ in range(2)]
    joined = []
    cfg = tiny_climb("workers.resources={far: 1}", "workers.recovery_timeout_s=2")

    def on_iteration(run):
        if run.counters.iteration == 1:  # lose the node of one worker; none has room for its restart
            lost = next(n for n in nodes if n.node_id == run.pool.slots[1].node_id)
            cluster.remove_node(lost, allow_graceful=False)
            nodes.remove(lost)
        elif not run.pool.is_active(1) and not joined:  # grow: a node with room joins
            joined.append(cluster.add_node(num_cpus=1, resources={"far": 1}))
            wait_for(lambda: _answers(ray, run.pool.slots[1].actor), what="the worker's restart")

    try:
        with caplog.at_level(logging.WARNING, logger="cluster.runtime.pool"):
            result = train(cfg, tmp_path, progress=False, on_iteration=on_iteration)
    finally:
        for node in nodes + joined:
            cluster.remove_node(node)
    alive = [v for _, v in read_scalars(tmp_path)[tags.WORKERS_ALIVE]]
    assert alive[0] == 2 and 1 in alive and alive[-1] == 2, alive
    assert TOTAL <= result["total_steps"] < TOTAL + ITERATION and result["worker_restarts"] == 1
    assert result["iterations"] == len(alive) > 4
    assert "rollout worker 1 did not come back within 2 s" in caplog.text
    assert "the run goes on with 1 of 2 workers (1 of 2 envs" in caplog.text
    assert "rollout worker 1 is back" in caplog.text
    info = workers_file(tmp_path)
    assert info["workers"][1]["node_id"] == joined[0].node_id and not info["workers"][1]["away"]
    # what Ray says of the lost node: whole in the run folder, one line each on the terminal
    kept = (tmp_path / RAY_MESSAGES_FILE).read_text()
    assert "Raylet is terminated" in kept or "marked dead" in kept
    shown = capsys.readouterr().out
    assert "[state-dump]" not in shown and f"lines: {tmp_path / RAY_MESSAGES_FILE}]" in shown
    assert load_checkpoint(tmp_path)["counters"]["total_steps"] == result["total_steps"]


def _answers(ray, actor) -> bool:
    try:
        ray.get(actor.info.remote(), timeout=5)
        return True
    except (ray.exceptions.ActorUnavailableError, ray.exceptions.GetTimeoutError):
        return False


@pytest.mark.slow
@pytest.mark.timeout(150)
def test_a_batch_handed_to_the_learner_outlives_its_worker_s_node(cluster, tmp_path):
    node = cluster.add_node(num_cpus=1, resources={"far": 1})  # the only node the worker fits
    run = Run(prepare(tiny_climb("workers.num_workers=1", "workers.resources={far: 1}"), tmp_path),
              RayBackend(), progress=False)
    try:
        assert run.pool.slots[0].node_id == node.node_id != run.learner_info["node_id"]
        version_ref, weights_ref = run.weights()
        run.pool.set_weights(weights_ref, run.learner_get(version_ref))
        kept_ref, meta_ref = run.pool.submit(0, 384)
        assert run.pool.fetch_meta(0, meta_ref, expect_version=0) is not None  # accepted: sent to the learner
        other_ref, meta_ref = run.pool.submit(0, 384)
        run.backend.get(meta_ref)  # finished, but not through the pool: nothing handed over
        run.learner_get(run.learner.get_pid.remote())  # calls run in order: the prefetch has run
        cluster.remove_node(node, allow_graceful=False)
        metrics = run.learner_get(run.learner.update.remote(kept_ref))
        assert metrics[tags.UPDATE_TIME] > 0
        with pytest.raises(WorkersLostError, match="lost with its node .* Resume with: climb train CONFIG"):
            run.learner_get(run.learner.update.remote(other_ref))
    finally:
        run.close()
        if node in cluster.worker_nodes:
            cluster.remove_node(node)


@pytest.mark.slow
@pytest.mark.timeout(150)
def test_the_learner_goes_to_the_driver_s_node_though_another_is_idler(cluster, tmp_path):
    """The driver's node busy (3 of its 4 CPUs held), another idle: Ray's default would put the learner on
    the idle one, whose loss would then take the learner along; it goes to the driver's node."""
    import ray
    from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

    node = cluster.add_node(num_cpus=4)
    busy = ray.remote(num_cpus=3)(_Idle).options(
        scheduling_strategy=NodeAffinitySchedulingStrategy(cluster.head_id, soft=False)).remote()
    try:
        ray.get(busy.ping.remote())
        run = Run(prepare(tiny_climb(), tmp_path), RayBackend(), progress=False)
        try:
            assert run.learner_info["node_id"] == cluster.head_id
            assert [s.node_id for s in run.pool.slots] == [node.node_id, node.node_id]
        finally:
            run.close()
    finally:
        ray.kill(busy)
        cluster.remove_node(node)


class _Idle:
    def ping(self) -> int:
        return 1


@pytest.mark.slow
@pytest.mark.timeout(240)
def test_losing_the_learner_s_node_stops_with_the_checkpoint_and_resumes(cluster, tmp_path):
    gpu_node = cluster.add_node(num_cpus=2, num_gpus=1)  # a logical GPU: the learner goes there
    run_dir = tmp_path / "run"
    cfg = tiny_climb("train.device=cuda")
    try:
        thread = TrainThread(cfg, run_dir)
        thread.start()
        wait_for(lambda: checkpoint_path(run_dir, 2).exists() or not thread.is_alive(), what="checkpoint 2")
        assert thread.is_alive(), f"run ended before the node was removed: {thread.error or thread.result}"
        assert workers_file(run_dir)["learner"]["node_id"] == gpu_node.node_id
        cluster.remove_node(gpu_node, allow_graceful=False)
        thread.join(timeout=150)
    finally:
        if gpu_node in cluster.worker_nodes:
            cluster.remove_node(gpu_node)
    assert isinstance(thread.error, LearnerDiedError), repr(thread.error)
    last = list_checkpoints(run_dir)[-1]
    assert f"Last checkpoint: {last}" in str(thread.error) and f"--resume {run_dir}" in str(thread.error)
    assert 2 * ITERATION <= load_checkpoint(last)["counters"]["total_steps"] < TOTAL
    # no GPU left: the resumed learner runs on the CPU of the head node (with a warning)
    result = train(cfg, run_dir, resume=run_dir, progress=False)
    assert result["total_steps"] == TOTAL and result["resumes"] == 1 and result["learner_device"] == "cpu"
    assert workers_file(run_dir)["learner"]["node_id"] == cluster.head_id
    assert load_checkpoint(run_dir)["learner"]["algo"]["iterations"] == 4

