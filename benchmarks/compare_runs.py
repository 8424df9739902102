"""Compare training runs from their TensorBoard event files: one table and one picture of the curves.

    .venv/bin/python benchmarks/compare_runs.py \
        --run "terrain_levels curriculum=benchmarks/results/headline/curriculum" \
        --run "fixed at 36 degrees=benchmarks/results/headline/fixed36" \
        --until 3014656 --level 36 --out benchmarks/results/headline/compare_3m

writes ``compare_3m.md`` (a table, every number read from the event files) and ``compare_3m.png``
(training return, deterministic evaluation's max distance and max height, the curriculum level).
``--until`` cuts every run at that env step, so that arms of another length compare at the same budget;
``--level`` names the level value (e.g. the target slope) whose evaluation statistics get columns.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import matplotlib
import yaml

matplotlib.use("Agg")  # no screen here
import matplotlib.pyplot as plt  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from tensorboard.backend.event_processing.event_accumulator import EventAccumulator  # noqa: E402

from cluster import tags  # noqa: E402


def load(run_dir: Path, until: int | None) -> dict[str, list[tuple[int, float, float]]]:
    """``{tag: [(step, value, wall_time), ...]}`` of every scalar up to env step ``until``."""
    acc = EventAccumulator(str(run_dir), size_guidance={"scalars": 0})
    acc.Reload()
    out = {}
    for tag in acc.Tags().get("scalars", []):
        points = [(e.step, e.value, e.wall_time) for e in acc.Scalars(tag)
                  if until is None or e.step <= until]
        if points:
            out[tag] = points
    return out


def _last(scalars, tag) -> float:
    points = scalars.get(tag)
    return points[-1][1] if points else math.nan


def _best(scalars, tag) -> float:
    points = [v for _, v, _ in scalars.get(tag, []) if math.isfinite(v)]
    return max(points) if points else math.nan


def fixed_level_value(run_dir: Path) -> float | None:
    """The level value of a run whose curriculum is ``fixed`` (its eval tags then carry no level suffix)."""
    config = run_dir / "config.yaml"
    if not config.is_file():
        return None
    data = yaml.safe_load(config.read_text()) or {}
    cur = data.get("curriculum") or {}
    if cur.get("kind") != "fixed":
        return None
    value = ((cur.get("fixed") or {}).get("level") or {}).get(cur.get("value_key", "slope_deg"))
    return float(value) if isinstance(value, int | float) else None


def summary(label: str, scalars, level: float | None, fixed: float | None = None) -> dict[str, float | str]:
    steps = [s for points in scalars.values() for s, _, _ in points]
    walls = [w for points in scalars.values() for _, _, w in points]
    row: dict[str, float | str] = {
        "arm": label,
        "env steps": max(steps) if steps else 0,
        "wall min": (max(walls) - min(walls)) / 60 if walls else math.nan,
        "eval: highest level climbed (last / best)": (_last(scalars, tags.EVAL_MAX_LEVEL_CLIMBED),
                                                      _best(scalars, tags.EVAL_MAX_LEVEL_CLIMBED)),
        "eval: max distance m (best)": _best(scalars, tags.EVAL_MAX_DISTANCE),
        "eval: max height m (best)": _best(scalars, tags.EVAL_MAX_HEIGHT),
        "eval: success rate (best)": _best(scalars, tags.EVAL_SUCCESS_RATE),
        "train: success rate (last / best)": (_last(scalars, tags.SUCCESS_RATE),
                                              _best(scalars, tags.SUCCESS_RATE)),
        "train: progress (last / best)": (_last(scalars, tags.PROGRESS), _best(scalars, tags.PROGRESS)),
        "train: level mean (last)": _last(scalars, tags.CURRICULUM_LEVEL_MEAN),
    }
    if level is not None:
        key = f"{level:g}"
        plain = fixed == level  # a run fixed at this level evaluates only there, under the plain tags

        def at(stat: str) -> str:
            return tags.EVAL_STAT_TAGS[stat] if plain else tags.eval_level_tag(stat, level)

        row[f"eval at {key}: max distance m (best)"] = _best(scalars, at("max_distance"))
        row[f"eval at {key}: max height m (best)"] = _best(scalars, at("max_height"))
        row[f"eval at {key}: success (best)"] = _best(scalars, at("success"))
    return row


def _fmt(value) -> str:
    if isinstance(value, tuple):
        return " / ".join(_fmt(v) for v in value)
    if isinstance(value, str):
        return value
    if isinstance(value, int):
        return f"{value:,}"
    return "n/a" if not math.isfinite(value) else f"{value:.3g}"


def table(rows: list[dict]) -> str:
    keys = list(rows[0])
    lines = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    lines += ["| " + " | ".join(_fmt(row.get(k, math.nan)) for k in keys) + " |" for row in rows]
    return "\n".join(lines)


PANELS = [
    ("training return", [tags.EPISODIC_RETURN]),
    ("eval max distance (m)", [tags.EVAL_MAX_DISTANCE]),
    ("eval max height (m)", [tags.EVAL_MAX_HEIGHT]),
    ("curriculum level (mean over envs) / eval highest climbed",
     [tags.CURRICULUM_LEVEL_MEAN, tags.EVAL_MAX_LEVEL_CLIMBED]),
]


def picture(runs: dict[str, dict], out: Path, title: str) -> None:
    fig, axes = plt.subplots(2, 2, figsize=(12, 7.5), sharex=True)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, (name, series) in zip(axes.flat, PANELS, strict=True):
        for i, (label, scalars) in enumerate(runs.items()):
            for j, tag in enumerate(series):
                points = scalars.get(tag)
                if points:
                    ax.plot([s / 1e6 for s, _, _ in points], [v for _, v, _ in points],
                            color=colors[i % len(colors)], linestyle="-" if j == 0 else ":",
                            label=label if j == 0 else f"{label} (eval climbed)")
        ax.set_title(name, fontsize=10)
        ax.grid(alpha=0.3)
        if ax.lines:
            ax.legend(fontsize=7)
    for ax in axes[1]:
        ax.set_xlabel("env steps (millions)")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(out, dpi=90)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--run", action="append", required=True, metavar="LABEL=RUN_DIR")
    parser.add_argument("--until", type=int, default=None, help="cut every run at this env step")
    parser.add_argument("--level", type=float, default=None, help="level value with its own eval columns")
    parser.add_argument("--out", type=Path, required=True, help="output path without suffix (.md and .png)")
    parser.add_argument("--title", default=None)
    args = parser.parse_args(argv)
    runs, paths = {}, {}
    for item in args.run:
        label, sep, path = item.partition("=")
        if not sep:
            parser.error(f"--run {item!r}: expected LABEL=RUN_DIR")
        runs[label], paths[label] = load(Path(path), args.until), Path(path)
    rows = [summary(label, scalars, args.level, fixed_level_value(paths[label]))
            for label, scalars in runs.items()]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    command = "python benchmarks/compare_runs.py " + " ".join(
        f'"{a}"' if " " in a else a for a in (argv if argv is not None else sys.argv[1:]))
    budget = f" up to {args.until:,} env steps" if args.until else ""
    text = f"Runs compared{budget}, read from their event files by\n`{command}`\n\n{table(rows)}\n"
    args.out.with_suffix(".md").write_text(text)
    picture(runs, args.out.with_suffix(".png"), args.title or f"comparison{budget}")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
