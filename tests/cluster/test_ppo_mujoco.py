"""benchmarks.ppo_mujoco: the configs carry the zoo's numbers, runs resume, and the report is built from
finished runs (a real SB3 PPO of a few rollouts; ours' side from event files written here)."""

from __future__ import annotations

import json

import pytest
from torch.utils.tensorboard import SummaryWriter

from cluster.outputs import tags


def _module():
    # imported by the tests, not at collection: the module sets OMP_NUM_THREADS for the processes it starts
    import benchmarks.ppo_mujoco

    return benchmarks.ppo_mujoco


def _args(mod, tmp_path, *extra: str):
    args = mod.parse_args(["--envs", "Hopper-v5", "--out", str(tmp_path / "ppo.md"), *extra])
    args.out = args.out.resolve()
    return args


def test_the_shipped_configs_carry_the_zoo_numbers(monkeypatch):
    mod = _module()
    for env_id in mod.ZOO:
        assert mod.config_mismatches(env_id) == [], env_id
    monkeypatch.setitem(mod.ZOO, "Walker2d-v5", dict(mod.ZOO["Walker2d-v5"], n_epochs=10,
                                                     policy_kwargs={"log_std_init": -1.0}))
    wrong = mod.config_mismatches("Walker2d-v5")
    assert any("n_epochs" in w for w in wrong) and any("init_log_std" in w for w in wrong)
    with pytest.raises(SystemExit):
        mod.parse_args(["--envs", "Walker2d-v5"])
    with pytest.raises(SystemExit):
        mod.parse_args(["--eval-every", "1000"])  # not a multiple of the 512-step rollout


def test_ours_starts_fresh_or_resumes_from_a_checkpoint(tmp_path):
    mod = _module()
    args = _args(mod, tmp_path, "--steps", "4096", "--eval-every", "1024", "--eval-episodes", "2")
    run = tmp_path / "ours" / "Hopper-v5_s3"
    cmd = mod.climb_command("Hopper-v5", 3, args, run)
    assert cmd[1:3] == ["train", "configs/hopper_ppo.yaml"] and cmd[-2:] == ["--logdir", str(run.parent)]
    for setting in ("train.seed=3", "train.total_steps=4096", "logging.eval_every=2",
                    "logging.eval_episodes=2", "logging.run_name=Hopper-v5_s3"):
        assert setting in cmd
    (run / "checkpoints").mkdir(parents=True)
    (run / "checkpoints" / "ckpt_000004.pt").write_bytes(b"")
    assert mod.climb_command("Hopper-v5", 3, args, run)[-2:] == ["--resume", str(run)]


def test_ours_curves_come_from_the_event_files(tmp_path):
    mod = _module()
    writer = SummaryWriter(str(tmp_path))
    for i, step in enumerate((512, 1024, 1536)):
        writer.add_scalar(tags.ITERATION_SEC, 2.0, step, walltime=100.0 + 10 * i)
        writer.add_scalar(tags.EVAL_RETURN, 10.0 * (i + 1), step, walltime=100.0 + 10 * i)
    writer.close()
    got = mod.ours_curves(tmp_path)
    assert got["curve"] == [[512, 10.0], [1024, 20.0], [1536, 30.0]]
    assert got["train"] == pytest.approx(6.0) and got["wall"] == pytest.approx(20.0) and got["resumes"] == 0


def test_an_interrupted_sb3_run_continues_from_its_last_evaluation(tmp_path, monkeypatch):
    mod = _module()
    args = _args(mod, tmp_path, "--seeds", "0", "--steps", "2048", "--eval-every", "512",
                 "--eval-episodes", "1")
    mod.runs_dir(args).mkdir(parents=True)
    real, calls = mod.evaluate, []

    def failing(*a):
        calls.append(a)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(*a)

    monkeypatch.setattr(mod, "evaluate", failing)
    with pytest.raises(KeyboardInterrupt):
        mod.run_sb3("Hopper-v5", 0, args)
    partial = mod.runs_dir(args) / "sb3_Hopper-v5_s0.partial"
    assert [s for s, _ in json.loads(partial.with_suffix(".json").read_text())["curve"]] == [512, 1024]
    monkeypatch.setattr(mod, "evaluate", real)
    res = mod.run_sb3("Hopper-v5", 0, args)
    assert [s for s, _ in res["curve"]] == [512, 1024, 1536, 2048] and res["resumes"] == 1
    assert 0 < res["train"] <= res["wall"]
    assert not list(mod.runs_dir(args).glob("*.partial.*"))


def test_the_report_merges_the_finished_runs(tmp_path):
    mod = _module()
    extra = ("--steps", "1536", "--eval-every", "512", "--seeds", "0", "1")
    args = _args(mod, tmp_path, *extra)
    folder = mod.runs_dir(args)
    folder.mkdir(parents=True)
    for impl in mod.IMPLS:
        for seed in (0, 1):
            curve = [[512, 10.0 + seed], [1024, 20.0 + seed], [1536, 40.0 + seed + (impl == "sb3")]]
            res = dict(impl=impl, env="Hopper-v5", seed=seed, curve=curve, wall=30.0, train=20.0, resumes=0,
                       command="python -m benchmarks.ppo_mujoco", started="s", finished="f", load="1/1/1")
            mod.result_path(args, impl, "Hopper-v5", seed).write_text(json.dumps(res))
    assert mod.main(["--envs", "Hopper-v5", "--summarize-only", "--out", str(args.out), *extra]) == 0
    text = args.out.read_text()
    assert "| **ours** | 2 seeds | | **40.5 ± 0.5** |" in text
    assert "| **sb3** | 2 seeds | | **41.5 ± 0.5** |" in text
    assert "IQM [95% CI]" in text and "| 1536 | 40.5 | 41.5 |" in text
    assert (tmp_path / "ppo_Hopper-v5.png").stat().st_size > 0
    assert "## Walker2d-v5" not in text
