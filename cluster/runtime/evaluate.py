"""Evaluate a trained policy from a checkpoint: climbing statistics and an mp4 a person can watch.

``climb eval RUN_OR_CHECKPOINT --episodes 5 --course steep_slope --video out.mp4`` calls
:func:`evaluate`, which

1. loads the checkpoint safely (``cluster.outputs.checkpoint.load_checkpoint``: ``weights_only=True``),
2. rebuilds the experiment config stored in it and the algorithm, loads its state and takes the same
   policy weights a rollout worker would receive (``algo.policy_weights()``: actor + normalizer),
3. runs ``episodes`` deterministic episodes (the policy mean / the deterministic actor, no exploration)
   on the run's environment, at the curriculum level stored in the checkpoint unless ``course`` overrides,
4. optionally renders them (``render_mode="rgb_array"``; headless through ``MUJOCO_GL=egl``) to an mp4.

Climbing statistics come from the env's ``info`` (climb envs: ``max_height``, ``max_distance``,
``success``; the thesis, section 4.8). For other envs (Hopper, Ant-v5) the height is the torso z and the
distance the ``x_position`` reported in ``info``, where available, and success is reported as NaN.
"""

from __future__ import annotations

import math
import os
import warnings
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from algos import seeding
from climb.courses import get_course
from cluster.config.loader import config_from_dict
from cluster.outputs import tags
from cluster.outputs.checkpoint import CheckpointError, latest_checkpoint, load_checkpoint
from cluster.outputs.video import write_mp4
from cluster.runtime.factory import (
    env_spaces,
    learner_spec,
    make_algorithm,
    make_env,
    make_run_curriculum,
    make_worker_policy,
)
from curricula.base import level_names, level_value

#: Frame size of the videos: small enough to render quickly with software EGL, big enough to watch.
VIDEO_WIDTH, VIDEO_HEIGHT = 480, 360
#: Upper bound on rendered frames per evaluation video (about 100 s at 20 fps).
MAX_VIDEO_FRAMES = 2000


def _policy_from_weights(cfg, weights: dict):
    """The worker-side policy of the run's algorithm with ``weights`` loaded."""
    spaces = env_spaces(cfg.env.id, dict(cfg.env.kwargs))
    return make_worker_policy(cfg.algo.name, cfg.algo.config, spaces, weights=weights)


def _make_eval_env(cfg, render: bool, width: int = VIDEO_WIDTH, height: int = VIDEO_HEIGHT):
    os.environ.setdefault("MUJOCO_GL", "egl")
    extra: dict[str, Any] = {}
    if render:
        extra = {"render_mode": "rgb_array", "width": width, "height": height}
    return make_env(cfg.env, **extra)


def _episode_metrics(info: dict, env) -> tuple[float, float]:
    """(height, distance) now: the climb env's running maxima, else torso z and x position."""
    if "max_height" in info and "max_distance" in info:
        return float(info["max_height"]), float(info["max_distance"])
    height = float("nan")
    data = getattr(env.unwrapped, "data", None)
    if data is not None:
        try:  # Ant and Hopper both name their main body "torso"
            height = float(data.body("torso").xpos[2])
        except (KeyError, TypeError, AttributeError):
            pass
    distance = float(info.get("x_position", float("nan")))
    return height, distance


def course_options(course: str) -> dict[str, Any]:
    """Reset options that put a climb env on preset ``course`` as it is (``climb eval --course``).

    Reset options stay in force and overlay the env's constructor arguments, so the run's ``slope_deg``,
    ``friction`` or ``start_x`` (from ``env.kwargs`` or its curriculum level) are cleared explicitly.
    """
    return {"course": course, "slope_deg": None, "friction": None, "start_x": None}


def run_episodes(cfg, policy, episodes: int, seed: int, reset_options: dict | None = None,
                 render: bool = False, max_frames: int = MAX_VIDEO_FRAMES, max_steps: int | None = None,
                 render_episodes: int = 1,
                 width: int = VIDEO_WIDTH, height: int = VIDEO_HEIGHT,
                 ) -> tuple[list[dict], np.ndarray | None]:
    """Run deterministic episodes; returns per-episode stats and the rendered frames (T, H, W, 3) or None.

    Episode ``e`` is reset with ``seed + e``. ``max_steps`` cuts every episode (videos during training).
    With ``render``, only the first ``render_episodes`` episodes are rendered: headless software rendering
    costs about 0.1 s per frame, far more than the physics.
    """
    env = _make_eval_env(cfg, render, width, height)
    frames: list[np.ndarray] = []
    stats: list[dict] = []
    try:
        for e in range(episodes):
            obs, info = env.reset(seed=seed + e, options=reset_options or None)
            ret, length = 0.0, 0
            best_h, best_d = -math.inf, -math.inf
            success = float("nan")
            done = False
            while not done:
                if render and e < render_episodes and len(frames) < max_frames:
                    frames.append(np.asarray(env.render(), dtype=np.uint8))
                action = policy.act(np.asarray(obs, np.float32).reshape(1, -1), deterministic=True)[0]
                obs, reward, terminated, truncated, info = env.step(action)
                ret += float(reward)
                length += 1
                h, d = _episode_metrics(info, env)
                best_h = max(best_h, h) if math.isfinite(h) else best_h
                best_d = max(best_d, d) if math.isfinite(d) else best_d
                if "success" in info:
                    success = float(bool(info["success"]))
                done = terminated or truncated or (max_steps is not None and length >= max_steps)
            stats.append({
                "ended_by": end_reason(terminated, truncated, info),
                "return": ret, "length": length,
                "max_height": best_h if math.isfinite(best_h) else float("nan"),
                "max_distance": best_d if math.isfinite(best_d) else float("nan"),
                "progress": float(info.get("progress", float("nan"))),
                "success": success, "unstable": bool(info.get("unstable", False)),
            })
    finally:
        env.close()
    return stats, (np.stack(frames) if frames else None)


def end_reason(terminated: bool, truncated: bool, info: dict) -> str:
    """Why an episode ended, from its last step: the climb env's termination rules (``climb.env``) by
    name, ``"time limit"`` (truncation), ``"terminated"`` (another env's termination) or ``"cut"``."""
    if terminated:
        for key, reason in (("success", "success"), ("unstable", "unstable physics"), ("stalled", "stalled"),
                            ("torso_contact", "torso contact")):
            if info.get(key):
                return reason
        return "unhealthy" if info.get("healthy") is False else "terminated"
    return "time limit" if truncated else "cut"


def _nanmean(values: list[float]) -> float:
    arr = np.asarray(values, dtype=np.float64)
    arr = arr[np.isfinite(arr)]
    return float(arr.mean()) if arr.size else float("nan")


def load_policy(path: str | Path):
    """``(cfg, policy, state)`` from a checkpoint file or run folder (its newest checkpoint)."""
    state = load_checkpoint(path)
    if "config" not in state or "learner" not in state:
        raise CheckpointError(f"{path}: not a training checkpoint (needs 'config' and 'learner' entries)")
    cfg = config_from_dict(state["config"])
    algo = make_algorithm(learner_spec(cfg, env_spaces(cfg.env.id, dict(cfg.env.kwargs))), device="cpu")
    algo.load_state_dict(state["learner"]["algo"])
    return cfg, _policy_from_weights(cfg, algo.policy_weights()), state


def evaluate(path: str | Path, episodes: int = 5, course: str | None = None, video: str | Path | None = None,
             seed: int = 0, level: dict[str, Any] | None = None,
             video_frames: int = MAX_VIDEO_FRAMES) -> dict:
    """Evaluate the policy of a checkpoint.

    Args:
        path: checkpoint file (``run/checkpoints/ckpt_000010.pt``) or run folder (newest checkpoint).
        episodes: number of deterministic episodes, >= 1.
        course: climb course preset (``climb.courses.PRESETS``) or variant of the family
            (``variant-<angle>-<seed>``, :func:`climb.courses.course_variant`) to evaluate on instead of the
            run's own course/level; only for ``climb/...`` envs.
        video: mp4 path; when given, the episodes are rendered into it one after the other, up to
            ``video_frames`` frames (all episodes count for the statistics).
        seed: episode ``e`` is reset with ``seed + e``.
        level: reset options laid over the level (e.g. ``{"slope_deg": 36.0}``: the steepest slope this
            policy climbs is found by evaluating at each); laid over the options that all the curriculum's
            levels set, without those of env 0's rung only (e.g. a ``groove_depth`` that one level adds).
        video_frames: length of the video in frames (20 per second of simulated time for the Ant).

    Returns:
        ``{"episodes", "mean_return", "std_return", "mean_length", "max_height" (mean of the episodes'
        maxima), "best_max_height", "max_distance" (mean), "best_max_distance", "success_rate",
        "unstable_episodes", "ended_by" (``{reason: episodes}``, :func:`end_reason`), "video" (path or
        None), "checkpoint", "course", "per_episode"}``.
    """
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes: {episodes!r} is outside [1, inf)")
    cfg, policy, state = load_policy(path)
    options = course_options(course) if course is not None else _saved_level(cfg, state, rung_keys=not level)
    options = {**options, **(level or {})}
    if course is not None:
        if not cfg.env.id.startswith("climb/"):
            raise ValueError(f"course: {course!r} needs a climb/... env, but the run trained on {cfg.env.id}")
        try:
            get_course(course)
        except ValueError as err:
            raise ValueError(f"course: {err}") from None
    per_episode, frames = run_episodes(cfg, policy, episodes, seed, options, render=video is not None,
                                       max_frames=video_frames, render_episodes=episodes)
    video_path = None
    if video is not None and frames is not None:
        env = _make_eval_env(cfg, render=False)
        fps = float(env.metadata.get("render_fps") or round(1.0 / env.unwrapped.dt))
        env.close()
        video_path = str(write_mp4(frames, video, fps))
    ckpt = Path(path)
    if ckpt.is_dir():
        ckpt = latest_checkpoint(ckpt) or ckpt
    return {"episodes": episodes, **_summarise(per_episode), "video": video_path, "checkpoint": str(ckpt),
            "course": course, "level": options, "per_episode": per_episode}


def _saved_level(cfg, state: dict, rung_keys: bool = True) -> dict[str, Any]:
    """The level the checkpoint's curriculum hands env 0 (the config's first level if it does not load).

    ``rung_keys`` False keeps only the options that every level of the curriculum sets to the same value
    (e.g. ``start_x: 2.0``) and the curriculum's value key (``slope_deg``): the base that ``--level``
    overrides are laid over, so that ``--level slope_deg=30`` of a run whose env 0 was on a ``{slope_deg:
    33, groove_depth: 0.2}`` rung is the ladder's 30 degrees with its own grooves, not 30 degrees with the
    rung's; and a spawn or terrain range that only some rungs draw from is not drawn."""
    curriculum = make_run_curriculum(cfg)
    try:
        curriculum.load_state_dict(state["curriculum"])
    except (KeyError, ValueError) as err:
        warnings.warn(f"the checkpoint's curriculum state does not load ({err}); evaluating at the config's "
                      "starting level", stacklevel=3)
    level = curriculum.level_for(0)
    if not rung_keys:
        ladder = curriculum.all_levels()
        level = {k: v for k, v in level.items()
                 if k == cfg.curriculum.value_key or all(k in lv and lv[k] == v for lv in ladder)}
    return level


def _best(values: list[float]) -> float:
    return float(np.nanmax(values)) if any(math.isfinite(v) for v in values) else float("nan")


def _summarise(per_episode: list[dict]) -> dict[str, float]:
    returns = [e["return"] for e in per_episode]
    heights = [e["max_height"] for e in per_episode]
    distances = [e["max_distance"] for e in per_episode]
    return {
        "mean_return": float(np.mean(returns)),
        "std_return": float(np.std(returns)),
        "mean_length": float(np.mean([e["length"] for e in per_episode])),
        "max_height": _nanmean(heights),
        "best_max_height": _best(heights),
        "max_distance": _nanmean(distances),
        "best_max_distance": _best(distances),
        "success_rate": _nanmean([e["success"] for e in per_episode]),
        "unstable_episodes": int(sum(e["unstable"] for e in per_episode)),
        "ended_by": dict(Counter(e["ended_by"] for e in per_episode).most_common()),
    }


def eval_seed(seed: int) -> int:
    """Reset seed of the first evaluation episode (episode e: ``+ e``): a named stream of ``train.seed``,
    far from every training env's seed (``algos.seeding``)."""
    return seeding.int_seed(seed, seeding.EVALUATION)


def evaluate_weights(cfg, weights: dict, episodes: int, level: dict | None = None) -> dict[str, float]:
    """Means over ``episodes`` deterministic episodes of ``weights`` (the driver's periodic evaluation).

    Keys: ``return``, ``length``, ``max_height``, ``max_distance`` and, for envs that report it,
    ``success`` (NaN entries are left out of each mean; a key whose values are all NaN is omitted).
    """
    policy = _policy_from_weights(cfg, weights)
    stats, _ = run_episodes(cfg, policy, episodes, eval_seed(cfg.train.seed), level)
    out = {}
    for key in ("return", "length", "max_height", "max_distance", "progress", "success"):
        value = _nanmean([float(s[key]) for s in stats])
        if math.isfinite(value):
            out[key] = value
    return out


def evaluate_levels(cfg, weights: dict, episodes: int, levels: list[dict]) -> dict[str, Any]:
    """:func:`evaluate_weights` at each of ``levels`` (the curriculum's evaluation levels).

    Returns ``{"levels": [(level, means), ...], "mean": means over all levels' episodes weighted
    equally per level}``.
    """
    per_level = [(dict(level), evaluate_weights(cfg, weights, episodes, level or None)) for level in levels]
    keys = {k for _, means in per_level for k in means}
    mean = {k: _nanmean([m[k] for _, m in per_level if k in m]) for k in sorted(keys)}
    return {"levels": per_level, "mean": mean}


def eval_scalars(result: dict[str, Any], value_key: str) -> dict[str, float]:
    """TensorBoard scalars of :func:`evaluate_levels`: the means under ``eval/<stat>``, with several levels
    also each level's under ``eval/<stat>/<name>`` (its value, and what tells it from another level of
    that value: ``curricula.base.level_names``) and the highest level climbed (success >= 0.5)."""
    out = {tags.EVAL_STAT_TAGS[k]: v for k, v in result["mean"].items()}
    if len(result["levels"]) > 1:
        names = level_names([level for level, _ in result["levels"]], value_key)
        for (_, means), name in zip(result["levels"], names, strict=True):
            out.update({tags.eval_level_tag(k, name): v for k, v in means.items()})
    climbed = [level_value(level, value_key) for level, means in result["levels"]
               if means.get("success", 0.0) >= 0.5]
    if climbed:
        out[tags.EVAL_MAX_LEVEL_CLIMBED] = max(climbed)
    return out


def climbed_levels(result: dict[str, Any], value_key: str) -> list[str]:
    """Names (``curricula.base.level_names``) of the levels of :func:`evaluate_levels`' result whose episodes
    reached the top in at least half of the cases, in the curriculum's order."""
    levels = [level for level, _ in result["levels"]]
    names = level_names(levels, value_key) if levels else []
    return [name for (_, means), name in zip(result["levels"], names, strict=True)
            if means.get("success", 0.0) >= 0.5]


def record_policy_video(cfg, weights: dict, steps: int, seed: int, level: dict | None = None,
                        width: int = 320, height: int = 240) -> np.ndarray | None:
    """Frames (T, H, W, 3) of one deterministic rollout of ``weights``, for the driver's periodic videos."""
    policy = _policy_from_weights(cfg, weights)
    _, frames = run_episodes(cfg, policy, 1, seed, level, render=True, max_frames=steps, max_steps=steps,
                             width=width, height=height)
    return frames


def format_report(result: dict) -> str:
    """Human-readable lines for ``climb eval``."""
    lines = [
        f"checkpoint     {result['checkpoint']}",
        f"episodes       {result['episodes']}"
        + (f" on course {result['course']}" if result["course"] else "")
        + (f" at level {result['level']}" if result.get("level") else ""),
        f"mean return    {result['mean_return']:.2f} (std {result['std_return']:.2f}, "
        f"mean length {result['mean_length']:.0f})",
        f"max height     {result['max_height']:.3f} m (best {result['best_max_height']:.3f})",
        f"max distance   {result['max_distance']:.3f} m (best {result['best_max_distance']:.3f})",
        f"success rate   {result['success_rate']:.2f}",
    ]
    if result.get("ended_by"):
        lines.append("ended by       " + ", ".join(f"{why} {n}" for why, n in result["ended_by"].items()))
    if result.get("unstable_episodes"):
        lines.append(f"unstable       {result['unstable_episodes']} episode(s) ended by unstable physics")
    if result.get("video"):
        lines.append(f"video          {result['video']}")
    return "\n".join(lines)
