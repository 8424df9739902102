"""A picture of a run's curves, read from its TensorBoard event files: return, max height, max distance
and the curriculum's level (with the deterministic evaluation's highest level climbed, when logged).

    .venv/bin/python benchmarks/plot_run.py runs/default_try1 --out benchmarks/results/default_curriculum.png
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from cluster.outputs.report import plot_curves  # noqa: E402  (what `climb report` draws)


def plot(run_dir: Path, out: Path, title: str | None = None) -> Path:
    return plot_curves([run_dir], out, title or run_dir.name)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--out", type=Path, required=True, help="PNG file")
    ap.add_argument("--title", default=None)
    args = ap.parse_args()
    print(plot(args.run_dir, args.out, args.title))


if __name__ == "__main__":
    main()
