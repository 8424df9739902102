"""Start-up order of a run's actors (``cluster.runtime.startup.start_actors``) and a worker pool that does
not wait at once.

On one node the workers are created right after the learner, before the driver waits for anything, so all
of them build side by side; on several nodes the learner is placed and built first, then the workers (as
before). Driven in this process (``InlineBackend``: real learner, workers and envs, no Ray), where every
actor call runs when it is made, so the order of the calls is the order of the work.
"""

from __future__ import annotations

import json
import os

import pytest

os.environ.setdefault("OMP_NUM_THREADS", "1")

import torch  # noqa: E402

torch.set_num_threads(1)

from cluster.config.loader import config_from_dict  # noqa: E402
from cluster.runtime.backend import InlineBackend  # noqa: E402
from cluster.runtime.factory import worker_spec  # noqa: E402
from cluster.runtime.pool import WorkerPool  # noqa: E402
from cluster.runtime.prepare import prepare  # noqa: E402
from cluster.runtime.run import Run  # noqa: E402
from cluster.runtime.startup import start_actors, stop_actors  # noqa: E402

SMALL = {"hidden_sizes": [16]}
TRPO = {
    "env": {"id": "Pendulum-v1"},
    "algo": {"name": "trpo", "policy_net": SMALL, "value_net": SMALL, "value_epochs": 1},
    "workers": {"num_workers": 2, "envs_per_worker": 2},
    "train": {"total_steps": 400, "steps_per_iteration": 200},
    "checkpoint": {"every": 0},
}


class RecordingBackend(InlineBackend):
    """The in-process backend, noting which actors start and when the driver waits (``get``)."""

    def __init__(self, nodes: int = 1) -> None:
        super().__init__(cpus=8.0)
        self.nodes = nodes
        self.calls: list[str] = []

    def start_actor(self, cls, *args, **kwargs):
        self.calls.append(cls.__name__)
        return super().start_actor(cls, *args, **kwargs)

    def get(self, ref, timeout=None):
        self.calls.append("get")
        return super().get(ref, timeout=timeout)

    def node_resources(self):
        return [{"CPU": self.cpus / self.nodes}] * self.nodes


def start(tmp_path, backend) -> Run:
    return Run(prepare(config_from_dict(TRPO), tmp_path), backend, progress=False)


def test_on_one_node_the_workers_start_before_the_driver_waits_for_the_learner(tmp_path):
    backend = RecordingBackend(nodes=1)
    run = start(tmp_path, backend)
    try:
        assert backend.calls[:4] == ["Learner", "RolloutWorker", "RolloutWorker", "get"]
        info = json.loads((tmp_path / "workers.json").read_text())
        assert info["learner_pid"] == os.getpid()  # written once the learner's info is in
        assert [w["pid"] for w in info["workers"]] == [os.getpid()] * 2
    finally:
        run.close()


def test_on_several_nodes_the_learner_is_built_before_the_workers_start(tmp_path):
    backend = RecordingBackend(nodes=2)
    run = start(tmp_path, backend)
    try:
        assert backend.calls[:4] == ["Learner", "get", "RolloutWorker", "RolloutWorker"]
        assert json.loads((tmp_path / "workers.json").read_text())["learner_pid"] == os.getpid()
    finally:
        run.close()


def test_a_pool_that_does_not_wait_is_adopted_by_wait_ready_once():
    changes: list[list[int]] = []
    pool = WorkerPool(worker_spec(config_from_dict(TRPO)), 2, 0, 1.0, backend=InlineBackend(),
                      on_change=lambda p: changes.append([s.pid for s in p.slots]), wait=False)
    try:
        assert [s.pid for s in pool.slots] == [-1, -1] and not changes  # not adopted yet
        pool.wait_ready()
        pool.wait_ready()  # the second time does nothing
        assert changes == [[os.getpid()] * 2]
        assert all(s.incarnation for s in pool.slots)
    finally:
        pool.shutdown()


def test_start_actors_returns_the_learner_its_info_and_the_pool(tmp_path):
    backend = RecordingBackend(nodes=1)
    actors = start_actors(prepare(config_from_dict(TRPO), tmp_path), backend, backend.get)
    try:
        assert actors.learner_info["pid"] == os.getpid() and actors.frozen == []
        assert len(actors.pool) == 2 and all(s.pid == os.getpid() for s in actors.pool.slots)
        assert json.loads((tmp_path / "workers.json").read_text())["learner"] == actors.learner_info
    finally:
        stop_actors(backend, actors.learner, actors.pool)


def test_a_start_up_that_fails_stops_the_learner_it_had_started(tmp_path):
    class FailingWorkers(RecordingBackend):
        def start_actor(self, cls, *args, **kwargs):
            if cls.__name__ == "RolloutWorker":
                raise RuntimeError("no room for a worker")
            return super().start_actor(cls, *args, **kwargs)

        def kill(self, actor):
            self.calls.append("kill")
            super().kill(actor)

    backend = FailingWorkers(nodes=2)
    with pytest.raises(RuntimeError, match="no room for a worker"):
        start_actors(prepare(config_from_dict(TRPO), tmp_path), backend, backend.get)
    assert backend.calls == ["Learner", "get", "kill"]
