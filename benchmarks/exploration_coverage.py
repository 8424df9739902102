"""What PolyRL changes is the exploration itself: state-space coverage of PolyRL, Gaussian and OU noise.

No learning: for each task, arm and seed, a freshly initialized DDPG actor (the same network for every arm
of a seed, as at the start of training) drives one env for ``--steps`` env steps under the arm's exploration,
exactly as the learning benchmark's workers do after their warm-up (``benchmarks.polyrl_sparse``, same
arm settings, imported from there). A fourth arm, ``uniform``, acts uniformly at random in the box (the
warm-up every arm of the learning benchmark starts with), for reference.

Per run (one env, episodes as the env ends them):

- ``cells``: distinct cells of a 0.1 m x 0.05 m grid over the torso's (x-displacement from the episode's
  start, height z) visited in all episodes: how much of the x-z plane the exploration reaches;
- ``rg_obs``: radius of gyration of an episode's visited observation vectors (PolyRL's own measure of
  spread, Amin et al. 2021), mean over episodes;
- ``max_x``: the episode's largest x-displacement, mean over episodes; ``reached``: fraction of episodes
  whose x-displacement passed the sparse task's threshold (the reward the learner could find);
- ``noise_rms``: RMS of (executed - policy action) in normalized action units, i.e. the action-noise scale
  each arm actually applied; ``exploratory``: fraction of steps the strategy flagged as exploratory.

Aggregated over seeds with rliable (IQM with 95% stratified-bootstrap intervals, :mod:`rl_stats`). Writes
``benchmarks/results/exploration_coverage.md`` and a PNG of the visited cells (seed 0) per task.

    OMP_NUM_THREADS=1 python -m benchmarks.exploration_coverage --tasks hopper halfcheetah \\
        walker2d --steps 20000 --seeds 0 1 2 3 4
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

from benchmarks.machine import machine
from benchmarks.polyrl_sparse import ARMS, TASKS, make_sparse
from benchmarks.report import RESULTS, header, parser, utc_now, write_report
from benchmarks.rl_stats import interval_estimates

REPS_COVERAGE = 2_000  # bootstrap repetitions per metric and arm (7 metrics x 5 arms x 3 tasks)
CELL = (0.1, 0.05)  # metres: x-displacement, height
#: the learning benchmark's arms, plus Gaussian noise at PolyRL's measured action-noise scale (its chains
#: stray about 0.3 normalized units from the policy action, three times the Gaussian arm's 0.1)
COVERAGE_ARMS = {**ARMS, "gaussian03": {"kind": "gaussian", "gaussian": {"sigma": 0.3}}}
METRICS = ("cells", "rg_obs", "max_x", "reached", "noise_rms", "exploratory", "length")


class TraceXZ(gym.Wrapper):
    """Appends the torso's (x-displacement, z) after every step (and reset) to ``self.trace``."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.trace: list[tuple[int, float, float]] = []  # (episode, x, z)
        self.episode = -1

    def reset(self, **kwargs):
        out = self.env.reset(**kwargs)
        self.episode += 1
        self.trace.append((self.episode, *self.env.torso_xz()))
        return out

    def step(self, action):
        out = self.env.step(action)
        self.trace.append((self.episode, *self.env.torso_xz()))
        return out


def radius_of_gyration(points: np.ndarray) -> float:
    """sqrt(mean |p - mean p|^2) of the rows of ``points``."""
    c = points - points.mean(axis=0, keepdims=True)
    return float(np.sqrt((c**2).sum(axis=1).mean()))


def run_one(spec: dict) -> dict:
    import torch

    torch.set_num_threads(1)
    from algos.collector import Collector
    from algos.config import DDPGConfig, ExplorationConfig, NetConfig
    from algos.ddpg import DDPG
    from algos.exploration import make_exploration

    traced: list[TraceXZ] = []

    def make_env():
        env = TraceXZ(make_sparse(spec["task"]))
        traced.append(env)
        return env

    probe = make_sparse(spec["task"])
    low, high = probe.action_space.low, probe.action_space.high
    obs_dim = int(np.prod(probe.observation_space.shape))
    probe.close()
    net = NetConfig(hidden_sizes=(64, 64), activation="relu", orthogonal_init=False)
    algo = DDPG(obs_dim, len(low), low, high, DDPGConfig(actor_net=net, critic_net=net), seed=spec["seed"])
    arm = spec["arm"]
    if arm == "uniform":
        ecfg = ExplorationConfig(kind="none", warmup_steps=spec["steps"] + 1)
    else:
        ex = COVERAGE_ARMS[arm]
        sections = {name: cls(**ex[name]) for name, cls in ExplorationConfig.SECTIONS.items() if name in ex}
        ecfg = ExplorationConfig(kind=ex["kind"], warmup_steps=0, **sections)
    expl = make_exploration(ecfg, 1, low, high, seed=spec["seed"])
    col = Collector([make_env], algo.make_policy(), expl, seed=spec["seed"])
    t0 = time.perf_counter()
    obs, noise, explo, ends, episodes = [], [], [], [], []
    half = (high - low) / 2
    done = 0
    while done < spec["steps"]:
        n = min(1000, spec["steps"] - done)
        batch, eps = col.collect(n)
        obs.append(batch.obs[:, 0])
        noise.append((batch.actions[:, 0] - batch.raw_actions[:, 0]) / half)
        explo.append(batch.exploratory[:, 0])
        ends.append(batch.terminated[:, 0] | batch.truncated[:, 0])
        episodes += eps
        done += n
    wall = time.perf_counter() - t0
    obs_all = np.concatenate(obs)
    ends_all = np.concatenate(ends)
    ep_ids = np.concatenate([[0], np.cumsum(ends_all[:-1])])  # the episode of each acted-on observation
    xz = np.array(traced[0].trace)[:, 1:]  # every reset and every step
    cells = {(int(np.floor(x / CELL[0])), int(np.floor(z / CELL[1]))) for x, z in xz}
    rgs = [radius_of_gyration(obs_all[ep_ids == e]) for e in np.unique(ep_ids) if np.sum(ep_ids == e) >= 2]
    finished = episodes or [{"max_x_displacement": float(xz[:, 0].max()), "success": 0.0, "length": len(xz)}]
    out = {
        "task": spec["task"], "arm": arm, "seed": spec["seed"], "steps": int(obs_all.shape[0]),
        "episodes": len(episodes), "wall_s": wall,
        "cells": len(cells),
        "rg_obs": float(np.mean(rgs)),
        "max_x": float(np.mean([e["max_x_displacement"] for e in finished])),
        "reached": float(np.mean([e["success"] for e in finished])),
        "noise_rms": float(np.sqrt(np.mean(np.concatenate(noise) ** 2))),
        "exploratory": float(np.mean(np.concatenate(explo))),
        "length": float(np.mean([e["length"] for e in finished])),
    }
    if spec["seed"] == spec["picture_seed"]:
        out["cells_list"] = sorted(cells)
    raw = RESULTS / "raw"
    raw.mkdir(parents=True, exist_ok=True)
    (raw / f"coverage_{spec['task']}_{arm}_seed{spec['seed']}.json").write_text(json.dumps(out))
    return out


def picture(path: Path, task: str, runs: list[dict], arms: list[str]) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(arms), figsize=(3.2 * len(arms), 3), sharex=True, sharey=True)
    for ax, arm in zip(np.atleast_1d(axes), arms, strict=True):
        r = next((r for r in runs if r["arm"] == arm and "cells_list" in r), None)
        if r is None:
            continue
        c = np.array(r["cells_list"], dtype=float)
        ax.scatter(c[:, 0] * CELL[0], c[:, 1] * CELL[1], s=3, marker="s")
        ax.axvline(TASKS[task].threshold, color="k", lw=0.8, ls="--")
        ax.set_title(f"{arm}: {len(c)} cells")
        ax.set_xlabel("x-displacement (m)")
    np.atleast_1d(axes)[0].set_ylabel("torso height z (m)")
    fig.suptitle(f"{TASKS[task].env_id}: x-z cells visited, seed {runs[0]['seed'] if runs else 0} "
                 "(dashed: sparse threshold)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def task_lines(task: str, tr: list[dict], arms: list[str], picture_seed: int) -> list[str]:
    """One task's section: the IQM of every metric per arm, PolyRL's ratios, the cells of ``picture_seed``."""
    t = TASKS[task]
    lines = [f"## {t.env_id} (sparse threshold {t.threshold} m)", "",
             "| arm | " + " | ".join(METRICS) + " |", "|---|" + "---|" * len(METRICS)]
    est = {m: interval_estimates({a: [r[m] for r in tr if r["arm"] == a] for a in arms},
                                 reps=REPS_COVERAGE) for m in METRICS}
    for a in arms:
        cells = []
        for m in METRICS:
            p, lo, hi = est[m][a]["iqm"]
            f = ".0f" if m in ("cells", "length") else ".3f"
            cells.append(f"{p:{f}} [{lo:{f}}, {hi:{f}}]")
        lines.append(f"| {a} | " + " | ".join(cells) + " |")
    lines.append("")
    for other in ("gaussian", "ou"):
        if "polyrl" in arms and other in arms:
            ratios = []
            for m in ("cells", "rg_obs", "max_x", "reached"):
                p, q = est[m]["polyrl"]["iqm"][0], est[m][other]["iqm"][0]
                # a ratio to a value near zero (an arm that barely moved) says nothing
                ratios.append(f"{m} {p / q:.2f}x" if q >= 0.01 else f"{m} n/a ({other} {q:.3f})")
            lines.append(f"- polyrl / {other} (IQM): " + ", ".join(ratios))
    png = picture(RESULTS / f"exploration_coverage_{task}.png", task,
                  [r for r in tr if r["seed"] == picture_seed], arms)
    return lines + ["", f"![cells]({png.name})", ""]


def report(runs: list[dict], args, before: dict, started: str) -> list[str]:
    arms = [a for a in args.arms if any(r["arm"] == a for r in runs)]
    lines = header("Exploration coverage: PolyRL, Gaussian and OU noise (and uniform actions), no learning",
                   __file__, env=("OMP_NUM_THREADS",), packages=("gymnasium", "rliable"), before=before,
                   after=machine(), started=started)
    lines += [
        "Written by `python -m benchmarks.exploration_coverage` (do not edit by hand; what each number means "
        "is in its docstring)"
        + (", rebuilt from the raw runs `benchmarks/results/raw/coverage_<task>_<arm>_seed<N>.json`, which "
           "the same command without `--summarize-only` wrote" if args.summarize_only else "") + ".",
        "",
        f"- per run: {args.steps} env steps of one env, a fresh 64-64 relu DDPG actor per seed (the same for "
        f"every arm of a seed); seeds {args.seeds}; x-z grid {CELL[0]} m x {CELL[1]} m",
        "- arms (gaussian, ou, polyrl as in the learning benchmark): " + "; ".join(
            f"{a}: " + ", ".join(f"{k}={v}" for k, v in COVERAGE_ARMS[a][COVERAGE_ARMS[a]["kind"]].items())
            for a in arms if a in COVERAGE_ARMS)
        + ("; uniform: actions uniform in the box (not flagged as exploratory)" if "uniform" in arms else ""),
        f"- aggregate: IQM over seeds with 95% stratified-bootstrap intervals (rliable, {REPS_COVERAGE} "
        "repetitions)",
        "",
    ]
    for task in args.tasks:
        tr = [r for r in runs if r["task"] == task]
        if tr:
            lines += task_lines(task, tr, arms, args.seeds[0])
    lines += [
        "## Every run", "",
        "| task | arm | seed | steps | episodes | " + " | ".join(METRICS) + " | wall s |",
        "|---|---|---:|---:|---:|" + "---:|" * (len(METRICS) + 1),
    ]
    for r in runs:
        lines.append(f"| {r['task']} | {r['arm']} | {r['seed']} | {r['steps']} | {r['episodes']} | "
                     + " | ".join(f"{r[m]:.3f}" if isinstance(r[m], float) else str(r[m]) for m in METRICS)
                     + f" | {r['wall_s']:.0f} |")
    lines += [
        "",
        "Reading guide: the untrained actor's own actions are nearly constant, so what differs between arms "
        "is the exploration. An arm whose `noise_rms` is larger moves the body more for that reason alone; "
        "compare coverage at similar `noise_rms`, and read the learning benchmark for whether the coverage "
        "pays.",
    ]
    return lines


def main() -> None:
    p = parser(__doc__)
    p.add_argument("--tasks", nargs="+", choices=sorted(TASKS), default=["hopper", "halfcheetah", "walker2d"])
    p.add_argument("--arms", nargs="+", choices=["uniform", *sorted(COVERAGE_ARMS)],
                   default=["uniform", "gaussian", "gaussian03", "ou", "polyrl"])
    p.add_argument("--steps", type=int, default=20_000)
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    p.add_argument("--procs", type=int, default=2)
    p.add_argument("--summarize-only", action="store_true", help="rebuild the report from the raw JSON files")
    args = p.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    before = machine()
    started = utc_now()
    specs = [{"task": t, "arm": a, "seed": s, "steps": args.steps, "picture_seed": args.seeds[0]}
             for t in args.tasks for s in args.seeds for a in args.arms]
    if args.summarize_only:
        files = [RESULTS / "raw" / f"coverage_{sp['task']}_{sp['arm']}_seed{sp['seed']}.json" for sp in specs]
        runs = [json.loads(f.read_text()) for f in files if f.exists()]
    else:
        with mp.get_context("spawn").Pool(args.procs) as pool:
            runs = pool.map(run_one, specs, chunksize=1)
    print(write_report(RESULTS / "exploration_coverage.md", report(runs, args, before, started), echo=False))


if __name__ == "__main__":
    main()
