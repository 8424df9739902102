"""A picture of a run's curves, read from its TensorBoard event files: return, max height, max distance
and the curriculum's level (with the deterministic evaluation's highest level climbed, when logged).

    .venv/bin/python benchmarks/plot_run.py runs/default_try1 --out benchmarks/results/default_curriculum.png
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # no screen here
import matplotlib.pyplot as plt  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from cluster import tags  # noqa: E402
from cluster.tb import read_scalars  # noqa: E402

PANELS = [
    ("episodic return", [(tags.EPISODIC_RETURN, "training"), (tags.EVAL_RETURN, "deterministic eval")]),
    ("max height (m)", [(tags.MAX_HEIGHT, "training"), (tags.EVAL_MAX_HEIGHT, "deterministic eval")]),
    ("max distance (m)", [(tags.MAX_DISTANCE, "training"), (tags.EVAL_MAX_DISTANCE, "deterministic eval")]),
    ("curriculum level", [(tags.CURRICULUM_LEVEL_MEAN, "level (mean over envs)"),
                          (tags.CURRICULUM_HIGHEST_PASSED, "highest passed (training)"),
                          (tags.EVAL_MAX_LEVEL_CLIMBED, "highest climbed (eval)")]),
]


def plot(run_dir: Path, out: Path, title: str | None = None) -> Path:
    scalars = read_scalars(run_dir)
    fig, axes = plt.subplots(2, 2, figsize=(11, 7), sharex=True)
    for ax, (label, series) in zip(axes.flat, PANELS, strict=True):
        for tag, name in series:
            points = scalars.get(tag)
            if points:
                ax.plot([s / 1e6 for s, _ in points], [v for _, v in points], label=name,
                        marker="o" if len(points) < 30 else None, markersize=3)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        if ax.lines:
            ax.legend(fontsize=8)
    for ax in axes[1]:
        ax.set_xlabel("env steps (millions)")
    fig.suptitle(title or run_dir.name)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--out", type=Path, required=True, help="PNG file")
    ap.add_argument("--title", default=None)
    args = ap.parse_args()
    print(plot(args.run_dir, args.out, args.title))


if __name__ == "__main__":
    main()
