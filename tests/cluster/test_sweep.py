"""``climb sweep``: trials planned from seeds and a grid, run as Ray Tune trials (each a whole ``climb train``
run in its own placement group, on an embedded Ray), their run folders, ``climb report`` over them, and a
sweep interrupted with Ctrl-C and resumed with ``--resume`` (the unfinished trial continues from its
checkpoint, the curves are not drawn twice)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from cluster.commands.cli import main
from cluster.outputs import tags
from cluster.outputs.checkpoint import latest_checkpoint, load_checkpoint
from cluster.runtime.sweep import Trial, parse_grid, plan_trials, trial_bundles

TINY_PPO = {
    "name": "t_sweep",
    "env": {"id": "Hopper-v5", "max_episode_steps": 100},
    "algo": {"name": "ppo", "policy_net": {"hidden_sizes": [16]}, "value_net": {"hidden_sizes": [16]},
             "n_epochs": 1, "minibatch_size": 128},
    "exploration": {"kind": "none"},
    "workers": {"num_workers": 1, "envs_per_worker": 1, "cpus_per_worker": 0.5},
    "train": {"total_steps": 768, "steps_per_iteration": 256},
    "checkpoint": {"every": 1, "keep": 2},
    "logging": {"eval_every": 0},
    "curriculum": {"kind": "fixed"},
}


def write_config(tmp_path: Path, data: dict) -> Path:
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def env_steps_logged(run_dir: Path) -> list[int]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(run_dir), size_guidance={"scalars": 0})
    acc.Reload()
    return [e.step for e in acc.Scalars(tags.ENV_STEPS_PER_SEC)]


# -- the plan (no Ray) ---------------------------------------------------------------------------------


def test_plan_names_each_trial_after_what_differs():
    grid = parse_grid(["algo.clip_range=0.1,0.3", "algo.policy_net.hidden_sizes=[64,64],[32]"])
    trials = plan_trials([0, 1], grid)
    assert len(trials) == 8
    assert trials[0] == Trial("clip_range=0.1,hidden_sizes=64x64,seed=0",
                              ("algo.clip_range=0.1", "algo.policy_net.hidden_sizes=[64,64]", "train.seed=0"))
    assert len({t.name for t in trials}) == 8
    assert [t.name for t in plan_trials([3, 4])] == ["seed=3", "seed=4"]
    # two keys ending alike keep their full dotted names
    alike = parse_grid(["algo.policy_net.hidden_sizes=[8]", "algo.value_net.hidden_sizes=[8]"])
    both = plan_trials([0], alike)
    assert both[0].name == "algo.policy_net.hidden_sizes=8,algo.value_net.hidden_sizes=8,seed=0"


@pytest.mark.parametrize("items, seeds, message", [
    (["algo.clip_range"], [0], "expected KEY=V1,V2"),
    (["algo.clip_range=0.1,"], [0], "expected KEY=V1,V2"),
    (["train.seed=1,2"], [0], "use --seeds"),
    (["algo.clip_range=0.1", "algo.clip_range=0.2"], [0], "given twice"),
    ([], [0, 0], "a seed is repeated"),
    ([], [], "at least one seed"),
])
def test_plan_refuses_bad_grids_and_seeds(items, seeds, message):
    with pytest.raises(ValueError, match=message):
        plan_trials(seeds, parse_grid(items))


def test_trial_bundles_hold_the_learner_and_each_worker():
    from cluster.config.loader import config_from_dict

    cfg = config_from_dict({**TINY_PPO, "workers": {"num_workers": 2, "cpus_per_worker": 0.5,
                                                    "placement": "default", "resources": {"rollout": 1}}})
    bundles, strategy = trial_bundles(cfg)
    assert bundles == [{"CPU": 1.0}] + [{"CPU": 0.5, "rollout": 1.0}] * 2 and strategy == "PACK"


def test_sweep_usage_errors_are_one_line(tmp_path, capsys):
    cfg = write_config(tmp_path, TINY_PPO)
    assert main(["sweep", str(cfg), "--grid", "algo.clip_range", "--logdir", str(tmp_path)]) == 2
    assert "expected KEY=V1,V2" in capsys.readouterr().err
    assert main(["sweep", str(cfg), "--set", "algo.clip_range=7", "--logdir", str(tmp_path)]) == 2
    assert "clip_range" in capsys.readouterr().err
    assert main(["sweep", "--resume", str(tmp_path)]) == 2
    assert "not a sweep folder" in capsys.readouterr().err
    (tmp_path / "taken").mkdir()
    assert main(["sweep", str(cfg), "--logdir", str(tmp_path), "--name", "taken"]) == 2
    assert "already exists" in capsys.readouterr().err
    assert main(["sweep", str(cfg), "--logdir", str(tmp_path), "--num-cpus", "1"]) == 2
    assert "--num-cpus: 1 is outside [2, inf): one run takes 2 CPUs" in capsys.readouterr().err
    assert main(["sweep", str(cfg), "--logdir", str(tmp_path), "--num-cpus", "4",
                 "--address", "10.0.0.1:6379"]) == 2
    assert "--num-cpus 4 sizes the embedded Ray" in capsys.readouterr().err
    assert not any(tmp_path.glob("*/sweep.json"))


# -- real sweeps on an embedded Ray ----------------------------------------------------------------------


@pytest.mark.slow
def test_sweep_runs_every_trial_into_its_own_run_folder_and_reports(tmp_path, capsys):
    cfg = write_config(tmp_path, TINY_PPO)
    code = main(["sweep", str(cfg), "--seeds", "0", "--grid", "algo.clip_range=0.1,0.3",
                 "--logdir", str(tmp_path), "--name", "sw", "--scheduler", "asha", "--grace-steps", "512"])
    out = capsys.readouterr().out
    assert code == 0, out[-3000:]
    sweep = tmp_path / "sw"
    plan = json.loads((sweep / "sweep.json").read_text())
    assert [t["name"] for t in plan["trials"]] == ["clip_range=0.1,seed=0", "clip_range=0.3,seed=0"]
    for clip in ("0.1", "0.3"):
        run = sweep / f"clip_range={clip},seed=0"
        config = yaml.safe_load((run / "config.yaml").read_text())
        assert config["algo"]["clip_range"] == float(clip) and config["train"]["seed"] == 0
        steps = env_steps_logged(run)
        assert steps == sorted(set(steps)) and steps[0] == 256  # every iteration once, in its own folder
        assert latest_checkpoint(run) is not None
        assert f"sweep: clip_range={clip},seed=0" in out
    # ASHA may stop the trailing trial after its grace steps; the leading one runs to the total
    assert "finished env_steps=768" in out
    assert not list((sweep / "tune-state").rglob("events.out.tfevents*"))  # Tune's own loggers stay out
    # the aggregate over the trials
    assert main(["report", str(sweep), "--no-policy"]) == 0
    report = (sweep / "report" / "report.md").read_text()
    assert "## Across the runs" in report and "clip_range=0.3,seed=0" in report


@pytest.mark.slow
def test_interrupted_sweep_resumes_its_unfinished_trial_from_the_checkpoint(tmp_path):
    cfg = write_config(tmp_path, {**TINY_PPO, "train": {"total_steps": 8192, "steps_per_iteration": 256}})
    sweep = tmp_path / "sw"
    first = sweep / "seed=0"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "cluster.commands.cli", "sweep", str(cfg), "--seeds", "0",
                             "--logdir", str(tmp_path), "--name", "sw"], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline:
            ckpt = latest_checkpoint(first) if (first / "checkpoints").is_dir() else None
            if ckpt is not None and int(ckpt.stem.split("_")[1]) >= 3:
                break
            assert proc.poll() is None, proc.stdout.read()[-3000:]
            time.sleep(0.5)
        else:
            pytest.fail("no checkpoint within 240 s")
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 1, out[-3000:]
    assert f"climb sweep --resume {sweep}" in out
    assert "seed=0" in out and "unfinished" in out
    saved = load_checkpoint(first)["counters"]["total_steps"]
    assert 0 < saved < 8192

    assert main(["sweep", "--resume", str(sweep)]) == 0
    state = load_checkpoint(first)
    assert state["counters"]["total_steps"] == 8192 and state["counters"]["resumes"] >= 1
    steps = env_steps_logged(first)
    assert steps == list(range(256, 8192 + 1, 256))  # continued from the checkpoint, nothing drawn twice


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_pbt_trailing_trial_continues_from_a_leading_one_s_checkpoint_with_mutated_settings(tmp_path, capsys):
    """Two trials at once (an embedded Ray with 4 logical CPUs, ``--num-cpus``), PBT every second iteration
    (512 env steps) on the episode return: the trailing one copies the leading one's newest checkpoint into
    its own folder (``pbt/``), goes on from there with the mutated settings in its config.yaml, and both end
    at the total. (Tune's asynchronous PBT compares a trial only with the others still running, at their own
    last perturbation: a trial that starts late may find the other finished, so each runs 16 iterations, and
    seven chances make a round with no copy at all unlikely.)"""
    # checkpoints every third iteration, perturbations every second: the leader's newest goes with each report
    cfg = write_config(tmp_path, {**TINY_PPO, "train": {"total_steps": 4096, "steps_per_iteration": 256},
                                  "checkpoint": {"every": 3, "keep": 2}})
    code = main(["sweep", str(cfg), "--seeds", "0", "1", "--logdir", str(tmp_path), "--name", "sw",
                 "--num-cpus", "4", "--scheduler", "pbt", "--metric", "episode_return", "--perturb-steps",
                 "512", "--mutate", "algo.ent_coef=0.0,0.01,0.02"])
    out = capsys.readouterr().out
    assert code == 0, out[-3000:]
    sweep = tmp_path / "sw"
    assert json.loads((sweep / "sweep.json").read_text())["mutations"] == {"algo.ent_coef": ["0.0", "0.01",
                                                                                             "0.02"]}
    runs = [sweep / "seed=0", sweep / "seed=1"]
    copied = [p for run in runs for p in sorted((run / "pbt").glob("from-*-ckpt_*.pt"))]
    assert copied, "no trial copied another's checkpoint"
    for path in copied:
        trial, donor = path.parents[1].name, path.name.split("-ckpt_")[0].removeprefix("from-")
        assert donor in ("seed=0", "seed=1") and donor != trial
    for run in runs:
        state = load_checkpoint(run)
        assert state["counters"]["total_steps"] == 4096
        ent = yaml.safe_load((run / "config.yaml").read_text())["algo"]["ent_coef"]
        assert ent in (0.0, 0.01, 0.02)
    exploited = copied[0].parents[1]
    assert state is not None and load_checkpoint(exploited)["counters"]["resumes"] >= 1
    assert f"sweep: {exploited.name}" in out and "finished" in out


def test_an_interrupted_pbt_sweep_is_not_done_but_trials_asha_stopped_are():
    from cluster.commands.cli import sweep_done

    rows = [{"status": "finished"}, {"status": "unfinished"}]
    assert sweep_done(rows, "asha") and not sweep_done(rows, "pbt") and not sweep_done(rows, "none")
    assert sweep_done([{"status": "finished"}] * 2, "pbt")
    assert not sweep_done([{"status": "finished"}, {"status": "error"}], "asha")


def test_pbt_settings_are_checked_before_any_trial(tmp_path, capsys):
    cfg = write_config(tmp_path, TINY_PPO)
    base = ["sweep", str(cfg), "--seeds", "0", "1", "--logdir", str(tmp_path)]
    assert main([*base, "--name", "a", "--scheduler", "pbt"]) == 2
    assert "pbt needs at least one --mutate" in capsys.readouterr().err
    assert main([*base, "--name", "b", "--mutate", "algo.ent_coef=0.0,0.01"]) == 2
    assert "--mutate goes with --scheduler pbt" in capsys.readouterr().err
    assert main([*base, "--name", "c", "--scheduler", "pbt", "--mutate", "algo.ent_coef=0.0,-1"]) == 2
    assert "ent_coef" in capsys.readouterr().err
    assert main([*base, "--name", "d", "--scheduler", "pbt", "--mutate", "algo.ent_coef"]) == 2
    assert "--mutate 'algo.ent_coef': expected KEY=V1,V2" in capsys.readouterr().err
    assert not any(tmp_path.glob("*/sweep.json"))
