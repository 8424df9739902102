"""benchmarks/ is a package run as ``python -m benchmarks.NAME``: no ``sys.path`` edits, siblings imported as
``benchmarks.X``, the docs' commands in that form, and the shared report head and writer (benchmarks.report).

The sources are read with :mod:`ast`; only benchmarks.report is imported.
"""

from __future__ import annotations

import ast
import os
import re
from pathlib import Path

import pytest

from benchmarks import report

REPO = Path(__file__).resolve().parents[1]
SCRIPTS = sorted((REPO / "benchmarks").glob("*.py"))
SIBLINGS = {p.stem for p in SCRIPTS} - {"__init__"}


@pytest.mark.parametrize("path", SCRIPTS, ids=lambda p: p.name)
def test_a_benchmark_neither_edits_sys_path_nor_imports_a_sibling_as_a_top_level_module(path: Path):
    tree = ast.parse(path.read_text())
    edits = [node.lineno for node in ast.walk(tree) if isinstance(node, ast.Attribute) and node.attr == "path"
             and isinstance(node.value, ast.Name) and node.value.id == "sys"]
    assert not edits, f"{path.name}: sys.path at lines {edits}"
    bare = [node.lineno for node in ast.walk(tree)
            if (isinstance(node, ast.ImportFrom) and not node.level and node.module in SIBLINGS)
            or (isinstance(node, ast.Import) and any(a.name in SIBLINGS for a in node.names))]
    assert not bare, f"{path.name}: a sibling imported as a top-level module at lines {bare} (benchmarks.X)"


def test_the_docs_run_benchmarks_as_modules():
    old = re.compile(r"python\S*\s+benchmarks/\w+\.py")
    for path in [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]:
        found = old.findall(path.read_text(encoding="utf-8"))
        assert not found, f"{path.relative_to(REPO)}: {found} (python -m benchmarks.NAME)"


def test_the_command_reruns_the_benchmark_from_the_repository_root(monkeypatch):
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    monkeypatch.delenv("MKL_NUM_THREADS", raising=False)
    cmd = report.command(str(REPO / "benchmarks" / "level_grid.py"), ["ckpt.pt", "--run", "a b=c"],
                         env=("OMP_NUM_THREADS", "MKL_NUM_THREADS"))
    assert cmd == "OMP_NUM_THREADS=1 python -m benchmarks.level_grid ckpt.pt --run 'a b=c'"
    assert report.command("speed", []) == "python -m benchmarks.speed"


def test_the_header_names_what_how_when_where(monkeypatch):
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    before = {"nproc": 2, "cpu": "CPU X", "python": "3.11.7", "torch": "2.13.0", "load": (1.0, 0.5, 0.25)}
    after = dict(before, load=(2.0, 1.0, 0.5))
    lines = report.header("A title", "env_speed", ["--steps", "5"], packages=("numpy",), before=before,
                          after=after, started="2026-01-01 00:00")
    assert lines[:3] == ["# A title", "", "Command: `python -m benchmarks.env_speed --steps 5`"]
    assert lines[3].startswith("Date (UTC): started 2026-01-01 00:00, finished ")
    assert "; git commit " in lines[3]
    assert lines[4].startswith("Machine: nproc=2, CPU: CPU X; Python 3.11.7, torch 2.13.0, numpy ")
    assert lines[5] == "Load average (1/5/15 min) before: 1.00/0.50/0.25, after: 2.00/1.00/0.50."
    assert lines[6] == ""


def test_a_report_is_written_whole(tmp_path):
    out = tmp_path / "new" / "r.md"
    assert report.write_report(out, ["# r", "a"], echo=False) == out
    assert out.read_text() == "# r\na\n"
    report.write_report(out, "text\n", echo=False)
    assert out.read_text() == "text\n" and os.listdir(out.parent) == ["r.md"]
