"""Compare training runs from their TensorBoard event files: one table and one picture of the curves.

    python -m benchmarks.compare_runs \\
        --run "terrain_levels curriculum=benchmarks/results/headline/curriculum" \\
        --run "fixed at 36 degrees=benchmarks/results/headline/fixed36" \\
        --until 3014656 --level 36 --out benchmarks/results/headline/compare_3m

writes ``compare_3m.md`` (a table, every number read from the event files) and ``compare_3m.png``
(training return, deterministic evaluation's max distance and max height, the curriculum level).
``--until`` cuts every run at that env step, so that arms of another length compare at the same budget;
``--level`` names the level value (e.g. the target slope) whose evaluation statistics get columns, or a
level's name where two levels share a value (``--level 36_groove_depth_0.2``, or ``"36,groove_depth=0.2"``
for runs written before 2026-12-25: the tag's last part).
Seeds of one arm: label the runs ``ARM:SEED`` (e.g. ``--run "polyrl:0=runs/p0" --run "polyrl:1=runs/p1"``)
and pass ``--aggregate``: the table gains one row per arm with the mean over its runs (and the lowest and
highest of each column), and the picture draws each arm in one colour.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import matplotlib
import yaml

matplotlib.use("Agg")  # no screen here
import matplotlib.pyplot as plt  # noqa: E402
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator  # noqa: E402

from benchmarks.report import command, parser, write_report  # noqa: E402
from cluster.commands.report import finish_figure  # noqa: E402
from cluster.outputs import tags  # noqa: E402
from cluster.outputs.tb import run_parts  # noqa: E402


def _load_folder(folder: Path, until: int | None) -> dict[str, list[tuple[int, float, float]]]:
    acc = EventAccumulator(str(folder), size_guidance={"scalars": 0})
    acc.Reload()
    out = {}
    for tag in acc.Tags().get("scalars", []):
        points = [(e.step, e.value, e.wall_time) for e in acc.Scalars(tag)
                  if until is None or e.step <= until]
        if points:
            out[tag] = points
    return out


def _parts(run_dir: Path, until: int | None) -> list[tuple[Path, int | None]]:
    """The run's folders (a copied run's sources first, see ``run_parts``), each cut at ``until`` too."""
    if run_dir.is_file():
        return [(run_dir, until)]
    return [(folder, last if until is None else until if last is None else min(last, until))
            for folder, last in run_parts(run_dir)]


def load(run_dir: Path, until: int | None) -> dict[str, list[tuple[int, float, float]]]:
    """``{tag: [(step, value, wall_time), ...]}`` of every scalar up to env step ``until`` (a run folder,
    a copied run's sources included, or one event file)."""
    out: dict[str, list[tuple[int, float, float]]] = {}
    for folder, last in _parts(run_dir, until):
        for tag, points in _load_folder(folder, last).items():
            out.setdefault(tag, []).extend(points)
    return out


def wall_minutes(run_dir: Path, until: int | None) -> float:
    """Minutes the run was writing, summed over its event files (one per start or resume, a copied run's
    sources included), so that the time between a run and its resume does not count."""
    spans = []
    for folder, last in _parts(run_dir, until):
        for path in [folder] if folder.is_file() else sorted(folder.glob("events.out.tfevents.*")):
            walls = [w for points in _load_folder(path, last).values() for _, _, w in points]
            if walls:
                spans.append(max(walls) - min(walls))
    return sum(spans) / 60 if spans else math.nan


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


def level_arg(text: str) -> float | str:
    """``--level``: a value (``36``) or a level's name (``36,groove_depth=0.2``)."""
    try:
        return float(text)
    except ValueError:
        return text


def summary(label: str, scalars, level: float | str | None, fixed: float | None = None,
            wall: float | None = None) -> dict[str, float | str]:
    """One table row; ``wall``: the run's minutes (:func:`wall_minutes`), else the span of its points."""
    steps = [s for points in scalars.values() for s, _, _ in points]
    walls = [w for points in scalars.values() for _, _, w in points]
    if wall is None:
        wall = (max(walls) - min(walls)) / 60 if walls else math.nan
    row: dict[str, float | str] = {
        "arm": label,
        "env steps": max(steps) if steps else 0,
        "wall min": wall,
        "eval: return (last / best)": (_last(scalars, tags.EVAL_RETURN), _best(scalars, tags.EVAL_RETURN)),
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
        key = level if isinstance(level, str) else f"{level:g}"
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


def arm_of(label: str) -> str:
    """``ARM`` of a run labelled ``ARM:SEED`` (the label itself otherwise)."""
    return label.rpartition(":")[0] or label


def aggregate(rows: list[dict]) -> list[dict]:
    """One row per arm (runs labelled ``ARM:SEED``): the mean of each number over the arm's runs, with
    ``[lowest, highest]`` after it; tuples (last / best) element by element."""
    arms: dict[str, list[dict]] = {}
    for row in rows:
        arms.setdefault(arm_of(str(row["arm"])), []).append(row)
    out = []
    for arm, members in arms.items():
        agg: dict[str, float | str | tuple] = {"arm": f"{arm}: mean of {len(members)} [min, max]"}
        for key in members[0]:
            if key == "arm":
                continue
            values = [m.get(key, math.nan) for m in members]
            if isinstance(values[0], tuple):
                agg[key] = tuple(_spread([v[i] for v in values]) for i in range(len(values[0])))
            else:
                agg[key] = _spread(values)
        out.append(agg)
    return out


def _spread(values: list[float]) -> str:
    finite = [float(v) for v in values if isinstance(v, int | float) and math.isfinite(v)]
    if not finite:
        return "n/a"
    mean = sum(finite) / len(finite)
    if all(isinstance(v, int) for v in values):  # env steps
        return f"{_fmt(round(mean))} [{_fmt(int(min(finite)))}, {_fmt(int(max(finite)))}]"
    return f"{_fmt(mean)} [{_fmt(min(finite))}, {_fmt(max(finite))}]"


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


def picture(runs: dict[str, dict], out: Path, title: str, by_arm: bool = False) -> None:
    fig, axes = plt.subplots(2, 2, figsize=(12, 7.5), sharex=True)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    arms = list(dict.fromkeys(arm_of(label) for label in runs))
    for ax, (name, series) in zip(axes.flat, PANELS, strict=True):
        labelled: set[str] = set()
        for i, (label, scalars) in enumerate(runs.items()):
            color = colors[(arms.index(arm_of(label)) if by_arm else i) % len(colors)]
            for j, tag in enumerate(series):
                points = scalars.get(tag)
                if points:
                    name_ = arm_of(label) if by_arm else label
                    legend = name_ if j == 0 else f"{name_} (eval climbed)"
                    ax.plot([s / 1e6 for s, _, _ in points], [v for _, v, _ in points],
                            color=color, linestyle="-" if j == 0 else ":", alpha=0.8 if by_arm else 1.0,
                            label=None if legend in labelled else legend)
                    labelled.add(legend)
        ax.set_title(name, fontsize=10)
    finish_figure(fig, axes, title, Path(out), dpi=90)


def main(argv: list[str] | None = None) -> int:
    p = parser(__doc__)
    p.add_argument("--run", action="append", required=True, metavar="LABEL=RUN_DIR")
    p.add_argument("--until", type=int, default=None, help="cut every run at this env step")
    p.add_argument("--level", type=level_arg, default=None,
                   help="level value (or name) with its own eval columns")
    p.add_argument("--out", type=Path, required=True, help="output path without suffix (.md and .png)")
    p.add_argument("--title", default=None)
    p.add_argument("--aggregate", action="store_true",
                   help="runs labelled ARM:SEED: one row per arm (mean, min, max), one colour per arm")
    args = p.parse_args(argv)
    runs, paths = {}, {}
    for item in args.run:
        label, sep, path = item.partition("=")
        if not sep:
            p.error(f"--run {item!r}: expected LABEL=RUN_DIR")
        runs[label], paths[label] = load(Path(path), args.until), Path(path)
    rows = [summary(label, scalars, args.level, fixed_level_value(paths[label]),
                    wall_minutes(paths[label], args.until))
            for label, scalars in runs.items()]
    budget = f" up to {args.until:,} env steps" if args.until else ""
    text = (f"Runs compared{budget}, read from their event files by\n`{command(__file__, argv)}`\n\n"
            f"{table(rows)}\n")
    if args.aggregate:
        text += f"\nPer arm:\n\n{table(aggregate(rows))}\n"
    write_report(args.out.with_suffix(".md"), text)
    picture(runs, args.out.with_suffix(".png"), args.title or f"comparison{budget}", args.aggregate)
    return 0


if __name__ == "__main__":
    sys.exit(main())
