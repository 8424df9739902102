"""The shared head and tail of every benchmark: its command line, the first lines of its report, the writing.

Every report in ``benchmarks/results/`` starts the same way (:func:`header`): what it measured (the title),
the command that produced it as it reruns from the repository root (``python -m benchmarks.NAME ARGS``),
the date and the git commit, the machine and the versions, the load average. :func:`write_report` writes a
report whole or not at all (a temporary file beside it, then renamed), so an interrupted run never leaves
half a report, and :func:`parser` gives a script its argument parser with ``--help`` showing its docstring.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import shlex
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

from benchmarks.machine import describe, fmt_load, machine

ROOT = Path(__file__).resolve().parents[1]
#: where the reports go
RESULTS = ROOT / "benchmarks" / "results"


def parser(doc: str | None, out: str | None = None) -> argparse.ArgumentParser:
    """An argument parser whose ``--help`` prints ``doc`` (the script's docstring) as written, its usage line
    the command that runs it; with ``out``, the option ``--out`` (default ``benchmarks/results/<out>``)."""
    script = Path(sys.argv[0]).resolve()
    prog = f"python -m benchmarks.{script.stem}" if script.parent == RESULTS.parent else None
    p = argparse.ArgumentParser(prog=prog, description=doc,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    if out is not None:
        p.add_argument("--out", type=Path, default=RESULTS / out,
                       help=f"the report to write (default: benchmarks/results/{out})")
    return p


def command(script: str, argv: Sequence[str] | None = None, env: Sequence[str] = ()) -> str:
    """The shell line that reruns a benchmark from the repository root, e.g.
    ``OMP_NUM_THREADS=1 python -m benchmarks.speed --rounds 3``. ``script``: the benchmark's ``__file__`` (or
    its name); ``argv``: its arguments (default: this process's); ``env``: variables written in front with
    their value here, those that are set."""
    args = list(sys.argv[1:] if argv is None else argv)
    assigns = [f"{name}={shlex.quote(os.environ[name])}" for name in env if name in os.environ]
    return " ".join([*assigns, "python", "-m", f"benchmarks.{Path(script).stem}", *map(shlex.quote, args)])


def utc_now() -> str:
    return f"{dt.datetime.now(dt.UTC):%Y-%m-%d %H:%M}"


def git_commit() -> str:
    """This checkout's commit, with ``-dirty`` when tracked files differ from it (``unknown`` outside git)."""
    try:
        proc = subprocess.run(["git", "describe", "--always", "--dirty", "--exclude", "*"], cwd=ROOT,
                              capture_output=True, text=True, check=False)
    except OSError:
        return "unknown"
    return proc.stdout.strip() or "unknown"


def header(title: str, script: str, argv: Sequence[str] | None = None, *, env: Sequence[str] = (),
           packages: Sequence[str] = (), before: dict | None = None, after: dict | None = None,
           started: str | None = None) -> list[str]:
    """The first lines of a report, a blank line last: ``# title``, the command (:func:`command` of
    ``script``, ``argv`` and ``env``), the date (``started``: when the measurement began, else only now) and
    the commit, the machine with the versions of Python, torch and ``packages``, and the load average
    (``before`` / ``after``: :func:`benchmarks.machine.machine` at the start and the end of the measurement;
    ``before`` defaults to now)."""
    m = before if before is not None else machine()
    date = f"started {started}, finished {utc_now()}" if started else utc_now()
    load = f" before: {fmt_load(m)}, after: {fmt_load(after)}" if after is not None else f": {fmt_load(m)}"
    return [
        f"# {title}",
        "",
        f"Command: `{command(script, argv, env)}`",
        f"Date (UTC): {date}; git commit {git_commit()}.",
        f"Machine: {describe(m, packages)}.",
        f"Load average (1/5/15 min){load}.",
        "",
    ]


def write_report(out: str | Path, lines: Sequence[str] | str, echo: bool = True) -> Path:
    """Write a report (its lines, or its text) to ``out`` whole: into a temporary file in the same folder
    (created when missing), then renamed over ``out``. ``echo``: print it too. Returns ``out``."""
    path = Path(out)
    text = lines if isinstance(lines, str) else "\n".join(lines) + "\n"
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        tmp.write_text(text)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    if echo:
        print(text, end="")
    return path
