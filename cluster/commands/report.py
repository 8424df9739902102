"""``climb report RUN_OR_SWEEP``: what a run (or a folder of runs: seeds, a sweep) learned, as Markdown and
PNG that a README can link.

For every run: its curves (return, max height, max distance, curriculum level, read from its event files)
as ``curves.png``; what the event files say (steps, wall time, the step each rung was first topped, the
periodic evaluation's highest level climbed); and its final policy's deterministic episodes on the preset
slopes (the level grid: ``climb eval RUN --level slope_deg=S`` per slope) and, with ``variant_seeds``, on
the variant family (``climb.courses.course_variant``: courses no config trains on). For several runs, the
aggregate over them: the interquartile mean (IQM) and mean of each run's score with 95% stratified-bootstrap
intervals (Agarwal et al., NeurIPS 2021, "Deep RL at the Edge of the Statistical Precipice"; the estimates
of their ``rliable``, which ``tests/cluster/test_report.py`` checks these against).

Everything here reads files and runs deterministic episodes; nothing trains.
"""

from __future__ import annotations

import datetime as dt
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np

matplotlib.use("Agg")  # headless
import matplotlib.pyplot as plt  # noqa: E402

from cluster.outputs import tags  # noqa: E402
from cluster.outputs.checkpoint import latest_checkpoint  # noqa: E402
from cluster.outputs.tb import read_scalars  # noqa: E402
from cluster.runtime.evaluate import course_options, evaluate, load_policy, run_episodes  # noqa: E402

__all__ = ["DEFAULT_SLOPES", "PANELS", "bootstrap_mean", "finish_figure", "interval_estimates", "level_grid",
           "parse_seeds", "plot_curves", "report", "runs_in", "variant_family"]

#: The headline ladder's slopes (degrees): the final policy's level grid.
DEFAULT_SLOPES = (0.0, 10.0, 20.0, 25.0, 30.0, 33.0, 36.0, 40.0, 45.0)
#: A slope counts as climbed by the final policy when at least this share of its episodes reach the top.
CLIMBED = 0.8
#: bootstrap draws of every interval
REPS = 5_000

PANELS = [
    ("episodic return", [(tags.EPISODIC_RETURN, "training"), (tags.EVAL_RETURN, "deterministic eval")]),
    ("max height (m)", [(tags.MAX_HEIGHT, "training"), (tags.EVAL_MAX_HEIGHT, "deterministic eval")]),
    ("max distance (m)", [(tags.MAX_DISTANCE, "training"), (tags.EVAL_MAX_DISTANCE, "deterministic eval")]),
    ("curriculum level", [(tags.CURRICULUM_LEVEL_MEAN, "level (mean over envs)"),
                          (tags.CURRICULUM_HIGHEST_PASSED, "highest topped (training)"),
                          (tags.EVAL_MAX_LEVEL_CLIMBED, "highest climbed (eval)")]),
]


# -- runs -----------------------------------------------------------------------------------------
def is_run(path: Path) -> bool:
    return path.is_dir() and (any(path.glob("events.out.tfevents.*")) or (path / "checkpoints").is_dir())


def runs_in(path: str | Path) -> list[Path]:
    """``path`` itself when it is a run folder, else the run folders directly inside it (a sweep), sorted."""
    path = Path(path)
    if is_run(path):
        return [path]
    runs = sorted(p for p in path.iterdir() if is_run(p)) if path.is_dir() else []
    if not runs:
        raise ValueError(f"{path}: neither a run folder (event files or checkpoints/) nor a folder of them")
    return runs


def run_facts(run_dir: Path) -> dict[str, Any]:
    """What the event files tell: steps, wall seconds, first topped step per rung, eval highest climbed."""
    s = read_scalars(run_dir)
    sps = s.get(tags.ITERATION_SEC, [])
    facts: dict[str, Any] = {"steps": max((p[0] for pts in s.values() for p in pts), default=0),
                             "wall_s": float(sum(v for _, v in sps)),
                             "first_topped": {}, "eval_climbed": None, "level_mean": None}
    prefix = tags.curriculum_first_passed_tag("")
    for tag, pts in s.items():
        if tag.startswith(prefix):
            facts["first_topped"][tag[len(prefix):]] = int(pts[-1][1])
    if s.get(tags.EVAL_MAX_LEVEL_CLIMBED):
        vals = [v for _, v in s[tags.EVAL_MAX_LEVEL_CLIMBED]]
        facts["eval_climbed"] = (vals[-1], max(vals))
    if s.get(tags.CURRICULUM_LEVEL_MEAN):
        facts["level_mean"] = s[tags.CURRICULUM_LEVEL_MEAN][-1][1]
    return facts


def plot_curves(run_dirs: Sequence[Path], out: Path, title: str) -> Path:
    """One 2 x 2 figure of :data:`PANELS` for the runs (a colour per run; eval dashed)."""
    fig, axes = plt.subplots(2, 2, figsize=(12, 7.5), sharex=True)
    colours = plt.get_cmap("tab10" if len(run_dirs) <= 10 else "tab20")
    for r, run in enumerate(run_dirs):
        scalars = read_scalars(run)
        for ax, (_, series) in zip(axes.flat, PANELS, strict=True):
            for k, (tag, name) in enumerate(series):
                pts = scalars.get(tag)
                if pts:
                    label = name if len(run_dirs) == 1 else f"{run.name}: {name}"
                    ax.plot([p / 1e6 for p, _ in pts], [v for _, v in pts], color=colours(r % colours.N),
                            linestyle=("-", "--", ":")[k], label=label, linewidth=1.2)
    for ax, (label, _) in zip(axes.flat, PANELS, strict=True):
        ax.set_ylabel(label)
    return finish_figure(fig, axes, title, out)


def finish_figure(fig, axes, title: str, out: Path, dpi: int = 100) -> Path:
    """Grid, legends and the env-step x label of a 2 x 2 figure of curves; saved to ``out`` and closed."""
    for ax in axes.flat:
        ax.grid(alpha=0.3)
        if ax.lines:
            ax.legend(fontsize=7)
    for ax in axes[-1]:
        ax.set_xlabel("env steps (millions)")
    fig.suptitle(title)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi)
    plt.close(fig)
    return out


# -- the final policy -----------------------------------------------------------------------------
#: The grid's terrain: the course's own (the presets' grooves rule at each slope, its friction), whatever
#: ranges or rungs the run trained on: ``grooved-18`` at 36 degrees is then the ``grooved-36`` preset.
PRESET_TERRAIN = {"groove_depth": None, "groove_width": None, "groove_spacing": None, "friction": None}


def level_grid(checkpoint: str | Path, slopes: Sequence[float], episodes: int, seed: int = 0) -> dict:
    """``{slope: climb eval's result}`` at each slope, on the course's own terrain (:data:`PRESET_TERRAIN`,
    for climb envs)."""
    cfg, _, _ = load_policy(checkpoint)
    terrain = PRESET_TERRAIN if cfg.env.id.startswith("climb/") else {}
    return {float(s): evaluate(checkpoint, episodes=episodes, seed=seed,
                               level={"slope_deg": float(s), **terrain}) for s in slopes}


def variant_family(checkpoint: str | Path, angles: Sequence[float], seeds: Sequence[int], episodes: int,
                   episode_seed: int = 0) -> dict[float, dict[int, list[dict]]]:
    """``{angle: {variant seed: per-episode stats}}`` on ``variant-<angle>-<seed>`` courses."""
    cfg, policy, _ = load_policy(checkpoint)
    return {float(a): {int(s): run_episodes(cfg, policy, episodes, episode_seed,
                                            course_options(f"variant-{a:g}-{s}"))[0] for s in seeds}
            for a in angles}


def steepest_climbed(grid: dict[float, dict], share: float = CLIMBED) -> float | None:
    """The steepest slope below which (it included) every slope was topped in >= ``share`` of its episodes:
    the no-forgetting reading of the grid (None: not even the first)."""
    best = None
    for slope in sorted(grid):
        if grid[slope]["success_rate"] >= share - 1e-9:
            best = slope
        else:
            break
    return best


def parse_seeds(text: str) -> list[int]:
    """``1000-1009`` -> [1000, ..., 1009]; ``3,7,9`` -> [3, 7, 9]; ValueError naming the text otherwise."""
    try:
        if "-" in text:
            lo, hi = (int(v) for v in text.split("-"))
            seeds = list(range(lo, hi + 1))
        else:
            seeds = [int(v) for v in text.split(",")]
    except ValueError:
        raise ValueError(f"{text!r} is neither LOW-HIGH nor a,b,c (variant seeds)") from None
    if not seeds or min(seeds) < 0:
        raise ValueError(f"{text!r} names no seed in [0, inf)")
    return seeds


# -- statistics -----------------------------------------------------------------------------------
def iqm(x: np.ndarray) -> float:
    """Interquartile mean: the mean of the middle 50% of the scores (rliable's ``aggregate_iqm``, which
    trims a quarter from each end)."""
    x = np.sort(np.asarray(x, np.float64).ravel())
    n = len(x)
    cut = int(math.floor(0.25 * n))
    return float(x[cut:n - cut].mean()) if n - 2 * cut > 0 else float(x.mean())


def interval_estimates(scores: np.ndarray, reps: int = REPS, seed: int = 0) -> dict[str, tuple]:
    """``{"iqm": (point, low, high), "mean": (...)}`` of runs' scores (runs,) with 95% percentile-bootstrap
    intervals over runs (rliable's stratified bootstrap for a single task)."""
    x = np.asarray(scores, np.float64).ravel()
    rng = np.random.default_rng(seed)
    draws = x[rng.integers(len(x), size=(reps, len(x)))]
    out = {}
    for name, fn in (("iqm", iqm), ("mean", lambda v: float(np.mean(v)))):
        values = np.array([fn(d) for d in draws])
        lo, hi = np.quantile(values, [0.025, 0.975])
        out[name] = (fn(x), float(lo), float(hi))
    return out


def bootstrap_mean(table: np.ndarray, reps: int = REPS, seed: int = 0) -> tuple[float, float, float]:
    """(mean, low, high): the mean of a (groups, episodes) table with a 95% two-level bootstrap interval
    (groups resampled, then episodes within each drawn group)."""
    rng = np.random.default_rng(seed)
    g, e = table.shape
    rows = rng.integers(g, size=(reps, g))
    cols = rng.integers(e, size=(reps, g, e))
    draws = table[rows[..., None], cols].mean(axis=(1, 2))
    lo, hi = np.quantile(draws, [0.025, 0.975])
    return float(table.mean()), float(lo), float(hi)


# -- the report -----------------------------------------------------------------------------------
def _grid_lines(grid: dict[float, dict]) -> list[str]:
    head = "| slope (deg) | " + " | ".join(f"{s:g}" for s in grid) + " |"
    tops = "| tops | " + " | ".join(f"{round(r['success_rate'] * r['episodes'])}/{r['episodes']}"
                                    for r in grid.values()) + " |"
    dist = "| max distance m (best) | " + " | ".join(f"{r['max_distance']:.1f} ({r['best_max_distance']:.1f})"
                                                    for r in grid.values()) + " |"
    return [head, "|---|" + "---|" * len(grid), tops, dist]


def _variant_lines(family: dict[float, dict[int, list[dict]]]) -> list[str]:
    lines = ["| steepest slope (deg) | variants x episodes | success [95% CI] | max distance m [95% CI] |",
             "|---|---|---|---|"]
    for angle, by_seed in family.items():
        success = np.array([[float(ep["success"]) for ep in eps] for eps in by_seed.values()])
        dist = np.array([[float(ep["max_distance"]) for ep in eps] for eps in by_seed.values()])
        m, lo, hi = bootstrap_mean(success)
        d, dlo, dhi = bootstrap_mean(dist)
        lines.append(f"| {angle:g} | {success.shape[0]} x {success.shape[1]} | **{m:.2f}** [{lo:.2f}, "
                     f"{hi:.2f}] | {d:.1f} [{dlo:.1f}, {dhi:.1f}] |")
    return lines


def _facts_line(facts: dict[str, Any]) -> str:
    topped = ", ".join(f"{k} at {v / 1e6:.2f}M" for k, v in
                       sorted(facts["first_topped"].items(), key=lambda kv: float(kv[0].split(",")[0])))
    climbed = facts["eval_climbed"]
    level = "n/a" if facts["level_mean"] is None else f"{facts['level_mean']:.2f}"
    evals = "n/a" if climbed is None else f"{climbed[0]:g} / {climbed[1]:g}"
    return (f"{facts['steps']:,} env steps, {facts['wall_s'] / 60:.0f} min of iterations; level mean at the "
            f"end {level}; training episodes first topped {topped or 'no slope'}; the periodic evaluation's "
            f"highest level climbed (last / best): {evals}.")


def _policy_lines(run: Path, ckpt: Path, slopes, episodes: int, variant_seeds, angles,
                  scores: dict[str, list[float]]) -> list[str]:
    grid = level_grid(ckpt, slopes, episodes)
    steepest = steepest_climbed(grid)
    success = float(np.mean([r["success_rate"] for r in grid.values()]))
    scores["steepest climbed"].append(-1.0 if steepest is None else steepest)
    scores["grid success"].append(success)
    name = ckpt.relative_to(run.parent) if ckpt.is_relative_to(run.parent) else ckpt
    upto = "none" if steepest is None else f"{steepest:g} degrees"
    lines = [f"Final policy (`{name}`), {episodes} deterministic episodes per slope: every slope up to "
             f"**{upto}** topped in >= {CLIMBED:.0%} of them; mean success over the slopes {success:.2f}.",
             "",
             *_grid_lines(grid), ""]
    if variant_seeds:
        family = variant_family(ckpt, angles, variant_seeds, episodes)
        scores["variant success"].append(float(np.mean([float(ep["success"]) for by in family.values()
                                                         for eps in by.values() for ep in eps])))
        first, last = variant_seeds[0], variant_seeds[-1]
        lines += [f"Variant family (`variant-<angle>-<seed>`, seeds {first}..{last}): "
                  "success with two-level bootstrap intervals (variants, then episodes).", "",
                  *_variant_lines(family), ""]
    return lines


def _aggregate_lines(n: int, scores: dict[str, list[float]]) -> list[str]:
    lines = ["## Across the runs", "", f"{n} runs; each run's score, their IQM and mean with 95% bootstrap "
             f"intervals over runs ({REPS} draws). Steepest climbed -1: not even the first slope.", "",
             "| score | runs | IQM [95% CI] | mean [95% CI] |", "|---|---|---|---|"]
    for name, vals in scores.items():
        if vals:
            est = interval_estimates(np.array(vals))
            cells = [f"{p:.2f} [{lo:.2f}, {hi:.2f}]" for p, lo, hi in (est["iqm"], est["mean"])]
            lines.append(f"| {name} | {len(vals)} | " + " | ".join(cells) + " |")
    return lines


def report(path: str | Path, out: str | Path, slopes: Sequence[float] = DEFAULT_SLOPES, episodes: int = 5,
           variant_seeds: Sequence[int] = (), angles: Sequence[float] = (0.0, 10.0, 20.0, 30.0, 36.0),
           command: str = "") -> Path:
    """Write ``out/report.md`` and ``out/curves.png`` for the run or folder of runs at ``path`` (no final
    policy episodes with ``slopes`` empty)."""
    runs, out = runs_in(path), Path(out)
    out.mkdir(parents=True, exist_ok=True)
    png = plot_curves(runs, out / "curves.png", Path(path).name)
    stamp = f"{dt.datetime.now(dt.UTC):%Y-%m-%d %H:%M} UTC"
    command = command or f"climb report {path}"
    lines = [f"# Report: {Path(path).name}", "", f"Command: `{command}`; {stamp}",
             "", f"![curves]({png.name})", ""]
    scores: dict[str, list[float]] = {"steepest climbed": [], "grid success": [], "variant success": []}
    for run in runs:
        lines += [f"## {run.name}", "", _facts_line(run_facts(run)), ""]
        ckpt = latest_checkpoint(run)
        if ckpt is not None and slopes:
            lines += _policy_lines(run, ckpt, slopes, episodes, variant_seeds, angles, scores)
    if len(runs) > 1:
        lines += _aggregate_lines(len(runs), scores)
    md = out / "report.md"
    md.write_text("\n".join(lines) + "\n")
    return md
