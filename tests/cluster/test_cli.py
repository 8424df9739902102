"""The `climb` command: parser, one-line validation errors (exit 2, before Ray starts), run folders,
and a short real train -> eval -> resume cycle through the CLI (Hopper, real MuJoCo, real Ray)."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

os.environ.setdefault("OMP_NUM_THREADS", "1")

from cluster.commands import cli  # noqa: E402
from cluster.config.loader import config_from_dict, load_config  # noqa: E402
from cluster.outputs.checkpoint import latest_checkpoint, load_checkpoint, save_checkpoint  # noqa: E402

HERE = Path(__file__).resolve().parent
TINY = HERE / "configs" / "tiny_hopper_trpo.yaml"
REPO = HERE.parents[1]


def _run(argv, capsys):
    code = cli.main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def _assert_one_line_error(code, err, fragment):
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("climb: error: ") and fragment in lines[0], lines[0]
    assert "Traceback" not in err


def _ray_running() -> bool:
    import ray

    return ray.is_initialized()


@pytest.fixture
def no_training(monkeypatch):
    """Fail the test if a command gets as far as the driver (validation must happen first)."""
    import cluster.runtime.driver

    def must_not_run(*args, **kwargs):
        raise AssertionError("cluster.runtime.driver.train was called for an invalid command")

    monkeypatch.setattr(cluster.runtime.driver, "train", must_not_run)
    monkeypatch.setattr(cluster.runtime.driver, "train_prepared", must_not_run)
    was_running = _ray_running()
    yield
    assert _ray_running() == was_running  # no Ray started either


# ------------------------------------------------------------------------------------------------
# the console script and the parser
# ------------------------------------------------------------------------------------------------


def test_console_script_and_module_entry_point_show_every_command():
    script = Path(sys.executable).with_name("climb")
    commands = [[sys.executable, "-m", "cluster.commands.cli", "--help"]]
    if script.exists():
        commands.append([str(script), "--help"])
    for cmd in commands:
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=REPO)
        assert done.returncode == 0, done.stderr
        for name in ("train", "eval", "submit", "envs", "preview"):
            assert name in done.stdout


def test_parser_flags_of_each_command():
    parser = cli.build_parser()
    args = parser.parse_args(["train", "c.yaml", "--set", "a.b=1", "--set", "c=2", "--address", "auto",
                              "--logdir", "/tmp/x", "--resume", "runs/r", "--no-progress"])
    assert (args.config, args.set, args.address, args.logdir, args.resume, args.no_progress) == (
        "c.yaml", ["a.b=1", "c=2"], "auto", "/tmp/x", "runs/r", True)
    args = parser.parse_args(["eval", "runs/r", "--episodes", "3", "--course", "slope-9", "--video", "o.mp4"])
    assert (args.path, args.episodes, args.course, args.video) == ("runs/r", 3, "slope-9", "o.mp4")
    assert args.seed == 0
    args = parser.parse_args(["submit", "c.yaml", "--address", "http://h:8265", "--no-wait"])
    assert args.address == "http://h:8265" and args.no_wait and args.set == []


def test_usage_errors_exit_2(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main([])
    assert exc.value.code == 2
    with pytest.raises(SystemExit) as exc:
        cli.main(["submit", "c.yaml"])  # --address is required
    assert exc.value.code == 2
    assert "--address" in capsys.readouterr().err


def test_envs_command_is_delegated_to_climb_cli(capsys):
    try:
        import climb.cli  # noqa: F401
    except ImportError:
        code, _, err = _run(["envs"], capsys)
        _assert_one_line_error(code, err, "climb.cli is not available")
        return
    code, out, _ = _run(["envs"], capsys)
    assert code == 0 and "climb/AntSlope-v0" in out


# ------------------------------------------------------------------------------------------------
# validation errors: one line, exit code 2, no Ray started
# ------------------------------------------------------------------------------------------------


def test_train_with_a_missing_config(capsys, tmp_path, no_training):
    code, _, err = _run(["train", str(tmp_path / "nope.yaml")], capsys)
    _assert_one_line_error(code, err, "does not exist")


@pytest.mark.parametrize(
    "content, overrides, fragment",
    [
        ("algo: {name: trpo, max_kl: 0}\n", [], "algo.max_kl: 0.0 is outside (0, 1]"),
        ("workers: {num_workers: 0}\n", [], "workers.num_workers: 0 is outside"),
        ("train: {totl_steps: 5}\n", [], "train.totl_steps: unknown key (did you mean 'total_steps'?)"),
        ("algo: {name: trpo}\n", ["algo.max_kl=2"], "algo.max_kl: 2.0 is outside (0, 1]"),
        ("algo: {name: trpo}\n", ["algo.max_kl"], "expected KEY=VALUE"),
        ("[1, 2]\n", [], "the top level must be a mapping"),
        ("train: {total_steps: 10\n", [], "is not valid YAML"),
        ("env: {id: Hopper-v5, kwargs: {bogus: 1}}\n", [], "env.kwargs: Hopper-v5 rejected {'bogus': 1}"),
        ("env: {id: climb/AntSlope-v0}\n", ["curriculum.fixed.level.slop_deg=9"], "curriculum.fixed: climb/"),
    ],
)
def test_train_with_a_bad_config_prints_one_line(capsys, tmp_path, content, overrides, fragment, no_training):
    path = tmp_path / "bad.yaml"
    path.write_text(content)
    argv = ["train", str(path), "--logdir", str(tmp_path / "runs")]
    for item in overrides:
        argv += ["--set", item]
    code, _, err = _run(argv, capsys)
    _assert_one_line_error(code, err, fragment)
    assert not (tmp_path / "runs").exists()  # nothing created for an invalid config


def test_a_config_error_is_reported_before_torch_mujoco_or_ray_load(tmp_path):
    """The check that finds a misspelt key comes first: the process that reports it never imported the
    heavy libraries (seconds of imports), so the error comes at once."""
    script = ("import sys; from cluster.commands import cli; code = cli.main(['train', 'default', '--set', "
              "'algo.clip_rnge=0.1']); heavy = sorted(m for m in ('torch', 'ray', 'mujoco') "
              "if m in sys.modules); print(code, heavy)")
    proc = subprocess.run([sys.executable, "-c", script], cwd=REPO, capture_output=True, text=True,
                          timeout=120)
    assert proc.stdout.split("\n")[-2] == "2 []", proc.stdout + proc.stderr
    assert "algo.clip_rnge: unknown key (did you mean 'clip_range'?)" in proc.stderr


def test_train_resume_from_a_corrupted_checkpoint_fails_before_ray(capsys, tmp_path, no_training):
    run = tmp_path / "runs" / "r1"
    path = save_checkpoint(run, 3, {"counters": {"total_steps": 10}})
    path.write_bytes(path.read_bytes()[:100])
    code, _, err = _run(["train", str(TINY), "--resume", str(run)], capsys)
    _assert_one_line_error(code, err, "truncated or modified checkpoint")
    path.with_suffix(".json").unlink()
    code, _, err = _run(["train", str(TINY), "--resume", str(path)], capsys)
    _assert_one_line_error(code, err, "cannot load checkpoint")
    code, _, err = _run(["train", str(TINY), "--resume", str(tmp_path / "missing")], capsys)
    _assert_one_line_error(code, err, "no such run folder or checkpoint file")
    (tmp_path / "empty").mkdir()
    code, _, err = _run(["train", str(TINY), "--resume", str(tmp_path / "empty")], capsys)
    _assert_one_line_error(code, err, "no checkpoint")


def test_copy_to_is_refused_without_resume_or_onto_a_folder(capsys, tmp_path, no_training):
    run = tmp_path / "runs" / "r1"
    save_checkpoint(run, 3, {"counters": {"total_steps": 10}})
    code, _, err = _run(["train", str(TINY), "--copy-to", str(tmp_path / "new")], capsys)
    _assert_one_line_error(code, err, "--copy-to needs --resume")
    taken = tmp_path / "taken"
    taken.mkdir()
    code, _, err = _run(["train", str(TINY), "--resume", str(run), "--copy-to", str(taken)], capsys)
    _assert_one_line_error(code, err, "already exists")
    code, _, err = _run(["train", str(TINY), "--resume", str(run), "--copy-to", str(run / "sub")], capsys)
    _assert_one_line_error(code, err, "inside the run folder")
    assert not (tmp_path / "new").exists() and not (run / "sub").exists()


def test_eval_errors_are_one_line(capsys, tmp_path):
    code, _, err = _run(["eval", str(tmp_path / "nothing.pt")], capsys)
    _assert_one_line_error(code, err, "does not exist")
    foreign = tmp_path / "model.pt"
    import torch

    torch.save({"weights": torch.ones(2)}, foreign)
    code, _, err = _run(["eval", str(foreign)], capsys)
    _assert_one_line_error(code, err, "foreign file")
    code, _, err = _run(["eval", str(foreign), "--episodes", "0"], capsys)
    _assert_one_line_error(code, err, "--episodes: 0 is outside")
    code, _, err = _run(["eval", str(foreign), "--level", "slope_deg"], capsys)
    _assert_one_line_error(code, err, "--level 'slope_deg': expected KEY=VALUE")


def test_bad_output_paths_are_one_line_errors_before_any_work(capsys, tmp_path, no_training):
    """A run folder, a video or a preview that cannot be written is refused at once (exit 2, one line),
    not after the rendering or the training; a file where a folder should be is one such path."""
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    code, _, err = _run(["train", str(TINY), "--logdir", str(blocker / "runs")], capsys)
    _assert_one_line_error(code, err, "--logdir / logging.logdir: cannot write the run folder")
    code, _, err = _run(["preview", "grooved-18", "--out", str(tmp_path / "no" / "dir" / "x.png")], capsys)
    _assert_one_line_error(code, err, "the folder")
    code, _, err = _run(["preview", "grooved-18", "--out", str(tmp_path)], capsys)
    _assert_one_line_error(code, err, "must end in .png or .mp4")
    code, _, err = _run(["eval", str(tmp_path / "nothing.pt"), "--video", str(blocker / "v.mp4")], capsys)
    _assert_one_line_error(code, err, "--video")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_submit_validates_the_config_before_contacting_the_cluster(capsys):
    # nothing listens on this port: a config error must come first, and without a traceback
    address = f"http://127.0.0.1:{_free_port()}"
    code, _, err = _run(["submit", str(TINY), "--address", address, "--set", "algo.max_kl=0"], capsys)
    _assert_one_line_error(code, err, "algo.max_kl: 0.0 is outside (0, 1]")
    code, _, err = _run(["submit", str(TINY), "--address", address], capsys)
    assert code == 1 and "cannot reach the Ray job server" in err and "Traceback" not in err


# ------------------------------------------------------------------------------------------------
# run folders
# ------------------------------------------------------------------------------------------------


def test_new_run_folder_is_named_after_the_experiment(tmp_path):
    cfg = config_from_dict({"name": "exp", "logging": {"logdir": str(tmp_path)}})
    run_dir, resume = cli.resolve_run_dir(cfg, None)
    assert resume is None and run_dir.parent == tmp_path and run_dir.name.startswith("exp-")
    run_dir.mkdir()
    again, _ = cli.resolve_run_dir(cfg, None)  # same second: a suffix keeps runs apart
    assert again != run_dir
    named = config_from_dict({"logging": {"logdir": str(tmp_path), "run_name": "fixed"}})
    assert cli.resolve_run_dir(named, None)[0] == tmp_path / "fixed"


def test_resume_continues_in_the_checkpoints_run_folder(tmp_path):
    cfg = config_from_dict({})
    run = tmp_path / "runs" / "r"
    save_checkpoint(run, 1, {"a": 1})
    newest = save_checkpoint(run, 2, {"a": 2})
    for given in (run, run / "checkpoints", newest):
        run_dir, resume = cli.resolve_run_dir(cfg, str(given))
        assert run_dir == run and resume == newest
    older = run / "checkpoints" / "ckpt_000001.pt"
    assert cli.resolve_run_dir(cfg, str(older)) == (run, older)


# ------------------------------------------------------------------------------------------------
# end to end through the CLI
# ------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def ray_two_cpus():
    import ray

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_train_eval_resume_through_the_cli(ray_two_cpus, tmp_path, capsys):
    import json

    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from cluster.outputs import tags
    from cluster.outputs.tb import read_scalars, read_text

    logdir = tmp_path / "runs"
    code, out, err = _run(["train", str(TINY), "--logdir", str(logdir), "--no-progress",
                           "--set", "logging.run_name=cli_e2e"], capsys)
    assert code == 0, err
    run = logdir / "cli_e2e"
    assert f"run folder {run}" in out
    # the resolved config is written next to the events and reloads to the same config
    saved = yaml.safe_load((run / "config.yaml").read_text())
    expected = load_config(TINY, ["logging.run_name=cli_e2e", f"logging.logdir={logdir}"])
    assert config_from_dict(saved) == expected
    first = latest_checkpoint(run)
    assert first.name == "ckpt_000002.pt"  # 256 steps / 128 per iteration
    assert load_checkpoint(first)["counters"]["total_steps"] == 256
    scalars = read_scalars(run)
    for tag in (tags.EPISODIC_RETURN, tags.ENV_STEPS_PER_SEC, tags.LEARNER_UPDATE_SEC, tags.WORKERS_ALIVE,
                "losses/kl"):
        assert [s for s, _ in scalars[tag]] == [128, 256], tag
    assert any("max_kl" in t for t in read_text(run))

    code, out, err = _run(["eval", str(run), "--episodes", "2"], capsys)
    assert code == 0, err
    assert "mean return" in out and "max height" in out and "success rate" in out

    code, out, err = _run(["train", str(TINY), "--resume", str(run), "--no-progress",
                           "--set", "train.total_steps=512"], capsys)
    assert code == 0, err
    assert f"run folder {run} (resuming {first})" in out
    last = latest_checkpoint(run)
    assert last.name == "ckpt_000004.pt"
    state = load_checkpoint(last)
    assert state["counters"]["total_steps"] == 512 and state["counters"]["resumes"] == 1
    steps = [s for s, _ in read_scalars(run)[tags.EPISODIC_RETURN]]
    assert steps == [128, 256, 384, 512]  # the curve continues, no restart at 0

    # --copy-to: the run continues in a copy, the folder it came from stays as it was
    def files(folder):
        return {str(f.relative_to(folder)): f.read_bytes() for f in folder.rglob("*") if f.is_file()}

    before = files(run)
    copy = tmp_path / "branches" / "b1"
    code, out, err = _run(["train", str(TINY), "--resume", str(run), "--copy-to", str(copy), "--no-progress",
                           "--set", "train.total_steps=768"], capsys)
    assert code == 0, err
    assert f"run folder {copy} (resuming {copy / 'checkpoints' / last.name})" in out
    assert files(run) == before
    assert load_checkpoint(latest_checkpoint(copy))["counters"]["total_steps"] == 768
    assert [s for s, _ in read_scalars(copy)[tags.EPISODIC_RETURN]] == [128, 256, 384, 512, 640, 768]
    # ... drawn once in TensorBoard: the copy's own event files hold only the steps it made
    own = EventAccumulator(str(copy))
    own.Reload()
    assert [e.step for e in own.Scalars(tags.EPISODIC_RETURN)] == [640, 768]
    assert json.loads((copy / "copied_from.json").read_text()) == {"run": "../../runs/cli_e2e", "step": 512}
    assert len(read_text(copy)) == 3  # the config at the start, the resume and the copy
    assert sorted(p.name for p in copy.parent.iterdir()) == ["b1"]  # no partial copy left beside it


def test_value_errors_found_later_are_one_line_unless_debugging(capsys, monkeypatch, tmp_path):
    out = str(tmp_path / "course.gif")
    code, _, err = _run(["preview", "flat", "--out", out], capsys)
    _assert_one_line_error(code, err, "must end in .png or .mp4")
    monkeypatch.setenv("CLIMB_DEBUG", "1")
    with pytest.raises(ValueError, match="must end in .png or .mp4"):
        cli.main(["preview", "flat", "--out", out])


@pytest.mark.slow
@pytest.mark.timeout(240)
def test_ctrl_c_writes_a_checkpoint_and_exits_130(tmp_path):
    import signal
    import time

    from cluster.outputs import tags
    from cluster.outputs.tb import read_scalars

    run = tmp_path / "runs" / "interrupted"
    cmd = [sys.executable, "-m", "cluster.commands.cli", "train", str(TINY), "--logdir",
           str(tmp_path / "runs"),
           "--no-progress", "--set", "logging.run_name=interrupted", "--set", "train.total_steps=10000000",
           "--set", "checkpoint.every=0"]
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    log_path = tmp_path / "train.log"
    with open(log_path, "w") as log:  # a file, not a pipe: a full pipe would block the run
        # A suite started in the background (`cmd &`, CI runners) inherits an *ignored* SIGINT, and Python
        # keeps an ignored SIGINT ignored: the child gets the default back, so it installs its Ctrl-C handler.
        proc = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=log, stderr=subprocess.STDOUT,
                                preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
        try:
            deadline = time.monotonic() + 150
            while time.monotonic() < deadline and proc.poll() is None:
                if run.is_dir() and tags.EPISODIC_RETURN in read_scalars(run):
                    break  # at least one iteration is done: interrupt mid-run
                time.sleep(1.0)
            assert proc.poll() is None, log_path.read_text()[-3000:]
            proc.send_signal(signal.SIGINT)
            proc.wait(timeout=90)
        finally:
            if proc.poll() is None:
                proc.kill()
    out = log_path.read_text()
    assert proc.returncode == 130, out[-3000:]
    assert "Traceback" not in out
    state = load_checkpoint(run)
    logged = [s for s, _ in read_scalars(run)[tags.EPISODIC_RETURN]]
    assert state["counters"]["total_steps"] >= 128 and state["counters"]["total_steps"] >= logged[-1]
