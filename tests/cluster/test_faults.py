"""Fault tolerance on real Ray processes and real MuJoCo physics.

* a rollout worker's process is SIGKILLed by pid during a run (TRPO and DDPG loops): Ray restarts it, the
  driver re-sends the current weights and levels, the run ends with exactly the configured step count and
  the restart shows up in TensorBoard;
* an environment whose physics becomes non-finite is reset and counted, and the run goes on;
* the learner's process is killed: the run stops with a message naming the last checkpoint, which resumes;
* Ctrl-C (SIGINT to the process group, as a terminal sends it) on ``climb train`` writes a checkpoint and
  exits cleanly (code 130, "interrupted"); the run then resumes from that checkpoint.

The training runs in a background thread (or a subprocess) while the test thread plays the operator who
reads ``run_dir/workers.json`` and kills a pid.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml

os.environ.setdefault("OMP_NUM_THREADS", "1")

import torch  # noqa: E402

torch.set_num_threads(1)

from cluster.config.loader import config_from_dict  # noqa: E402
from cluster.outputs import tags  # noqa: E402
from cluster.outputs.checkpoint import checkpoint_path, list_checkpoints, load_checkpoint  # noqa: E402
from cluster.outputs.tb import read_scalars  # noqa: E402
from cluster.runtime.driver import LearnerDiedError, train  # noqa: E402

REPO = Path(__file__).resolve().parents[2]

#: ``python -m cluster.commands.cli`` with Python's Ctrl-C handler installed explicitly: a test suite
#: started in the background (``cmd &``, CI runners) inherits an *ignored* SIGINT, which Python would
#: otherwise keep.
CLI_WITH_SIGINT = (
    "import runpy, signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
    "sys.argv = ['climb', *sys.argv[1:]]; runpy.run_module('cluster.commands.cli', run_name='__main__')"
)


@pytest.fixture(scope="module")
def ray_session():
    import ray

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


def hopper_trpo(num_workers: int, total: int, spi: int, **train_extra) -> dict:
    return {
        "name": "faults",
        "env": {"id": "Hopper-v5", "max_episode_steps": 100},
        "algo": {"name": "trpo", "policy_net": {"hidden_sizes": [16]}, "value_net": {"hidden_sizes": [16]},
                 "value_epochs": 1},
        "workers": {"num_workers": num_workers, "envs_per_worker": 1, "cpus_per_worker": 0.5,
                    "max_restarts": 2},
        "train": {"total_steps": total, "steps_per_iteration": spi, "seed": 0, **train_extra},
        "checkpoint": {"every": 1, "keep": 20},
    }


class TrainThread(threading.Thread):
    """``cluster.runtime.driver.train`` in the background; keeps its result or exception."""

    def __init__(self, cfg, run_dir: Path, **kwargs):
        super().__init__(daemon=True)
        self.args = (cfg, run_dir)
        self.kwargs = dict(progress=False, **kwargs)
        self.result: dict | None = None
        self.error: BaseException | None = None

    def run(self) -> None:
        try:
            self.result = train(*self.args, **self.kwargs)
        except BaseException as err:  # noqa: BLE001 - handed to the test thread
            self.error = err


def wait_for(predicate, timeout: float = 120.0, what: str = "condition"):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")


def workers_file(run_dir: Path) -> dict:
    return json.loads((run_dir / "workers.json").read_text())


def kill_worker_after_first_checkpoint(run_dir: Path, thread: TrainThread, index: int) -> int:
    wait_for(lambda: checkpoint_path(run_dir, 1).exists() or not thread.is_alive(), what="first checkpoint")
    assert thread.is_alive(), f"run ended before the kill: {thread.error or thread.result}"
    pid = workers_file(run_dir)["workers"][index]["pid"]
    os.kill(pid, signal.SIGKILL)
    return pid


def test_trpo_worker_killed_mid_run_is_restarted_and_resynced(ray_session, tmp_path):
    cfg = config_from_dict(hopper_trpo(num_workers=2, total=8 * 512, spi=512))
    run_dir = tmp_path / "run"
    thread = TrainThread(cfg, run_dir)
    thread.start()
    old_pid = kill_worker_after_first_checkpoint(run_dir, thread, index=1)
    thread.join(timeout=300)
    assert thread.error is None, repr(thread.error)
    res = thread.result
    assert res["total_steps"] == 8 * 512 and res["iterations"] == 8  # lost batch re-sampled, not counted
    assert res["worker_restarts"] == 1
    info = workers_file(run_dir)
    assert info["restarts"] == 1 and info["workers"][1]["pid"] != old_pid
    scalars = read_scalars(run_dir)
    assert scalars[tags.WORKERS_RESTARTS][-1] == (8 * 512, 1.0)
    assert scalars[tags.WORKERS_RESTARTS][0][1] == 0.0
    assert all(v == 2 for _, v in scalars[tags.WORKERS_ALIVE])
    state = load_checkpoint(run_dir)
    assert state["learner"]["algo"]["iterations"] == 8  # one update per iteration, none on stale data
    assert state["counters"]["worker_restarts"] == 1


def test_ddpg_worker_killed_in_async_loop(ray_session, tmp_path):
    cfg = config_from_dict({
        "name": "faults_ddpg",
        "env": {"id": "Hopper-v5", "max_episode_steps": 100},
        "algo": {"name": "ddpg", "actor_net": {"hidden_sizes": [16]}, "critic_net": {"hidden_sizes": [16]},
                 "batch_size": 32, "buffer_size": 10_000, "learning_starts": 64, "utd_ratio": 0.25},
        # PolyRL: the restarted worker also gets its episode count back (restore_after_restart)
        "exploration": {"kind": "polyrl", "polyrl": {"bond_length": 0.2}},
        "workers": {"num_workers": 2, "envs_per_worker": 1, "cpus_per_worker": 0.5, "max_restarts": 2},
        "train": {"total_steps": 2048, "steps_per_iteration": 256, "chunk_steps": 32},
        "checkpoint": {"every": 1, "keep": 20},
    })
    run_dir = tmp_path / "run"
    thread = TrainThread(cfg, run_dir)
    thread.start()
    kill_worker_after_first_checkpoint(run_dir, thread, index=0)
    thread.join(timeout=300)
    assert thread.error is None, repr(thread.error)
    res = thread.result
    assert res["total_steps"] == 2048 and res["worker_restarts"] == 1
    state = load_checkpoint(run_dir)
    # the learner received exactly the accepted chunks: 2048 transitions, 64 chunks of 32
    assert state["learner"]["algo"]["counters"]["env_steps"] == 2048
    assert state["counters"]["updates"] == 64
    assert read_scalars(run_dir)[tags.WORKERS_RESTARTS][-1][1] == 1.0


def test_unstable_env_is_reset_counted_and_run_goes_on(ray_session, tmp_path):
    cfg = config_from_dict({
        "name": "unstable",
        "env": {"id": "tests.cluster.fault_envs:NaNAnt-v0", "kwargs": {"blowup_step": 25},
                "max_episode_steps": 1000},
        "algo": {"name": "trpo", "policy_net": {"hidden_sizes": [16]}, "value_net": {"hidden_sizes": [16]},
                 "value_epochs": 1},
        "workers": {"num_workers": 1, "envs_per_worker": 2, "cpus_per_worker": 1.0},
        "train": {"total_steps": 400, "steps_per_iteration": 200},
        "checkpoint": {"every": 0},
    })
    res = train(cfg, tmp_path / "run", progress=False)
    assert res["total_steps"] == 400 and res["iterations"] == 2
    # every episode that survives 25 steps blows up: at most 400 / 25 = 16, at least one per env
    assert 2 <= res["unstable_resets"] <= 16
    scalars = read_scalars(tmp_path / "run")
    assert scalars[tags.ENV_UNSTABLE_RESETS][-1] == (400, float(res["unstable_resets"]))
    # no NaN reached the learner: both updates produced finite metrics (non-finite ones are not logged)
    assert len(scalars[tags.loss_tag("kl")]) == 2 and len(scalars[tags.loss_tag("value_loss")]) == 2


def test_learner_death_stops_with_checkpoint_message_and_resumes(ray_session, tmp_path):
    cfg = config_from_dict(hopper_trpo(num_workers=1, total=10 * 256, spi=256))
    run_dir = tmp_path / "run"
    thread = TrainThread(cfg, run_dir)
    thread.start()
    wait_for(lambda: checkpoint_path(run_dir, 2).exists() or not thread.is_alive(), what="checkpoint 2")
    assert thread.is_alive(), f"run ended before the kill: {thread.error or thread.result}"
    os.kill(workers_file(run_dir)["learner_pid"], signal.SIGKILL)
    thread.join(timeout=300)
    assert isinstance(thread.error, LearnerDiedError), repr(thread.error)
    message = str(thread.error)
    last = list_checkpoints(run_dir)[-1]
    assert f"Last checkpoint: {last}" in message and f"--resume {run_dir}" in message
    done = load_checkpoint(last)["counters"]["total_steps"]
    assert 2 * 256 <= done < 10 * 256

    res = train(cfg, run_dir, resume=run_dir, progress=False)
    assert res["total_steps"] == 10 * 256 and res["resumes"] == 1
    assert load_checkpoint(run_dir)["learner"]["algo"]["iterations"] == 10


@pytest.mark.slow
def test_ctrl_c_on_climb_train_checkpoints_and_exits_cleanly(ray_session, tmp_path):
    data = hopper_trpo(num_workers=1, total=200 * 256, spi=256)
    data["workers"]["cpus_per_worker"] = 1.0
    cfg_path = tmp_path / "cfg.yaml"
    cfg_path.write_text(yaml.safe_dump(data))
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    env["PYTHONUNBUFFERED"] = "1"
    log_path = tmp_path / "train.log"
    run_dir = tmp_path / "runs" / "ctrlc"
    with open(log_path, "w") as log:  # a file, not a pipe: a full pipe would block the run
        proc = subprocess.Popen(
            [sys.executable, "-c", CLI_WITH_SIGINT, "train", str(cfg_path),
             "--logdir", str(tmp_path / "runs"), "--set", "logging.run_name=ctrlc", "--no-progress"],
            cwd=REPO, env=env, stdout=log, stderr=subprocess.STDOUT,
            start_new_session=True,  # its own process group, which receives the SIGINT like a terminal's
        )
        try:
            wait_for(lambda: checkpoint_path(run_dir, 2).exists() or proc.poll() is not None, timeout=240,
                     what="the subprocess' second checkpoint")
            assert proc.poll() is None, log_path.read_text()[-3000:]
            os.killpg(proc.pid, signal.SIGINT)
            proc.wait(timeout=120)
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
    out = log_path.read_text()
    assert proc.returncode == 130, out[-3000:]  # the CLI's "interrupted, checkpoint written" exit code
    assert "Traceback" not in out
    assert "Interrupted at env step" in out
    assert f"; continue with: climb train {run_dir}/config.yaml --resume {run_dir}" in out
    state = load_checkpoint(run_dir)
    assert 2 * 256 <= state["counters"]["total_steps"] < 200 * 256
    # and it resumes from there (in this process, on the shared Ray)
    cfg = config_from_dict(data, [f"train.total_steps={state['counters']['total_steps'] + 256}"])
    res = train(cfg, run_dir, resume=run_dir, progress=False)
    assert res["total_steps"] == state["counters"]["total_steps"] + 256


@pytest.mark.slow
def test_a_level_the_env_refuses_during_training_is_one_line_a_checkpoint_and_exit_2(ray_session, tmp_path,
                                                                                      capsys):
    """The check before the run passes (a fresh env accepts the level); the workers' envs refuse it from
    their third reset on: the run stops with the level and the env named, after writing a checkpoint."""
    from cluster.commands.cli import main

    data = {
        "name": "rejects",
        "env": {"id": "tests.cluster.fault_envs:RejectLevelsLater-v0", "kwargs": {"accept_resets": 2},
                "max_episode_steps": 10},
        "algo": {"name": "trpo", "policy_net": {"hidden_sizes": [8]}, "value_net": {"hidden_sizes": [8]},
                 "value_epochs": 1},
        "workers": {"num_workers": 2, "envs_per_worker": 1, "cpus_per_worker": 0.5},
        "train": {"total_steps": 4000, "steps_per_iteration": 40},
        "curriculum": {"kind": "fixed", "fixed": {"level": {"x_init": 0.5}}},
        "checkpoint": {"every": 0},
    }
    cfg_path = tmp_path / "cfg.yaml"
    cfg_path.write_text(yaml.safe_dump(data))
    code = main(["train", str(cfg_path), "--logdir", str(tmp_path / "runs"), "--set", "logging.run_name=rej",
                 "--no-progress"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 2, err  # the error, then what was saved and how to continue
    assert err[0].startswith("climb: error: curriculum: tests.cluster.fault_envs:RejectLevelsLater-v0 "
                             "rejected the level {'x_init': 0.5} of env ")
    assert "after 2 resets" in err[0]
    run = tmp_path / "runs" / "rej"
    assert err[1].startswith(f"climb: saved {run}/checkpoints/ckpt_") and err[1].endswith(
        f"of 4000); continue with: climb train {run}/config.yaml --resume {run}")
    state = load_checkpoint(run)  # written before the run stopped
    assert 0 < state["counters"]["total_steps"] < 4000
