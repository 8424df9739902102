"""End-to-end: short TRPO and DDPG runs through ``climb train`` (cluster.commands.cli.main, in-process, on
one shared ``ray.init(num_cpus=2)``), TensorBoard events read back with TensorBoard's EventAccumulator,
checkpoints that resume, a climb env run with ``climb eval --video``, bad configs and corrupted
checkpoints."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
import yaml

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MUJOCO_GL", "egl")

import torch  # noqa: E402

torch.set_num_threads(1)

from cluster.commands.cli import main  # noqa: E402
from cluster.outputs import tags  # noqa: E402
from cluster.outputs.checkpoint import list_checkpoints, load_checkpoint  # noqa: E402


@pytest.fixture(scope="module")
def ray_session():
    import ray

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


def event_scalars(run_dir: Path) -> dict[str, list[tuple[int, float]]]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(run_dir), size_guidance={"scalars": 0, "tensors": 0})
    acc.Reload()
    return {t: [(e.step, e.value) for e in acc.Scalars(t)] for t in acc.Tags()["scalars"]}


def event_text_tags(run_dir: Path) -> list[str]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(run_dir), size_guidance={"tensors": 0})
    acc.Reload()
    return acc.Tags()["tensors"]


def write_config(tmp_path: Path, name: str, data: dict) -> Path:
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


TRPO_HOPPER = {
    "name": "t_trpo",
    "env": {"id": "Hopper-v5", "max_episode_steps": 100},
    "algo": {"name": "trpo", "policy_net": {"hidden_sizes": [16]}, "value_net": {"hidden_sizes": [16]},
             "value_epochs": 1},
    "exploration": {"kind": "none"},
    "workers": {"num_workers": 2, "envs_per_worker": 1, "cpus_per_worker": 0.5},
    "train": {"total_steps": 768, "steps_per_iteration": 256, "seed": 1},
    "checkpoint": {"every": 1, "keep": 2},
    "curriculum": {"kind": "fixed"},
}

DDPG_HOPPER = {
    "name": "t_ddpg",
    "env": {"id": "Hopper-v5", "max_episode_steps": 100},
    "algo": {"name": "ddpg", "actor_net": {"hidden_sizes": [16]}, "critic_net": {"hidden_sizes": [16]},
             "batch_size": 32, "buffer_size": 5000, "learning_starts": 64, "utd_ratio": 0.5},
    "exploration": {"kind": "ou"},
    "workers": {"num_workers": 2, "envs_per_worker": 1, "cpus_per_worker": 0.5},
    "train": {"total_steps": 320, "steps_per_iteration": 128, "chunk_steps": 32, "weight_sync_every": 2},
    "checkpoint": {"every": 1, "keep": 3, "save_replay_buffer": True},
}


#: Hopper's info has no climbing metrics (max height / distance come from the climb envs only).
HOPPER_TAGS = [t for t in tags.SCALAR_TAGS if t not in (tags.MAX_HEIGHT, tags.MAX_DISTANCE, tags.PROGRESS)]


def cli_train(cfg_path: Path, logdir: Path, run_name: str, *extra: str) -> int:
    return main(["train", str(cfg_path), "--logdir", str(logdir), "--no-progress",
                 "--set", f"logging.run_name={run_name}", *extra])


@pytest.mark.slow
def test_trpo_end_to_end_events_checkpoint_resume(ray_session, tmp_path):
    cfg = write_config(tmp_path, "trpo", TRPO_HOPPER)
    assert cli_train(cfg, tmp_path / "runs", "trpo") == 0
    run_dir = tmp_path / "runs" / "trpo"
    scalars = event_scalars(run_dir)
    for tag in HOPPER_TAGS:
        assert tag in scalars, f"missing TensorBoard tag {tag}"
    for metric in ("kl", "value_loss"):
        assert tags.loss_tag(metric) in scalars
    assert [s for s, _ in scalars[tags.ENV_STEPS_PER_SEC]] == [256, 512, 768]
    assert all(v > 0 for _, v in scalars[tags.ENV_STEPS_PER_SEC])
    assert scalars[tags.WORKERS_ALIVE][-1][1] == 2 and scalars[tags.WORKERS_RESTARTS][-1][1] == 0
    assert all(v <= 1.5 * 0.01 for _, v in scalars[tags.loss_tag("kl")])  # trust region held
    assert any("config" in t for t in event_text_tags(run_dir))
    ckpts = list_checkpoints(run_dir)
    assert [p.name for p in ckpts] == ["ckpt_000002.pt", "ckpt_000003.pt"]  # keep=2
    state = load_checkpoint(run_dir)
    assert state["counters"]["total_steps"] == 768 and state["counters"]["iteration"] == 3
    assert state["learner"]["algo"]["iterations"] == 3 and state["learner"]["version"] == 3
    assert state["config"]["algo"]["name"] == "trpo"
    assert len(state["workers"]) == 2
    # each worker's env and policy-noise generators, so a resume continues them
    assert all(len(st["rng"]["envs"]) == 1 and st["rng"]["policy"] for st in state["workers"])
    workers = json.loads((run_dir / "workers.json").read_text())
    assert len(workers["workers"]) == 2 and workers["learner_pid"] > 0

    # resume: counters, learner and curves continue in the same run folder
    assert main(["train", str(cfg), "--resume", str(run_dir), "--no-progress",
                 "--set", "train.total_steps=1280"]) == 0
    state = load_checkpoint(run_dir)
    assert state["counters"]["total_steps"] == 1280 and state["counters"]["iteration"] == 5
    assert state["counters"]["resumes"] == 1
    assert state["learner"]["algo"]["iterations"] == 5  # the learner continued, not restarted
    steps = [s for s, _ in event_scalars(run_dir)[tags.ENV_STEPS_PER_SEC]]
    assert steps == [256, 512, 768, 1024, 1280]
    # config.yaml is what the run uses now; the one the first part ran with is kept beside it
    (kept,) = run_dir.glob("config.until-*.yaml")
    assert yaml.safe_load(kept.read_text())["train"]["total_steps"] == 768
    assert yaml.safe_load((run_dir / "config.yaml").read_text())["train"]["total_steps"] == 1280
    # a resume with another env count cannot restore the env generators: it warns and goes on
    assert main(["train", str(cfg), "--resume", str(run_dir), "--no-progress",
                 "--set", "train.total_steps=1536", "--set", "workers.envs_per_worker=2"]) == 0
    state = load_checkpoint(run_dir)
    assert state["counters"]["total_steps"] == 1536 and state["counters"]["resumes"] == 2
    assert all(len(st["rng"]["envs"]) == 2 for st in state["workers"])
    # resuming an older checkpoint starts a branch: the newer checkpoint is set aside, not left to win
    older = run_dir / "checkpoints" / "ckpt_000005.pt"
    assert main(["train", str(cfg), "--resume", str(older), "--no-progress",
                 "--set", "train.total_steps=1536"]) == 0
    state = load_checkpoint(run_dir)  # the new branch's iteration 6 (1 env per worker again) ...
    assert state["counters"]["iteration"] == 6 and state["counters"]["resumes"] == 2
    assert all(len(st["rng"]["envs"]) == 1 for st in state["workers"])
    (aside,) = (run_dir / "checkpoints").glob("superseded-*")  # ... and the abandoned one's, kept
    assert all(len(st["rng"]["envs"]) == 2 for st in load_checkpoint(aside / "ckpt_000006.pt")["workers"])


@pytest.mark.slow
def test_ddpg_end_to_end_async_loop_replay_resume(ray_session, tmp_path):
    cfg = write_config(tmp_path, "ddpg", DDPG_HOPPER)
    assert cli_train(cfg, tmp_path / "runs", "ddpg") == 0
    run_dir = tmp_path / "runs" / "ddpg"
    scalars = event_scalars(run_dir)
    for tag in HOPPER_TAGS:
        assert tag in scalars, f"missing TensorBoard tag {tag}"
    assert tags.loss_tag("critic_loss") in scalars and "learner/grad_steps" in scalars
    assert tags.metric_tag("buffer_size") == "learner/buffer_size" and "losses/buffer_size" not in scalars
    # 320 steps in chunks of 32 steps x 1 env: exactly 10 chunks, iterations every 128 steps
    state = load_checkpoint(run_dir)
    assert state["counters"]["total_steps"] == 320
    assert state["counters"]["updates"] == 10
    replay = state["learner"]["algo"]["replay"]
    assert replay["size"] == 320 and replay["obs"].shape == (320, 11)  # save_replay_buffer: true
    assert state["learner"]["algo"]["counters"]["env_steps"] == 320
    # utd 0.5 once learning_starts=64 is reached: (320 - 64 + chunk rounding) / 2 gradient steps
    assert 100 <= state["learner"]["algo"]["counters"]["grad_steps"] <= 160
    assert all(st is not None and "exploration" in st for st in state["workers"])

    assert main(["train", str(cfg), "--resume", str(run_dir), "--no-progress",
                 "--set", "train.total_steps=448"]) == 0
    state = load_checkpoint(run_dir)
    assert state["counters"]["total_steps"] == 448 and state["counters"]["resumes"] == 1
    assert state["learner"]["algo"]["replay"]["size"] == 448  # the replay buffer came back and grew
    steps = [s for s, _ in event_scalars(run_dir)[tags.EPISODES]]
    assert steps == sorted(steps) and steps[-1] == 448


@pytest.mark.slow
def test_climb_env_run_and_eval_video(ray_session, tmp_path):
    data = {
        "name": "t_climb",
        "env": {"id": "climb/AntSlope-v0", "kwargs": {"course": "slope-9"}, "max_episode_steps": 40},
        "algo": {"name": "trpo", "policy_net": {"hidden_sizes": [16]}, "value_net": {"hidden_sizes": [16]},
                 "value_epochs": 1},
        "workers": {"num_workers": 1, "envs_per_worker": 2, "cpus_per_worker": 1.0},
        "train": {"total_steps": 320, "steps_per_iteration": 160},
        "checkpoint": {"every": 0},
        "logging": {"video_every": 2, "video_steps": 8, "eval_every": 1, "eval_episodes": 2},
        "curriculum": {"kind": "fixed", "fixed": {"level": {"slope_deg": 12.0}}},
    }
    cfg = write_config(tmp_path, "climb", data)
    assert cli_train(cfg, tmp_path / "runs", "climb") == 0
    run_dir = tmp_path / "runs" / "climb"
    scalars = event_scalars(run_dir)
    assert scalars[tags.CURRICULUM_LEVEL_MEAN][-1][1] == 12.0
    for tag in tags.SCALAR_TAGS:
        assert tag in scalars, f"missing TensorBoard tag {tag}"
    # eval_every: 1 -> deterministic evaluation curves at both iterations
    for tag in tags.EVAL_STAT_TAGS.values():
        assert [s for s, _ in scalars[tag]] == [160, 320], tag
        assert all(np.isfinite(v) for _, v in scalars[tag])
    assert all(1 <= v <= 40 for _, v in scalars[tags.EVAL_LENGTH])  # max_episode_steps: 40
    assert all(0.0 <= v <= 1.0 for _, v in scalars[tags.EVAL_SUCCESS_RATE])
    assert [p.name for p in list_checkpoints(run_dir)] == ["ckpt_000002.pt"]  # every: 0 -> only at the end
    videos = sorted((run_dir / "videos").glob("*.mp4"))  # video_every: 2 -> one training video
    assert len(videos) == 1 and _read_mp4(videos[0]).shape[0] == 8

    from cluster.runtime.evaluate import evaluate

    video = tmp_path / "eval.mp4"
    result = evaluate(run_dir, episodes=2, course="slope-18", video=video, seed=3)
    for key in ("mean_return", "max_height", "max_distance", "success_rate"):
        assert np.isfinite(result[key]), key
    assert result["episodes"] == 2 and result["course"] == "slope-18"
    frames = _read_mp4(video)
    assert frames.shape[0] == sum(e["length"] for e in result["per_episode"])  # both episodes, in turn
    assert frames.shape[-1] == 3 and frames.std() > 1.0  # not a blank image
    short = evaluate(run_dir, episodes=2, video=tmp_path / "short.mp4", video_frames=10,
                     level={"slope_deg": 27.0})
    assert _read_mp4(tmp_path / "short.mp4").shape[0] == 10 and short["level"] == {"slope_deg": 27.0}
    assert sum(result["ended_by"].values()) == 2 and set(result["ended_by"]) <= {
        "success", "stalled", "torso contact", "unhealthy", "unstable physics", "time limit", "terminated"}
    with pytest.raises(ValueError, match="course"):
        evaluate(run_dir, episodes=1, course="no-such-course")


def test_end_reason_names_the_climb_env_rule_that_ended_the_episode():
    import gymnasium

    from cluster.runtime.evaluate import end_reason, format_report

    env = gymnasium.make("climb/AntSlope-v0", course="flat", stall_steps=5, max_episode_steps=50)
    env.reset(seed=0)
    steps = 0
    while True:  # standing still: no progress
        _, _, terminated, truncated, info = env.step(np.zeros(env.action_space.shape))
        steps += 1
        if terminated or truncated:
            break
    assert (steps, end_reason(terminated, truncated, info)) == (5, "stalled")
    env = gymnasium.make("climb/AntSlope-v0", course="flat", max_episode_steps=3)
    env.reset(seed=0)
    for _ in range(3):
        _, _, terminated, truncated, info = env.step(np.zeros(env.action_space.shape))
    assert end_reason(terminated, truncated, info) == "time limit"
    assert end_reason(True, False, {"success": True, "stalled": True}) == "success"
    assert end_reason(True, False, {"healthy": False}) == "unhealthy"
    assert end_reason(True, False, {}) == "terminated" and end_reason(False, False, {}) == "cut"
    report = {"checkpoint": "c.pt", "episodes": 3, "course": None, "mean_return": 1.0, "std_return": 0.0,
              "mean_length": 5.0, "max_height": 0.5, "best_max_height": 0.6, "max_distance": 1.0,
              "best_max_distance": 1.2, "success_rate": 0.0, "ended_by": {"stalled": 2, "torso contact": 1}}
    assert "ended by       stalled 2, torso contact 1" in format_report(report)


def test_eval_course_override_is_the_preset_as_it_is():
    """``climb eval --course slope-27`` of a run trained with env.kwargs.slope_deg 9 evaluates 27 degrees."""
    from climb.env import ClimbAntEnv
    from cluster.runtime.evaluate import course_options

    env = ClimbAntEnv(course="slope-18", slope_deg=9.0, friction=0.8)
    env.reset(seed=0, options={"start_x": 1.0})
    env.reset(seed=0, options=course_options("slope-27"))
    assert env.course.name == "slope-27" and env.course.segments[1].angle_deg == 27.0
    assert env.course.friction == ClimbAntEnv(course="slope-27").course.friction
    assert env.data.qpos[0] == pytest.approx(env.course.spawn_x, abs=0.11)
    env.close()


def _read_mp4(path: Path) -> np.ndarray:
    import imageio.v2 as imageio

    reader = imageio.get_reader(path)
    try:  # iterate: list(reader) would pre-allocate for the reader's unknown (huge) length
        return np.stack([frame for frame in reader])
    finally:
        reader.close()


def test_bad_config_and_corrupted_checkpoint_are_clear_errors(ray_session, tmp_path, capsys):
    bad = dict(TRPO_HOPPER, workers={"num_workers": 0})
    assert main(["train", str(write_config(tmp_path, "bad", bad)), "--logdir", str(tmp_path)]) == 2
    assert "workers.num_workers" in capsys.readouterr().err
    unknown = dict(TRPO_HOPPER, trian={"total_steps": 5})
    assert main(["train", str(write_config(tmp_path, "unknown", unknown)), "--logdir", str(tmp_path)]) == 2
    assert "trian" in capsys.readouterr().err
    one_dim = dict(DDPG_HOPPER, env={"id": "Pendulum-v1"}, exploration={"kind": "polyrl"})
    assert main(["train", str(write_config(tmp_path, "one_dim", one_dim)), "--logdir", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "exploration.kind: 'polyrl' does not fit the action space of" in err
    assert "(a 1-dimensional box)" in err

    # a truncated checkpoint: resume and eval both refuse with a message that says so
    run_dir = tmp_path / "runs" / "trunc" / "checkpoints"
    run_dir.mkdir(parents=True)
    from cluster.outputs.checkpoint import save_checkpoint

    path = save_checkpoint(run_dir.parent, 1, {"counters": {"total_steps": 1}, "blob": np.zeros(10_000)})
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    cfg = write_config(tmp_path, "trpo", TRPO_HOPPER)
    assert main(["train", str(cfg), "--resume", str(path), "--no-progress"]) == 2
    assert "truncated" in capsys.readouterr().err
    assert main(["eval", str(path), "--episodes", "1"]) == 2
    assert "truncated" in capsys.readouterr().err
    foreign = tmp_path / "foreign.pt"
    torch.save({"weights": torch.zeros(3)}, foreign)
    assert main(["eval", str(foreign)]) == 2
    assert "foreign" in capsys.readouterr().err


def test_workers_that_cannot_fit_fail_before_any_actor(ray_session, tmp_path):
    from cluster.config.loader import config_from_dict
    from cluster.runtime.driver import train

    cfg = config_from_dict(dict(TRPO_HOPPER, workers={"num_workers": 3, "cpus_per_worker": 1.0},
                                train={"total_steps": 300, "steps_per_iteration": 150}))
    with pytest.raises(ValueError, match="workers.cpus_per_worker"):
        train(cfg, tmp_path / "run", progress=False)


def test_eval_level_overrides_drop_the_options_of_env_0s_rung():
    """``climb eval --level slope_deg=30`` of a run whose env 0 was on a ``{slope_deg: 33, groove_depth:
    0.2}`` rung evaluates 30 degrees with the ladder's own grooves; without overrides, the rung as it is."""
    from cluster.config.loader import config_from_dict, config_to_dict
    from cluster.runtime.evaluate import _saved_level
    from cluster.runtime.factory import make_run_curriculum

    ladder = [{"slope_deg": 30.0, "start_x": 2.0}, {"slope_deg": 33.0, "start_x": 2.0, "groove_depth": 0.2}]
    cfg = config_from_dict({"env": {"id": "climb/AntGroovedSlope-v0", "kwargs": {"course": "grooved-18"}},
                            "workers": {"num_workers": 1, "envs_per_worker": 2},
                            "curriculum": {"kind": "terrain_levels",
                                           "terrain_levels": {"levels": ladder, "initial_levels": 2}}})
    cur = make_run_curriculum(cfg)
    cur.update([{"env_id": 0, "level": ladder[0], "success": True, "progress": 1.0}], env_step=0)
    state = {"curriculum": cur.state_dict()}
    assert cur.level_for(0) == ladder[1]
    assert _saved_level(cfg, state) == ladder[1]
    assert _saved_level(cfg, state, rung_keys=False) == {"slope_deg": 33.0, "start_x": 2.0}
    # a spawn range that only the upper rung draws from is that rung's too
    spawn = [ladder[0], {**ladder[1], "start_x": [2.0, 10.5]}]
    cfg = config_from_dict({**config_to_dict(cfg), "curriculum": {
        "kind": "terrain_levels", "terrain_levels": {"levels": spawn, "initial_levels": 2}}})
    cur = make_run_curriculum(cfg)
    cur.update([{"env_id": 0, "level": spawn[0], "success": True, "progress": 1.0}], env_step=0)
    assert _saved_level(cfg, {"curriculum": cur.state_dict()}, rung_keys=False) == {"slope_deg": 33.0}
