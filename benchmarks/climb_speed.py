"""The climbing experiment's speed against what the cores give its own env driven by a trained policy.

Random actions are no ceiling for the climb (the Ant falls and resets within tens of steps; a climbing Ant
makes the contacts that cost), so the ceiling here is the env driven by the committed policy. For each
level asked for (``--levels``, slope degrees: the headline ladder's rung at that angle), interleaved in
one run:

* **ceiling**: ``workers.num_workers`` processes, each stepping ``workers.envs_per_worker`` envs of the
  checkpoint's config at that level with the checkpoint's stochastic policy (one batched forward per step,
  as a worker does), in a plain loop: no Ray, no learner;
* **ours**: ``climb train`` of the checkpoint's config resumed from it into a temporary copy
  (``--resume CKPT --copy-to TMP``) with the curriculum fixed at that level, for ``--iterations``
  iterations, evaluation off; its per-iteration ``perf/env_steps_per_sec`` (median over the iterations
  after the first), ``perf/learner_cpu_share`` and the split of the iteration (collection, learner,
  value fit) from the run's own ``perf/`` scalars;
* **ours + eval** (at the last level only): the same with ``logging.eval_every`` = ``--eval-every``,
  ``logging.eval_episodes`` as configured: what the periodic evaluation costs (its share of the wall time,
  and ``perf/eval_cpu_share``).

``--drift RUN`` (repeatable) adds, for a finished long run, the median iteration time at each level band of
its first and last 20% of iterations (from its event files): a long run as fast as a short one at the same
level shows a ratio near 1.

    OMP_NUM_THREADS=1 python -m benchmarks.climb_speed \\
        benchmarks/results/grooved_headline/curriculum_coarse_resumed/checkpoints/ckpt_001108.pt \\
        --levels 0 25 36 --iterations 8 --out benchmarks/results/climb_speed.md

Goal (the speed issue): ours >= 0.85 of the ceiling at every level, evaluation on; the learner <= 10% of
the iteration's CPU seconds; the evaluation <= 5% of the wall time.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

from benchmarks.machine import machine  # noqa: E402
from benchmarks.report import ROOT, header, parser, write_report  # noqa: E402

GOAL_RATIO, GOAL_LEARNER, GOAL_EVAL = 0.85, 0.10, 0.05


# ------------------------------------------------------------------------------------------------
# levels
# ------------------------------------------------------------------------------------------------
def rung(cfg, slope: float) -> dict:
    """The curriculum rung of ``cfg`` at ``slope`` degrees (the lowest rung at or above it), whole."""
    from cluster.runtime.factory import make_run_curriculum

    levels = make_run_curriculum(cfg).all_levels()
    at = [lv for lv in levels if float(lv.get("slope_deg", 0.0)) >= slope - 1e-9]
    level = dict(at[0] if at else levels[-1])
    level["slope_deg"] = float(slope)
    return level


# ------------------------------------------------------------------------------------------------
# the ceiling: policy-driven envs in plain processes
# ------------------------------------------------------------------------------------------------
def _policy_worker(ckpt: str, level: dict, steps: int, seed: int, start, out) -> None:
    os.environ["OMP_NUM_THREADS"] = "1"
    import numpy as np
    import torch

    torch.set_num_threads(1)
    from cluster.runtime.evaluate import load_policy
    from cluster.runtime.factory import make_env

    cfg, policy, _ = load_policy(ckpt)
    policy.seed(seed)
    envs = [make_env(cfg.env) for _ in range(cfg.workers.envs_per_worker)]
    obs = np.stack([e.reset(seed=seed + k, options=level)[0] for k, e in enumerate(envs)]).astype(np.float32)
    start.wait()
    t0 = time.perf_counter()
    for _ in range(steps):
        actions, _ = policy.sample(obs)
        for k, e in enumerate(envs):
            o, _, term, trunc, _ = e.step(actions[k])
            obs[k] = e.reset()[0] if term or trunc else o
    out.put(time.perf_counter() - t0)


def ceiling(ckpt: str, cfg, level: dict, steps: int) -> dict:
    ctx = mp.get_context("spawn")
    n = cfg.workers.num_workers
    start, out = ctx.Barrier(n + 1), ctx.Queue()
    procs = [ctx.Process(target=_policy_worker, args=(ckpt, level, steps, 1000 * i, start, out))
             for i in range(n)]
    for p in procs:
        p.start()
    start.wait()
    times = [out.get() for _ in procs]
    for p in procs:
        p.join()
    total = n * cfg.workers.envs_per_worker * steps
    return {"sps": total / max(times), "loop_s": max(times)}


# ------------------------------------------------------------------------------------------------
# ours: the run itself, resumed at a fixed level
# ------------------------------------------------------------------------------------------------
def scalars(run_dir: Path) -> dict[str, list[float]]:
    from cluster.outputs.tb import read_scalars

    return {tag: [v for _, v in pts] for tag, pts in read_scalars(run_dir).items()}


def ours(ckpt: str, cfg, done_steps: int, level: dict, iterations: int, eval_every: int) -> dict:
    spi = cfg.train.steps_per_iteration
    with tempfile.TemporaryDirectory(prefix="climb_speed_") as tmp:
        run_dir = Path(tmp) / "run"
        sets = {"curriculum.kind": "fixed", "curriculum.fixed.level": json.dumps(level),
                "train.total_steps": str(done_steps + iterations * spi),
                "logging.eval_every": str(eval_every),
                "checkpoint.every": "0", "logging.video_every": "0"}
        climb = Path(sys.executable).parent / "climb"
        cmd = [str(climb), "train", str(_config_of(ckpt)), "--resume", ckpt, "--copy-to", str(run_dir),
               "--no-progress"]
        for k, v in sets.items():
            cmd += ["--set", f"{k}={v}"]
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        if proc.returncode != 0:
            raise SystemExit(f"climb train failed ({proc.returncode}):\n{proc.stderr[-3000:]}")
        s = scalars(run_dir)
    new = slice(-iterations, None)  # the steps of this resume (the copied event files hold the run's own)
    it = s["perf/iteration_sec"][new][1:] or s["perf/iteration_sec"][new]
    out = {"sps": statistics.median(s["perf/env_steps_per_sec"][new][1:] or s["perf/env_steps_per_sec"][new]),
           "iteration_s": statistics.median(it), "wall_s": wall}
    for key, tag in (("learner_share", "perf/learner_cpu_share"), ("collect_s", "perf/collect_sec"),
                     ("learner_step_s", "perf/learner_step_sec"), ("value_fit_s", "perf/value_fit_sec"),
                     ("steal", "perf/host_steal"), ("busy", "perf/host_busy")):
        vals = s.get(tag, [])[new][1:]
        out[key] = statistics.median(vals) if vals else float("nan")
    evals = s.get("perf/eval_sec", [])
    out["evals"] = len(evals)
    out["eval_s"] = statistics.median(evals) if evals else 0.0
    out["eval_cpu_share"] = s["perf/eval_cpu_share"][-1] if s.get("perf/eval_cpu_share") else 0.0
    out["sum_iteration_s"] = float(sum(s["perf/iteration_sec"][new]))
    return out


def _config_of(ckpt: str) -> Path:
    """The run folder's config.yaml (the run a checkpoint belongs to)."""
    path = Path(ckpt).resolve()
    folder = path.parent.parent if path.parent.name == "checkpoints" else path.parent
    return folder / "config.yaml"


# ------------------------------------------------------------------------------------------------
# drift: a long run's early and late iterations at the same level
# ------------------------------------------------------------------------------------------------
def drift(run_dir: str, band: float = 5.0) -> list[tuple[float, float, float, int, int]]:
    """(level band, median iteration s in the first half of the run, in the second, n first, n second):
    the level bands (of ``curriculum/level_mean``) that both halves visited."""
    from cluster.outputs.tb import read_scalars

    s = read_scalars(run_dir)
    it = dict(s["perf/iteration_sec"])
    lv = dict(s["curriculum/level_mean"])
    steps = sorted(set(it) & set(lv))
    k = max(1, len(steps) // 2)
    early, late = steps[:k], steps[k:]
    rows = []
    for b in sorted({round(lv[x] / band) * band for x in early + late}):
        e = [it[x] for x in early if round(lv[x] / band) * band == b]
        la = [it[x] for x in late if round(lv[x] / band) * band == b]
        if e and la:
            rows.append((b, statistics.median(e), statistics.median(la), len(e), len(la)))
    return rows


# ------------------------------------------------------------------------------------------------
def main(argv: list[str] | None = None) -> int:
    p = parser(__doc__, out="climb_speed.md")
    p.add_argument("checkpoint", help="a committed climbing checkpoint (its run folder has config.yaml)")
    p.add_argument("--levels", type=float, nargs="+", default=[0.0, 25.0, 36.0], help="slopes (degrees)")
    p.add_argument("--iterations", type=int, default=8, help="iterations of each resumed run")
    p.add_argument("--ceiling-steps", type=int, default=2000, help="steps per env of each ceiling process")
    p.add_argument("--eval-every", type=int, default=4, help="eval_every of the evaluation arm (0: no arm)")
    p.add_argument("--drift", action="append", default=[], metavar="RUN", help="a long run's folder")
    args = p.parse_args(argv)
    from cluster.runtime.evaluate import load_policy

    cfg, _, state = load_policy(args.checkpoint)
    done = int(state["counters"]["total_steps"])
    before = machine()
    rows = []
    for slope in args.levels:
        level = rung(cfg, slope)
        c = ceiling(args.checkpoint, cfg, level, args.ceiling_steps)
        o = ours(args.checkpoint, cfg, done, level, args.iterations, 0)
        rows.append((slope, level, c, o, None))
    if args.eval_every:
        slope = args.levels[-1]
        level = rung(cfg, slope)
        c = ceiling(args.checkpoint, cfg, level, args.ceiling_steps)
        o = ours(args.checkpoint, cfg, done, level, args.iterations, args.eval_every)
        rows.append((slope, level, c, o, args.eval_every))
    write_report(args.out, report(args, cfg, rows, [(r, drift(r)) for r in args.drift], before, machine(),
                                  argv))
    return 0


def report(args, cfg, rows, drifts, before, after, argv) -> list[str]:
    w = cfg.workers
    lines = header("The climb's speed against its own env driven by the trained policy", __file__, argv,
                   env=("OMP_NUM_THREADS",), packages=("mujoco",), before=before, after=after)
    lines += [
        f"Checkpoint: `{args.checkpoint}`; {w.num_workers} workers x {w.envs_per_worker} envs, "
        f"{cfg.train.steps_per_iteration} steps per iteration; {args.iterations} iterations per resumed run "
        f"(the first left out of the medians), {args.ceiling_steps} steps per env per ceiling process.",
        "",
        f"Goals: ours >= {GOAL_RATIO} of the ceiling, the learner <= {GOAL_LEARNER:.0%} of the iteration's "
        "CPU "
        f"seconds, the evaluation <= {GOAL_EVAL:.0%} of the wall time.",
        "",
        "| slope | eval every | ceiling steps/s | ours steps/s | **ratio** | iteration s | collect s | "
        "learner "
        "step s | value fit s (overlapped) | learner CPU share | eval s (share of the iterations' time) | "
        "host busy / steal |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for slope, _, c, o, every in rows:
        eval_cell = "-"
        if every:
            share = o["evals"] * o["eval_s"] / o["sum_iteration_s"] if o["sum_iteration_s"] else float("nan")
            eval_cell = f"{o['eval_s']:.1f} x {o['evals']} ({share:.1%}; CPU share {o['eval_cpu_share']:.1%})"
        lines.append(
            f"| {slope:g} | {every or 'off'} | {c['sps']:.0f} | {o['sps']:.0f} | "
            f"**{o['sps'] / c['sps']:.2f}** | "
            f"{o['iteration_s']:.2f} | {o['collect_s']:.2f} | {o['learner_step_s']:.2f} | "
            f"{o['value_fit_s']:.2f} | {o['learner_share']:.1%} | {eval_cell} | "
            f"{o['busy']:.2f} / {o['steal']:.3f} |")
    if drifts:
        lines += ["", "Drift: a long run's median iteration seconds at each level band (5 degrees of its "
                  "mean level) that both halves of the run visited, first half against second.", "",
                  "| run | level band | first half s (n) | second half s (n) | second / first |",
                  "|---|---|---|---|---|"]
        for run, drows in drifts:
            for b, e, la, ne, nl in drows:
                lines.append(f"| `{run}` | {b:g} | {e:.2f} ({ne}) | {la:.2f} ({nl}) | {la / e:.2f} |")
    return lines


if __name__ == "__main__":
    sys.exit(main())
