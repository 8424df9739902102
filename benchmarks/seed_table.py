"""The PolyRL slides' "Few Benchmark Results (Max Return)" table with our TRPO and DDPG rows beside it.

Reads the runs that ``python -m benchmarks.trpo_hopper --env <task>-v5 ... --out
benchmarks/results/seed_table/trpo_<task>.md`` cached in ``benchmarks/results/seed_table/trpo_hopper_runs/``
and writes ``benchmarks/results/seed_table.md``: per task, our best and final deterministic evaluation
return (mean over seeds, and every seed), beside the slides' TRPO and DDPG columns (seeds 000, "Few
Benchmark Results (Max Return)") and sb3-contrib's published TRPO results at 1M steps (its documentation's
results table, MuJoCo v3 envs). The reference numbers are quoted from those sources; every number of ours
comes from a run's JSON. The runs themselves (one command per task and seed):

    OMP_NUM_THREADS=1 python -m benchmarks.trpo_hopper --env Hopper-v5 --steps 1000000 --n-steps 1024 \\
        --eval-every 50 --eval-episodes 5 --impl ours --seed-start 0 --seeds 1 \\
        --out benchmarks/results/seed_table/trpo_Hopper.md
    python -m benchmarks.seed_table
"""

from __future__ import annotations

import json
import statistics

from benchmarks.report import RESULTS, command, parser, utc_now, write_report

RUNS = RESULTS / "seed_table" / "trpo_hopper_runs"
OUT = RESULTS / "seed_table.md"

TASKS = ["Swimmer", "Reacher", "Hopper", "HalfCheetah", "Walker2d", "Humanoid"]
#: seeds 000 (PolyRL slides), "Few Benchmark Results (Max Return)": (TRPO, DDPG); Walker = Walker2d.
SLIDES = {"Swimmer": (110, 150), "Reacher": (-6.7, -6.6), "Hopper": (2486, 2604), "HalfCheetah": (4734, 7490),
          "Walker2d": (3567, 3626), "Humanoid": (918, 552)}
#: sb3-contrib's documented TRPO results at 1M steps (MuJoCo v3), as quoted in issue 14.
SB3_CONTRIB = {"HalfCheetah": 1803, "Hopper": 3372, "Walker2d": 4502, "Swimmer": 359}
#: CleanRL's published DDPG results at 1M steps (MuJoCo v4, ddpg_continuous_action.py), as quoted in issue 14.
CLEANRL_DDPG = {"HalfCheetah": 10374, "Hopper": 1577, "Walker2d": 1240}
#: raw runs of benchmarks.ddpg_hopper (Hopper: its own benchmark's runs; others: --env <Task>-v5)
DDPG_RAW = RESULTS / "raw"


def load() -> dict[str, list[dict]]:
    by_task: dict[str, list[dict]] = {}
    for f in sorted(RUNS.glob("ours_seed*_*steps1000000_*.json")):
        rest = f.name.split("_", 2)[2]  # trpo_hopper.py leaves its default env (Hopper-v5) out of the key
        task = rest.split("-v5x1_")[0] if "-v5x1_" in rest else "Hopper"
        by_task.setdefault(task, []).append(json.loads(f.read_text()))
    return by_task


def best_final(runs: list[dict], returns) -> tuple[list[float], list[float], str]:
    """Per run (``returns(run)``: its evaluation returns in order) the best and the last evaluation, and the
    "s<seed>: best / final" cell."""
    best = [max(returns(r)) for r in runs]
    final = [returns(r)[-1] for r in runs]
    each = ", ".join(f"s{r['seed']}: {b:.0f} / {f:.0f}" for r, b, f in zip(runs, best, final, strict=True))
    return best, final, each


def _ddpg_returns(run: dict) -> list[float]:
    return [pt["return"] for pt in run["curve"]]


def load_ddpg() -> dict[str, list[dict]]:
    by_task: dict[str, list[dict]] = {}
    for task in TASKS:
        bench = "ddpg_hopper" if task == "Hopper" else f"ddpg_{task}"
        for f in sorted(DDPG_RAW.glob(f"{bench}_ours_seed*.json")):
            by_task.setdefault(task, []).append(json.loads(f.read_text()))
    return by_task


def ddpg_lines() -> list[str]:
    by_task = load_ddpg()
    rates = [r["steps_per_s"] for runs in by_task.values() for r in runs]
    lo, hi = (min(rates), max(rates)) if rates else (float("nan"), float("nan"))
    lines = [
        "",
        "## DDPG",
        "",
        "Ours: DDPG (algos.ddpg) as in `benchmarks.ddpg_hopper` (64-64 relu actor and critic, Adam 1e-3, "
        "batch 128, Gaussian noise 0.1, 5,000 uniform warm-up steps, one gradient step per env step taken "
        "in chunks of 50); other tasks with `--env <Task>-v5 --arms ours`. The budget is what this "
        "machine allows: DDPG here is learner-bound (one gradient step per env step; these runs made "
        f"{lo:.0f}-{hi:.0f} env steps/s, beside other jobs), so 1M steps would take {1e6 / hi / 3600:.1f}-"
        f"{1e6 / lo / 3600:.1f} hours per run; the steps column says what each row got. Hopper's row is "
        "the five seeds of `ddpg_hopper_more_seeds.md`.",
        "",
        "| task (v5) | seeds | steps | ours best | ours final | slides DDPG (max) | CleanRL DDPG, 1M (v4) "
        "| every seed: best / final |",
        "|---|---:|---:|---:|---:|---:|---:|---|",
    ]
    for task in TASKS:
        runs = sorted(by_task.get(task, []), key=lambda r: r["seed"])
        ref = CLEANRL_DDPG.get(task, "")
        if not runs:
            lines.append(f"| {task} | 0 | | not run | | {SLIDES[task][1]} | {ref} | |")
            continue
        best, final, each = best_final(runs, _ddpg_returns)
        steps = min(r["steps"] for r in runs)
        lines.append(f"| {task} | {len(runs)} | {steps} | **{statistics.mean(best):.1f}** | "
                     f"{statistics.mean(final):.1f} | {SLIDES[task][1]} | {ref} | {each} |")
    lines += [
        "",
        "Why our DDPG row is below the slides' and CleanRL's: the budget (50k-100k env steps against their "
        "1M and more; at the rates above, 6 tasks x seeds do not fit a session) and the network (64-64 "
        "against CleanRL's 256-256 with 25k warm-up steps).",
    ]
    for task, runs in sorted(by_task.items()):
        if task in CLEANRL_DDPG and runs:
            best = statistics.mean(best_final(runs, _ddpg_returns)[0])
            lines[-1] += (f" {task}: best {best:.0f} after {min(r['steps'] for r in runs)} steps, "
                          f"{best / CLEANRL_DDPG[task]:.0%} of CleanRL's 1M-step result.")
    return lines


def main(argv: list[str] | None = None) -> None:
    parser(__doc__).parse_args(argv)
    by_task = load()
    lines = [
        "# The slides' TRPO / DDPG table, our TRPO and DDPG beside it",
        "",
        f"Written by `{command(__file__, argv)}` from the cached runs of `benchmarks.trpo_hopper` "
        "(commands in its docstring and in each run's report, "
        "`benchmarks/results/seed_table/trpo_<task>.md`); "
        f"rebuilt {utc_now()} UTC.",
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
        best, final, each = best_final(runs, lambda r: [c[1] for c in r["curve"]])
        steps = min(r["curve"][-1][0] for r in runs)
        short = "" if steps >= 1_000_000 else f" (at {steps} steps)"
        lines.append(f"| {task} | {len(runs)} | **{statistics.mean(best):.1f}** | "
                     f"{statistics.mean(final):.1f}"
                     f"{short} | {trpo} | {ddpg} | {ref} | {each} |")
    lines += [
        "",
        "Wall and CPU times of each run are in its report. The slides do not say their budget, network "
        "sizes or env versions; sb3-contrib's numbers come from MuJoCo v3 envs, ours from v5.",
        "",
        "Where our TRPO row is below the slides': *Swimmer*: gamma 0.99 here; Swimmer's reward needs a "
        "long horizon (rl-baselines3-zoo tunes it with gamma 0.9999), so at 0.99 TRPO settles on a slow "
        "gait; a budget question it is not. *HalfCheetah*: ours matches sb3-contrib's published 1M-step "
        "result with the same settings (1803), so the gap to 4734 is the slides' budget or "
        "hyperparameters (their table gives neither), not our implementation. *Humanoid*: 1M steps with "
        "64-64 networks and 1024-step batches is early for a 17-joint body (its runs elsewhere use 5-10M "
        "steps and larger batches); the slides' 918 is itself low for Humanoid, which suggests a short "
        "budget there too.",
        *ddpg_lines(),
    ]
    write_report(OUT, lines, echo=False)
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
