"""A run resumed onto a smaller Ray cluster continues with the workers the cluster holds (a real Ray each
time: two CPUs for the first part, one for the resume), says so, and keeps its steps and batch size."""

from __future__ import annotations

import json
import logging

import pytest
import ray

from cluster.config.loader import config_from_dict
from cluster.outputs.checkpoint import load_checkpoint
from cluster.runtime.driver import train
from cluster.runtime.placement import workers_for_resume

RAW = {
    "env": {"id": "Pendulum-v1"},
    "algo": {"name": "trpo", "policy_net": {"hidden_sizes": [8]}, "value_net": {"hidden_sizes": [8]},
             "value_epochs": 1},
    "workers": {"num_workers": 2, "envs_per_worker": 2, "cpus_per_worker": 1.0},
    "train": {"total_steps": 512, "steps_per_iteration": 256},
    "checkpoint": {"every": 1},
}


def test_workers_for_resume_keeps_what_fits_and_splits_the_batch_evenly():
    workers = {"num_workers": 4, "envs_per_worker": 3, "cpus_per_worker": 1.0}
    train_ = {"total_steps": 4800, "steps_per_iteration": 2400}
    cfg = config_from_dict({**RAW, "workers": workers, "train": train_})
    assert workers_for_resume(cfg, [{"CPU": 8.0}]) is cfg
    # 3 workers fit, but 9 envs do not split 2400 steps: 2
    assert workers_for_resume(cfg, [{"CPU": 3.0}]).workers.num_workers == 2
    assert workers_for_resume(cfg, [{"CPU": 2.0}, {"CPU": 0.5}]).workers.num_workers == 2
    assert workers_for_resume(cfg, [{"CPU": 0.5}]) is cfg  # none fits: the run's own check refuses it


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_a_resume_on_a_smaller_cluster_goes_on_with_the_workers_it_holds(tmp_path, caplog):
    run_dir = tmp_path / "run"
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        first = train(config_from_dict(RAW), run_dir, progress=False)
    finally:
        ray.shutdown()
    assert first["total_steps"] == 512
    assert len(json.loads((run_dir / "workers.json").read_text())["workers"]) == 2

    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    try:
        with caplog.at_level(logging.WARNING, logger="cluster.runtime.placement"):
            cfg = config_from_dict({**RAW, "train": {"total_steps": 1024, "steps_per_iteration": 256}})
            second = train(cfg, run_dir, resume=run_dir, progress=False)
    finally:
        ray.shutdown()
    assert second["total_steps"] == 1024 and second["iterations"] == 4
    assert "holds 1 of the run's 2 rollout workers; continuing with 1 (2 envs; the batch stays 256 steps)" \
        in caplog.text
    assert len(json.loads((run_dir / "workers.json").read_text())["workers"]) == 1
    state = load_checkpoint(run_dir)
    assert state["counters"]["total_steps"] == 1024 and state["config"]["workers"]["num_workers"] == 1
