"""A picture of a run's curves, read from its TensorBoard event files: return, max height, max distance
and the curriculum's level (with the deterministic evaluation's highest level climbed, when logged).

    python -m benchmarks.plot_run runs/default_try1 --out benchmarks/results/default_curriculum.png
"""

from __future__ import annotations

from pathlib import Path

from benchmarks.report import parser
from cluster.commands.report import plot_curves  # what `climb report` draws


def plot(run_dir: Path, out: Path, title: str | None = None) -> Path:
    return plot_curves([run_dir], out, title or run_dir.name)


def main() -> None:
    ap = parser(__doc__)
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--out", type=Path, required=True, help="PNG file")
    ap.add_argument("--title", default=None)
    args = ap.parse_args()
    print(plot(args.run_dir, args.out, args.title))


if __name__ == "__main__":
    main()
