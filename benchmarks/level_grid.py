"""Where a trained climbing policy stops: its deterministic episodes on a grid of slope x groove geometry.

A curriculum's ladder changes one thing at a time or several; this grid tells which of them the policy has
not learned. Each cell is ``climb eval CHECKPOINT --level slope_deg=S --level groove_depth=D
--level groove_width=W`` (``preset``: the course's own grooves at that angle, i.e. the rule of
``climb.courses.Course.with_slope``: 0.1 m deep x 0.2 m wide below 36 degrees, 0.3 m deep x 0.2 m wide
from 36), the same episodes and seeds in every cell. A cell reads ``mean max distance m (best) · successes``.

    python -m benchmarks.level_grid \\
        benchmarks/results/grooved_headline/curriculum_std037_lip/checkpoints/ckpt_000611.pt \\
        --slopes 20 30 33 36 --grooves preset 0.2x0.2 0.3x0.3 --episodes 5 \\
        --out benchmarks/results/grooved_headline/level_grid_lip.md
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from benchmarks.report import header, parser, write_report
from cluster.runtime.evaluate import evaluate

PRESET = "preset"


def parse_groove(text: str) -> tuple[float, float] | None:
    """``preset`` -> None, ``0.3x0.2`` -> (depth 0.3, width 0.2) in metres."""
    if text == PRESET:
        return None
    try:
        depth, width = (float(x) for x in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--grooves: {text!r} is neither {PRESET!r} nor DEPTHxWIDTH in metres (e.g. 0.3x0.3)") from None
    if depth <= 0 or width <= 0:
        raise argparse.ArgumentTypeError(f"--grooves: {text!r} needs a depth and a width above 0")
    return depth, width


def groove_label(groove: tuple[float, float] | None) -> str:
    return PRESET if groove is None else f"{groove[0]:g} deep x {groove[1]:g} wide"


def cell_level(slope: float, groove: tuple[float, float] | None) -> dict[str, float]:
    """The reset options of one cell, laid over the checkpoint's own level (``start_x`` etc.)."""
    level = {"slope_deg": slope}
    if groove is not None:
        level.update(groove_depth=groove[0], groove_width=groove[1])
    return level


def run_grid(checkpoint: str | Path, slopes: list[float], grooves: list[tuple[float, float] | None],
             episodes: int, seed: int) -> dict[tuple[float, str], dict]:
    """``{(slope, groove label): climb eval's result}`` for every cell."""
    return {(s, groove_label(g)): evaluate(checkpoint, episodes=episodes, seed=seed, level=cell_level(s, g))
            for s in slopes for g in grooves}


def cell_text(result: dict) -> str:
    successes = round(result["success_rate"] * result["episodes"])
    return (f"{result['max_distance']:.2f} ({result['best_max_distance']:.2f}) · "
            f"{successes}/{result['episodes']}")


def report(checkpoint: str, slopes: list[float], grooves: list[tuple[float, float] | None],
           results: dict[tuple[float, str], dict], episodes: int, seed: int,
           argv: list[str] | None = None) -> list[str]:
    """The report; ``argv``: the arguments of its command (default: this process's)."""
    labels = [groove_label(g) for g in grooves]
    lines = header("Level grid: the policy's deterministic episodes at slope x groove geometry", __file__,
                   argv, packages=("mujoco",))
    lines += [
        f"Checkpoint: `{checkpoint}`; {episodes} episodes per cell, "
        f"reset seeds {seed}..{seed + episodes - 1}.",
        "",
        "Each cell: mean max distance in m (best episode) · episodes that reached the end of the course. "
        "Grooves in m, every 0.5 m along the slope; `preset` is the course's own at that angle.",
        "",
        "| slope (deg) | " + " | ".join(labels) + " |",
        "|---|" + "---|" * len(labels),
    ]
    for s in slopes:
        lines.append(f"| {s:g} | " + " | ".join(cell_text(results[(s, lab)]) for lab in labels) + " |")
    return lines


def main(argv: list[str] | None = None) -> int:
    p = parser(__doc__)
    p.add_argument("checkpoint", help="checkpoint file or run folder (its newest checkpoint)")
    p.add_argument("--slopes", type=float, nargs="+", default=[20.0, 30.0, 36.0], help="degrees")
    p.add_argument("--grooves", type=parse_groove, nargs="+", default=[None, (0.3, 0.3)],
                   help=f"{PRESET!r} or DEPTHxWIDTH in metres, e.g. 0.2x0.2")
    p.add_argument("--episodes", type=int, default=5)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True, help="markdown report to write")
    args = p.parse_args(argv)
    if args.episodes < 1:
        p.error(f"--episodes: {args.episodes} is outside [1, inf)")
    results = run_grid(args.checkpoint, args.slopes, args.grooves, args.episodes, args.seed)
    write_report(args.out, report(args.checkpoint, args.slopes, args.grooves, results, args.episodes,
                                  args.seed, argv))
    return 0


if __name__ == "__main__":
    sys.exit(main())
