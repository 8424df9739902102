"""A/B of the end-to-end benchmark: this working tree against an earlier commit, interleaved.

Runs ``benchmarks.end_to_end`` alternately from a git worktree at ``--base`` and from this tree
(base, this, base, this, ...), each invocation measuring our driver against SB3 in the same minutes,
and compares the *ratios* (ours / SB3) of the two code versions: the host's speed drifts between
invocations, the ratio within one invocation much less. Writes ``benchmarks/results/ab_end_to_end.md``.

    OMP_NUM_THREADS=1 python -m benchmarks.ab_end_to_end --base 76c0fd7 --rounds 2 \\
        -- --ddpg-threads 1 --trpo-repeats 3 --ddpg-repeats 2

Everything after ``--`` goes to end_to_end unchanged. Each side runs from a git worktree at a fixed
commit (``--base``; ``--head``, default this tree's HEAD), so that editing this tree meanwhile does not
change what is measured; the worktrees (``../ab-<commit>``) are created when missing and reused. Both
sides use this tree's venv, run from their worktree with ``PYTHONPATH`` pointing at it (Ray's workers
inherit it): ``python -m benchmarks.end_to_end``, or ``python benchmarks/end_to_end.py`` for a commit from
before benchmarks/ was a package.
"""

from __future__ import annotations

import os
import shlex
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from benchmarks.report import ROOT, header, parser, write_report


def parse_ratios(report: str) -> dict[str, tuple[float, float, float]]:
    """``{"trpo (1)": (ours steps/s, ratio of medians, median per-pair ratio)}`` from an end_to_end report."""
    out = {}
    for line in report.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) > 6 and cells[1] == "ours":
            out[cells[0]] = (float(cells[4]), float(cells[5].rstrip("x")), float(cells[6].rstrip("x")))
    return out


def run_side(tree: Path, extra: list[str], out: Path) -> dict[str, tuple[float, float, float]]:
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=str(tree))
    if (tree / "benchmarks" / "__init__.py").is_file():
        script = ["-m", "benchmarks.end_to_end"]
    else:  # a commit from before benchmarks/ was a package: its scripts run by path
        script = [str(tree / "benchmarks" / "end_to_end.py")]
    cmd = [sys.executable, *script, *extra, "--out", str(out)]
    subprocess.run(cmd, cwd=tree, env=env, check=True)
    return parse_ratios(out.read_text())


def _short(rev: str) -> str:
    return subprocess.run(["git", "rev-parse", "--short", rev], cwd=ROOT, check=True, capture_output=True,
                          text=True).stdout.strip()


def _worktree(rev: str) -> Path:
    """A detached worktree of ``rev`` beside this tree (created when missing)."""
    tree = ROOT.parent / f"ab-{rev}"
    if not tree.exists():
        subprocess.run(["git", "worktree", "add", "--detach", str(tree), rev], cwd=ROOT, check=True)
    return tree


def main() -> None:
    argv = sys.argv[1:]
    extra = argv[argv.index("--") + 1:] if "--" in argv else []
    ap = parser(__doc__, out="ab_end_to_end.md")
    ap.add_argument("--base", required=True, help="commit to compare against")
    ap.add_argument("--head", default="HEAD", help="commit measured as 'this' (default: HEAD)")
    ap.add_argument("--rounds", type=int, default=2, help="base/this pairs")
    args = ap.parse_args(argv[: argv.index("--")] if "--" in argv else argv)
    base_rev, this_rev = _short(args.base), _short(args.head)
    base_tree, this_tree = _worktree(base_rev), _worktree(this_rev)
    results: dict[str, list] = {"base": [], "this": []}
    with tempfile.TemporaryDirectory(prefix="climb_ab_") as tmp:
        for r in range(args.rounds):
            for side, tree in (("base", base_tree), ("this", this_tree)):
                results[side].append(run_side(tree, extra, Path(tmp) / f"{side}_{r}.md"))
                print(side, r, results[side][-1], flush=True)
    lines = header("A/B: end-to-end speed of this code against an earlier commit", __file__,
                   env=("OMP_NUM_THREADS",))
    lines += [
        f"Base: `{base_rev}`; this: `{this_rev}`. "
        f"{args.rounds} rounds, each running `benchmarks.end_to_end {shlex.join(extra)}` on the base, "
        "then on this code. Each cell is our driver's ratio against SB3 measured in that same invocation "
        "(ratio of medians / median per-pair ratio), and our env steps/s.",
        "",
        "| row | round | base: ours/SB3 | this: ours/SB3 | this / base (ratio of medians) | base steps/s "
        "| this steps/s |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    summary = []
    for key in results["base"][0]:
        quotients = []
        for r in range(args.rounds):
            b, t = results["base"][r][key], results["this"][r][key]
            quotients.append(t[1] / b[1])
            lines.append(f"| {key} | {r + 1} | {b[1]:.2f}x / {b[2]:.2f}x | {t[1]:.2f}x / {t[2]:.2f}x | "
                         f"{t[1] / b[1]:.2f} | {b[0]:.0f} | {t[0]:.0f} |")
        summary.append(f"- {key}: this / base = {statistics.median(quotients):.2f} (median over rounds; "
                       + ", ".join(f"{q:.2f}" for q in quotients) + ")")
    lines += ["", "Summary (1.00 = the same speed relative to SB3):", *summary]
    write_report(args.out, lines)


if __name__ == "__main__":
    main()
