"""Does a climbing policy climb terrain it never saw? Its deterministic episodes on courses of the variant
family (``climb.courses.course_variant``: random groove depth, width and spacing, friction, slope length,
one to three slopes in a row), at each steepest angle asked for, on variant seeds no training run uses.

Each cell is ``climb eval CHECKPOINT --course variant-<angle>-<seed> --episodes E``. The success rate at an
angle is the mean over its variants of each variant's share of episodes at the top; its 95% interval is a
two-level bootstrap (variants resampled, then episodes within each drawn variant), so that it is as wide as
both the spread between courses and the spread between episodes make it.

    python -m benchmarks.variant_family \\
        benchmarks/results/grooved_headline/curriculum_coarse_resumed/checkpoints/ckpt_001110.pt \\
        --angles 0 10 20 30 36 --seeds 1000-1009 --episodes 5 --out benchmarks/results/variants.md
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from benchmarks.report import header, parser, write_report
from cluster.commands.report import REPS, bootstrap_mean
from cluster.commands.report import parse_seeds as report_seeds
from cluster.commands.report import variant_family as run_family


def parse_seeds(text: str) -> list[int]:
    try:
        return report_seeds(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(f"--seeds: {err}") from None


def angle_row(angle: float, by_seed: dict[int, list[dict]]) -> tuple[str, float]:
    success = np.array([[float(ep["success"]) for ep in eps] for eps in by_seed.values()])
    distance = np.array([[float(ep["max_distance"]) for ep in eps] for eps in by_seed.values()])
    mean, lo, hi = bootstrap_mean(success)
    tops = int(success.sum())
    full = sum(int(row.all()) for row in success)
    d_mean, d_lo, d_hi = bootstrap_mean(distance)
    return (f"| {angle:g} | {len(by_seed)} x {success.shape[1]} | **{mean:.2f}** [{lo:.2f}, {hi:.2f}] | "
            f"{tops}/{success.size} | {full}/{len(by_seed)} | {d_mean:.2f} [{d_lo:.2f}, {d_hi:.2f}] |", mean)


def report(checkpoint: str, results: dict[float, dict[int, list[dict]]], seeds: list[int], episodes: int,
           episode_seed: int, argv: list[str] | None = None) -> list[str]:
    """The report; ``argv``: the arguments of its command (default: this process's)."""
    lines = header("The variant family: success on courses no training run used", __file__, argv,
                   packages=("mujoco",))
    lines += [
        f"Checkpoint: `{checkpoint}`; variant seeds {seeds[0]}..{seeds[-1]} ({len(seeds)}), {episodes} "
        f"deterministic episodes each (reset seeds {episode_seed}..{episode_seed + episodes - 1}).",
        "",
        "Success: the mean over variants of their share of episodes at the top, with a 95% two-level "
        f"bootstrap interval (variants, then episodes within them; {REPS} draws). Max distance: along x from "
        "x = 0 (m).",
        "",
        "| steepest slope (deg) | variants x episodes | success [95% CI] | episodes at the top | variants "
        "topped in every episode | max distance m [95% CI] |",
        "|---|---|---|---|---|---|",
    ]
    lines += [angle_row(a, by_seed)[0] for a, by_seed in results.items()]
    lines += ["", "Per variant (`climb eval CHECKPOINT --course variant-<angle>-<seed>`): episodes at the "
              "top / episodes, mean max distance (m).", "",
              "| steepest slope (deg) | " + " | ".join(str(s) for s in seeds) + " |",
              "|---|" + "---|" * len(seeds)]
    for a, by_seed in results.items():
        cells = [f"{sum(int(ep['success'] == 1.0) for ep in eps)}/{len(eps)}, "
                 f"{np.mean([ep['max_distance'] for ep in eps]):.1f}" for eps in by_seed.values()]
        lines.append(f"| {a:g} | " + " | ".join(cells) + " |")
    return lines


def main(argv: list[str] | None = None) -> int:
    p = parser(__doc__)
    p.add_argument("checkpoint", help="checkpoint file or run folder (its newest checkpoint)")
    p.add_argument("--angles", type=float, nargs="+", default=[0.0, 10.0, 20.0, 30.0, 36.0],
                   help="steepest slope of the variants (degrees)")
    p.add_argument("--seeds", type=parse_seeds, default=parse_seeds("1000-1009"),
                   help="variant seeds, LOW-HIGH or a,b,c (default 1000-1009)")
    p.add_argument("--episodes", type=int, default=5)
    p.add_argument("--episode-seed", type=int, default=0, help="reset seed of the first episode")
    p.add_argument("--out", required=True, help="markdown report to write")
    args = p.parse_args(argv)
    if args.episodes < 1:
        p.error(f"--episodes: {args.episodes} is outside [1, inf)")
    results = run_family(args.checkpoint, args.angles, args.seeds, args.episodes, args.episode_seed)
    write_report(args.out, report(args.checkpoint, results, args.seeds, args.episodes, args.episode_seed,
                                  argv))
    return 0


if __name__ == "__main__":
    sys.exit(main())
