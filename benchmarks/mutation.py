"""Mutation testing of the learning code with mutmut: how many single-line bugs the fast tests catch.

Not part of ``make test`` (hours on two cores for everything). For each target (a source file and the
fast tests that guard it) this copies the packages and tests into a scratch folder, runs ``mutmut run``
there with the target's tests only, and writes a report: the score per file and every surviving mutant
with its diff and a one-line verdict from ``benchmarks/mutation_verdicts.yaml`` (written by whoever
read the mutant: ``equivalent: ...`` or ``missing test: ...``, then the test that now kills it).

    python -m benchmarks.mutation                         # every target, one core
    python -m benchmarks.mutation --targets maths ddpg    # some of them
    python -m benchmarks.mutation --list                  # the targets and their tests
    python -m benchmarks.mutation --max-children 2 --out benchmarks/results/mutation.md
    python -m benchmarks.mutation --workdir /tmp/mut --keep ...          # keep mutmut's results, then
    python -m benchmarks.mutation --workdir /tmp/mut --keep --reuse ...  # rerun only the survivors
    python -m benchmarks.mutation --from-raw                             # the report of every target's
                                                                         # last run, new verdicts

mutmut works in the scratch folder (``--workdir``, default a temporary folder that is deleted afterwards
unless ``--keep``); of the repository only the report and ``benchmarks/results/raw/mutation/<target>.json``
are written. That file keeps a target's last run (date, the SHA-256 of the source it mutated, every
mutant's status, the survivors' diffs), so that targets run in different sessions make one report
(``--from-raw``), which says where a source has changed since its run.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import yaml

from benchmarks.report import RESULTS, header, parser, utc_now, write_report
from benchmarks.report import ROOT as REPO

PACKAGES = ("algos", "climb", "cluster", "curricula")
VERDICTS = REPO / "benchmarks" / "mutation_verdicts.yaml"
RAW = RESULTS / "raw" / "mutation"


@dataclass(frozen=True)
class Target:
    source: str
    tests: tuple[str, ...]


TARGETS: dict[str, Target] = {
    "maths": Target("algos/maths.py", ("tests/algos/test_maths.py", "tests/algos/test_update_paths.py")),
    "trpo": Target("algos/trpo.py", ("tests/algos/test_trpo.py", "tests/algos/test_trpo_paths.py",
                                     "tests/algos/test_update_paths.py",
                                     "tests/algos/test_trpo_vs_sb3.py", "tests/algos/test_transfer.py",
                                     "tests/algos/test_algorithm_protocol.py")),
    "ddpg": Target("algos/ddpg.py", ("tests/algos/test_ddpg.py", "tests/algos/test_ddpg_paths.py",
                                     "tests/algos/test_update_paths.py",
                                     "tests/algos/test_transfer.py",
                                     "tests/algos/test_algorithm_protocol.py")),
    "exploration": Target("algos/exploration.py", ("tests/algos/test_exploration.py",)),
    "polyrl": Target("algos/polyrl.py", ("tests/algos/test_exploration.py",
                                         "tests/algos/test_update_paths.py")),
    "transfer": Target("algos/transfer.py", ("tests/algos/test_transfer.py",)),
    "threshold": Target("curricula/threshold.py", ("tests/curricula",)),
    "terrain_levels": Target("curricula/terrain_levels.py", ("tests/curricula",)),
    "schedule": Target("curricula/schedule.py", ("tests/curricula",)),
    "learning_progress": Target("curricula/learning_progress.py", ("tests/curricula",)),
    "curricula_base": Target("curricula/base.py", ("tests/curricula",)),
}

_STATUS = re.compile(r"^\s*(?P<name>\S+__mutmut_\d+):\s*(?P<status>[a-z ]+?)\s*$")


def _prepare(work: Path, target: Target) -> None:
    for package in PACKAGES:
        shutil.copytree(REPO / package, work / package, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(REPO / "tests", work / "tests", ignore=shutil.ignore_patterns("__pycache__"))
    package = target.source.split("/")[0]
    others = [p for p in PACKAGES if p != package]
    text = (REPO / "pyproject.toml").read_text()
    text = text.split("[tool.pytest.ini_options]")[0]  # mutmut passes its own pytest arguments
    text += (
        "\n[tool.pytest.ini_options]\n"
        'markers = ["slow: end-to-end or learning tests"]\n'
        "\n[tool.mutmut]\n"
        f"source_paths = [{package!r}]\n"
        f"only_mutate = [{target.source!r}]\n"
        f"also_copy = {others!r}\n"
        f"pytest_add_cli_args_test_selection = {list(target.tests)!r}\n"
        'pytest_add_cli_args = ["-q", "-p", "no:cacheprovider", "-m", "not slow", "--timeout=300"]\n'
    )
    (work / "pyproject.toml").write_text(text)


def _mutmut(work: Path, *args: str, timeout: float | None = None) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": ""}
    return subprocess.run([sys.executable, "-m", "mutmut", *args], cwd=work, env=env, capture_output=True,
                          text=True, timeout=timeout)


def _statuses(work: Path) -> dict[str, str]:
    listing = _mutmut(work, "results", "--all", "true")
    statuses: dict[str, str] = {}
    for line in listing.stdout.splitlines():
        m = _STATUS.match(line)
        if m:
            statuses[m["name"]] = m["status"]
    return statuses


def _refresh_tests(work: Path) -> None:
    """This checkout's tests into a kept scratch folder (and mutmut's copy of it), sources untouched."""
    for dest in (work / "tests", work / "mutants" / "tests"):
        if dest.exists():
            shutil.rmtree(dest)
        shutil.copytree(REPO / "tests", dest, ignore=shutil.ignore_patterns("__pycache__"))


def run_target(name: str, target: Target, workdir: Path, max_children: int, reuse: bool = False) -> dict:
    """Mutate ``target`` and run its tests against every mutant. ``reuse``: the scratch folder of an
    earlier run of the same sources is kept; only its surviving mutants run again, against this
    checkout's tests (killed ones stay killed: tests are only ever added or tightened)."""
    work = workdir / name
    start = time.perf_counter()
    if reuse and (work / "mutants").is_dir():
        if (work / target.source).read_text() != (REPO / target.source).read_text():
            raise SystemExit(f"--reuse: {work / target.source} differs from this checkout's; rerun in full")
        _refresh_tests(work)
        # mutmut forgets the other mutants' results when it runs a selection: keep them here
        saved = work / "statuses.json"
        before = json.loads(saved.read_text()) if saved.is_file() else _statuses(work)
        alive = [m for m, status in before.items() if status in ("survived", "no tests")]
        run = _mutmut(work, "run", "--max-children", str(max_children), *alive) if alive else None
        now = _statuses(work)
        statuses = {**before, **{m: now[m] for m in alive if m in now}}
    else:
        if work.exists():
            shutil.rmtree(work)
        work.mkdir(parents=True)
        _prepare(work, target)
        run = _mutmut(work, "run", "--max-children", str(max_children))
        statuses = _statuses(work)
    seconds = time.perf_counter() - start
    (work / "statuses.json").write_text(json.dumps(statuses))
    survivors = {}
    for mutant, status in statuses.items():
        if status in ("survived", "no tests"):
            survivors[mutant] = _mutmut(work, "show", mutant).stdout.strip()
    if run is not None and run.returncode != 0 and not statuses:
        raise RuntimeError(f"mutmut run failed for {name}:\n{run.stdout[-3000:]}\n{run.stderr[-3000:]}")
    result = {"name": name, "target": target, "statuses": statuses, "survivors": survivors,
              "seconds": seconds, "date": utc_now(),
              "source_sha256": _sha256((work / target.source).read_text())}
    save_raw(result, max_children)
    return result


def _sha256(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()


def counts_of(result: dict) -> dict[str, int]:
    """Mutants per status: from the statuses, or the counts of a run whose statuses were not kept."""
    if "statuses" not in result:
        return dict(result["counts"])
    counts: dict[str, int] = {}
    for status in result["statuses"].values():
        counts[status] = counts.get(status, 0) + 1
    return counts


def save_raw(result: dict, max_children: int, raw: Path = RAW) -> Path:
    raw.mkdir(parents=True, exist_ok=True)
    keep = {k: v for k, v in result.items() if k != "target"}
    keep.update(source=result["target"].source, tests=list(result["target"].tests), max_children=max_children)
    text = json.dumps(keep, indent=1, sort_keys=True, ensure_ascii=False) + "\n"
    return write_report(raw / f"{result['name']}.json", text, echo=False)


def load_raw(name: str, raw: Path = RAW) -> dict | None:
    """A target's last run from ``raw``, with ``target`` as it was run and ``changed`` when the source in
    this checkout differs from the one mutated; None when the target has no saved run."""
    path = raw / f"{name}.json"
    if not path.is_file():
        return None
    result = json.loads(path.read_text())
    result["target"] = Target(result["source"], tuple(result["tests"]))
    result["changed"] = _sha256((REPO / result["source"]).read_text()) != result["source_sha256"]
    return result


def _verdicts() -> dict[str, str]:
    if not VERDICTS.is_file():
        return {}
    return {str(k): str(v) for k, v in (yaml.safe_load(VERDICTS.read_text()) or {}).items()}


def report(results: list[dict], argv: list[str], max_children: int) -> str:
    verdicts = _verdicts()
    lines = header("Mutation testing of the learning code (mutmut)", __file__, argv, packages=("mutmut",))
    lines += [
        f"Max children (mutants at a time): {max_children}.",
        "",
        "Each mutant is one small change mutmut makes to one line (an operator, a constant, a keyword). "
        "*killed*: a fast test (`-m 'not slow'`) of the file's tests failed; *survived*: all passed. "
        "Score = killed / (killed + survived); timeouts count as killed, *no tests* (no listed test "
        "runs that function) as survived. Of the survivors, *later tests* have the verdict `missing test: "
        "...` or `killed by ...`: a test written after the run, which whoever judged the mutant checked "
        "against it; *equivalent* (or `message wording only`) cannot change behaviour beyond an error "
        "message's text. *After verdicts* = (killed + later tests) / (killed + "
        "survived) is the score once those tests run, before the next full run confirms it. *Run*: the "
        "date of the target's run (UTC), marked *source changed since* where the file differs now from "
        "the one mutated.",
        "",
        "| file | tests | mutants | killed | survived | timeout | no tests | score | later tests | "
        "equivalent | unjudged | after verdicts | minutes | run |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        counts = counts_of(r)
        killed = counts.get("killed", 0) + counts.get("timeout", 0)
        alive = counts.get("survived", 0) + counts.get("no tests", 0)
        score = killed / (killed + alive) if killed + alive else float("nan")
        tests = ", ".join(f"`{Path(t).name}`" for t in r["target"].tests)
        said = [verdicts.get(m, "") for m in r["survivors"]]
        later = sum(v.startswith(("missing test", "killed by")) for v in said)
        equivalent = sum(v.startswith(("equivalent", "message wording")) for v in said)
        after = (killed + later) / (killed + alive) if killed + alive else float("nan")
        seconds = r.get("seconds")
        minutes = f"{seconds / 60:.1f}" if seconds is not None else "(earlier run)"
        run = r.get("date", "") + (" (source changed since)" if r.get("changed") else "")
        lines.append(
            f"| `{r['target'].source}` | {tests} | {sum(counts.values())} | {counts.get('killed', 0)} | "
            f"{counts.get('survived', 0)} | {counts.get('timeout', 0)} | {counts.get('no tests', 0)} | "
            f"{score:.1%} | {later} | {equivalent} | {len(said) - later - equivalent} | {after:.1%} | "
            f"{minutes} | {run} |"
        )
    table_end = len(lines)
    lines += ["", "## Surviving mutants", ""]
    unjudged = 0
    for r in results:
        if not r["survivors"]:
            continue
        lines += [f"### {r['target'].source}", ""]
        for mutant, diff in sorted(r["survivors"].items(), key=lambda kv: _mutant_number(kv[0])):
            verdict = verdicts.get(mutant)
            unjudged += verdict is None
            lines += [f"- `{mutant}`: {verdict or '**no verdict yet**'}", "", "```diff", *_diff_body(diff),
                      "```", ""]
    lines.insert(table_end, f"\nSurvivors without a verdict: {unjudged}.")
    return "\n".join(lines) + "\n"


def _mutant_number(name: str) -> tuple[str, int]:
    head, _, number = name.rpartition("__mutmut_")
    return head, int(number) if number.isdigit() else 0


def _diff_body(diff: str) -> list[str]:
    keep = [line for line in diff.splitlines() if line.startswith(("+", "-", "@@")) and not
            line.startswith(("+++", "---"))]
    return keep or diff.splitlines()[:20]


def parse_args(argv: list[str]):
    p = parser(__doc__, out="mutation.md")
    p.add_argument("--targets", nargs="+", choices=sorted(TARGETS), default=list(TARGETS))
    p.add_argument("--max-children", type=int, default=1, help="parallel mutants (default 1)")
    p.add_argument("--workdir", type=Path, default=None, help="scratch folder (default: a temporary one)")
    p.add_argument("--keep", action="store_true", help="keep the scratch folder")
    p.add_argument("--reuse", action="store_true",
                   help="with --workdir of an earlier --keep run: rerun only its survivors against "
                        "this checkout's tests (sources must be unchanged)")
    p.add_argument("--from-raw", action="store_true",
                   help="running nothing: the report of each target's last run saved in "
                        "benchmarks/results/raw/mutation/, with the current verdicts")
    p.add_argument("--list", action="store_true", help="print the targets and exit")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    args = parse_args(argv)
    if args.list:
        for name, target in TARGETS.items():
            print(f"{name:<18} {target.source:<32} {' '.join(target.tests)}")
        return 0
    if args.from_raw:
        results = [r for r in (load_raw(name) for name in args.targets) if r is not None]
        missing = sorted(set(args.targets) - {r["name"] for r in results})
        if missing:
            print(f"mutation: no saved run of {' '.join(missing)}", flush=True)
        write_report(args.out, report(results, argv, args.max_children), echo=False)
        print(f"mutation: report in {args.out}")
        return 0
    workdir = args.workdir or Path(tempfile.mkdtemp(prefix="climb-mutation-"))
    results = []
    try:
        for name in args.targets:
            print(f"mutation: {name} ...", flush=True)
            results.append(run_target(name, TARGETS[name], workdir, args.max_children, args.reuse))
            survived = len(results[-1]["survivors"])
            print(f"mutation: {name}: {len(results[-1]['statuses'])} mutants, {survived} alive, "
                  f"{results[-1]['seconds'] / 60:.1f} min", flush=True)
            write_report(args.out, report(results, argv, args.max_children), echo=False)
    finally:
        if not args.keep and args.workdir is None:
            shutil.rmtree(workdir, ignore_errors=True)
    print(f"mutation: report in {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
