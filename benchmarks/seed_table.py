"""The PolyRL slides' "Few Benchmark Results (Max Return)" table with our TRPO row beside it.

Reads the runs that ``benchmarks/trpo_hopper.py --env <task>-v5 ... --out
benchmarks/results/seed_table/trpo_<task>.md`` cached in ``benchmarks/results/seed_table/trpo_hopper_runs/``
and writes ``benchmarks/results/seed_table.md``: per task, our best and final deterministic evaluation
return (mean over seeds, and every seed), beside the slides' TRPO and DDPG columns (seeds 000, "Few
Benchmark Results (Max Return)") and sb3-contrib's published TRPO results at 1M steps (its documentation's
results table, MuJoCo v3 envs). The reference numbers are quoted from those sources; every number of ours
comes from a run's JSON. The runs themselves (one command per task and seed):

    OMP_NUM_THREADS=1 python benchmarks/trpo_hopper.py --env Hopper-v5 --steps 1000000 --n-steps 1024 \\
        --eval-every 50 --eval-episodes 5 --impl ours --seed-start 0 --seeds 1 \\
        --out benchmarks/results/seed_table/trpo_Hopper.md
    python benchmarks/seed_table.py
"""

from __future__ import annotations

import datetime as dt
import json
import statistics
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RUNS = ROOT / "benchmarks" / "results" / "seed_table" / "trpo_hopper_runs"
OUT = ROOT / "benchmarks" / "results" / "seed_table.md"

TASKS = ["Swimmer", "Reacher", "Hopper", "HalfCheetah", "Walker2d", "Humanoid"]
#: seeds 000 (PolyRL slides), "Few Benchmark Results (Max Return)": (TRPO, DDPG); Walker = Walker2d.
SLIDES = {"Swimmer": (110, 150), "Reacher": (-6.7, -6.6), "Hopper": (2486, 2604), "HalfCheetah": (4734, 7490),
          "Walker2d": (3567, 3626), "Humanoid": (918, 552)}
#: sb3-contrib's documented TRPO results at 1M steps (MuJoCo v3), as quoted in issue 14.
SB3_CONTRIB = {"HalfCheetah": 1803, "Hopper": 3372, "Walker2d": 4502, "Swimmer": 359}


def load() -> dict[str, list[dict]]:
    by_task: dict[str, list[dict]] = {}
    for f in sorted(RUNS.glob("ours_seed*_*steps1000000_*.json")):
        rest = f.name.split("_", 2)[2]  # trpo_hopper.py leaves its default env (Hopper-v5) out of the key
        task = rest.split("-v5x1_")[0] if "-v5x1_" in rest else "Hopper"
        by_task.setdefault(task, []).append(json.loads(f.read_text()))
    return by_task


def main() -> None:
    by_task = load()
    lines = [
        "# The slides' TRPO / DDPG table, our TRPO beside it",
        "",
        "Written by `python benchmarks/seed_table.py` from the cached runs of `benchmarks/trpo_hopper.py` "
        "(commands in its docstring and in each run's report, "
        "`benchmarks/results/seed_table/trpo_<task>.md`); "
        f"rebuilt {dt.datetime.now(dt.UTC).strftime('%Y-%m-%d %H:%M')} UTC.",
        "",
        "Ours: TRPO (algos.trpo), 1M env steps, one env, 1024 steps per iteration, 64-64 tanh policy and "
        "value nets, max_kl 0.01, 15 CG iterations, 10 value epochs of minibatch 128, observation "
        "normalization; "
        "deterministic evaluation (5 episodes) every 51,200 steps. *best*: the highest evaluation of a run "
        "(the slides' table reports max return); *final*: the last one. Means over seeds, every seed in "
        "brackets.",
        "",
        "| task (v5) | seeds | ours best | ours final | slides TRPO (max) | slides DDPG (max) "
        "| sb3-contrib TRPO, 1M (v3) | every seed: best / final |",
        "|---|---:|---:|---:|---:|---:|---:|---|",
    ]
    for task in TASKS:
        runs = sorted(by_task.get(task, []), key=lambda r: r["seed"])
        trpo, ddpg = SLIDES[task]
        ref = SB3_CONTRIB.get(task, "")
        if not runs:
            lines.append(f"| {task} | 0 | not run | | {trpo} | {ddpg} | {ref} | |")
            continue
        best = [max(c[1] for c in r["curve"]) for r in runs]
        final = [r["curve"][-1][1] for r in runs]
        steps = min(r["curve"][-1][0] for r in runs)
        each = ", ".join(f"s{r['seed']}: {b:.0f} / {f:.0f}"
                         for r, b, f in zip(runs, best, final, strict=True))
        short = "" if steps >= 1_000_000 else f" (at {steps} steps)"
        lines.append(f"| {task} | {len(runs)} | **{statistics.mean(best):.1f}** | "
                     f"{statistics.mean(final):.1f}"
                     f"{short} | {trpo} | {ddpg} | {ref} | {each} |")
    lines += [
        "",
        "Wall and CPU times of each run are in its report. The slides do not say their budget, network "
        "sizes or env versions; sb3-contrib's numbers come from MuJoCo v3 envs, ours from v5.",
    ]
    OUT.write_text("\n".join(lines) + "\n")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
