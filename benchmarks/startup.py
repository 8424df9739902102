"""Start-up of a local run: from the start of ``climb train`` to the first env step, phase by phase.

Each repeat is a fresh process (``python benchmarks/startup.py --child ...``, spawned by this script in the
folder of the checkout it measures, with ``PYTHONPATH`` pointing at that checkout) that runs
``cluster.commands.cli.main(["train", CONFIG, "--set", ...])`` exactly as ``climb train`` does: local
single-node mode (the embedded ``ray.init(address="local", ...)`` of ``cluster/runtime/driver.py``), the
shipped config shrunk to one short iteration (``--set``), no progress bar. The child wraps, without changing
them, the functions the start-up goes through and notes the wall-clock time (``time.time()``, one clock for
all processes of the machine) at which each was entered and left:

==========================  ==========================================================================
phase                       from ... to ...
==========================  ==========================================================================
python + imports            the parent's ``Popen`` -> ``cluster.commands.cli``, ``cluster.runtime.driver``
                            (torch, Ray, gymnasium, MuJoCo, ...) imported
config + env check          ``cli.main`` entered -> ``cluster.runtime.driver.train`` entered (load_config,
                            ``check_env``: one env built and reset at every curriculum level)
ray.init                    the embedded Ray started (``ray.init`` returned)
prepare                     ``cluster.runtime.prepare.prepare`` (env spaces, actor specs)
actors                      ``cluster.runtime.startup.start_actors`` (``Run._start_actors`` in older
                            checkouts): the learner and every rollout worker up (process, imports,
                            algorithm, envs); see the per-actor lines below
run setup                   the rest of ``Run.__init__`` (a resume's restore, TensorBoard writer, ...)
first weights -> step       the loop's first ``get_weights`` / ``set_weights`` -> the first env step
==========================  ==========================================================================

The first env step is when the first ``RolloutWorker.sample`` began (the time its result arrived in the
driver minus the ``sample_time`` the worker reported). Per actor (from Ray's task timeline,
``ray.timeline()``, read before the actors are stopped): when its creation was submitted, when its
constructor began (process start-up, imports) and how long the constructor took (algorithm / envs).

``--baseline DIR`` measures a second checkout too (e.g. ``git worktree add --detach ../startup-base HEAD``),
the two alternating repeat by repeat (ABAB...), so the machine's other jobs hit both alike. Every child
checks that its driver and its Ray workers imported ``cluster`` from the checkout it measures.
The report goes to ``benchmarks/results/startup.md``.

    python -m benchmarks.startup --repeats 5 --baseline ../startup-base
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

PHASES = [
    ("imports", "python + imports"),
    ("check", "config + env check"),
    ("ray_init", "ray.init"),
    ("prepare", "prepare"),
    ("actors", "actors (learner + workers up)"),
    ("run_setup", "run setup (TensorBoard, ...)"),
    ("first_step", "first weights -> first env step"),
]

#: the shipped config shrunk to one iteration of 8 steps per env (2 workers x 4 envs)
DEFAULT_SETS = ["train.total_steps=64", "train.steps_per_iteration=64", "logging.eval_every=0",
                "checkpoint.every=0"]


# -- child: one measured start-up ---------------------------------------------------------------------
def child(args) -> None:
    t_spawn = float(args.t_spawn)
    tree = Path(args.tree).resolve()  # this process's folder and first on PYTHONPATH (see run_child)
    marks: dict[str, float] = {}

    import ray

    import cluster.commands.cli as cli
    import cluster.runtime.driver as driver
    import cluster.runtime.pool as pool_mod
    import cluster.runtime.run as run_mod
    marks["imported"] = time.time()
    assert Path(driver.__file__).resolve().is_relative_to(tree), driver.__file__

    def around(obj, name, key):
        real = getattr(obj, name)

        def wrapper(*a, **k):
            marks.setdefault(f"{key}_in", time.time())
            try:
                return real(*a, **k)
            finally:
                marks.setdefault(f"{key}_out", time.time())
        setattr(obj, name, wrapper)

    around(driver, "train", "train")
    around(ray, "init", "ray_init")
    around(driver, "prepare", "prepare")
    if hasattr(run_mod.Run, "_start_actors"):  # a baseline from before cluster.runtime.startup
        around(run_mod.Run, "_start_actors", "actors")
    else:
        around(run_mod, "start_actors", "actors")
    around(run_mod.Run, "__init__", "run")

    pool_cls = pool_mod.WorkerPool
    real_fetch = pool_cls.fetch_meta

    def fetch_meta(self, i, meta_ref, *a, **k):
        meta = real_fetch(self, i, meta_ref, *a, **k)
        if meta is not None and "first_sample" not in marks:
            marks["first_sample"] = time.time() - float(meta.get("sample_time", 0.0))
            marks["cpu_s"] = tree_cpu_seconds(os.getpid())
        return meta
    pool_cls.fetch_meta = fetch_meta

    extra: dict = {}
    real_close = run_mod.Run.close

    def close(self):
        # before the actors are killed: their task events reach the GCS about once a second
        try:
            time.sleep(1.5)
            extra["timeline"] = ray.timeline()

            @ray.remote(num_cpus=0)
            def where():
                import cluster.runtime.actors
                return cluster.runtime.actors.__file__
            extra["worker_cluster_file"] = ray.get(where.remote(), timeout=120)
        except Exception as err:  # noqa: BLE001 - the timings stand without it
            extra["timeline_error"] = repr(err)
        return real_close(self)
    run_mod.Run.close = close

    logdir = tempfile.mkdtemp(prefix="startup_")
    argv = ["train", args.config, "--no-progress", "--logdir", logdir]
    for item in args.set:
        argv += ["--set", item]
    marks["main_in"] = time.time()
    code = cli.main(argv)
    out = {"t_spawn": t_spawn, "marks": marks, "code": code, "tree": str(tree),
           "worker_cluster_file": extra.get("worker_cluster_file"),
           "timeline_error": extra.get("timeline_error"),
           "actors": actor_lines(extra.get("timeline") or [])}
    Path(args.out).write_text(json.dumps(out))


def tree_cpu_seconds(root: int) -> float:
    """CPU seconds (user + system) used so far by ``root`` and every live process below it: the driver, the
    Ray processes it started, the actors' processes (the raylet's children)."""
    parent: dict[int, int] = {}
    used: dict[int, float] = {}
    tick = os.sysconf("SC_CLK_TCK")
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            fields = Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue
        parent[int(entry)] = int(fields[1])
        used[int(entry)] = (int(fields[11]) + int(fields[12])) / tick
    total = 0.0
    for pid in used:
        p = pid
        while p not in (0, 1, root) and p in parent:
            p = parent[p]
        if p == root:
            total += used[pid]
    return total


def actor_lines(events: list[dict]) -> list[dict]:
    """Per actor constructor: its class, when it began and how long it took (epoch seconds)."""
    out = []
    for e in events:
        cat = str(e.get("cat", ""))
        if cat.startswith("task::") and cat.endswith(".__init__"):
            out.append({"cls": cat[len("task::"):-len(".__init__")], "start": e["ts"] / 1e6,
                        "dur": e.get("dur", 0.0) / 1e6, "tid": e.get("tid")})
    return sorted(out, key=lambda a: a["start"])


# -- parent --------------------------------------------------------------------------------------------
def phases(res: dict) -> dict[str, float]:
    m = res["marks"]
    return {
        "imports": m["imported"] - res["t_spawn"],
        "check": m["train_in"] - m["main_in"],
        "ray_init": m["ray_init_out"] - m["ray_init_in"],
        "prepare": m["prepare_out"] - m["prepare_in"],
        "actors": m["actors_out"] - m["actors_in"],
        "run_setup": m["run_out"] - m["actors_out"],
        "first_step": m["first_sample"] - m["run_out"],
        "total": m["first_sample"] - res["t_spawn"],
        "cpu_s": m["cpu_s"],
    }


def actor_summary(res: dict) -> dict[str, float]:
    """Seconds after ``start_actors`` began: the learner's and the last worker's constructor (start, end)."""
    t0 = res["marks"]["actors_in"]
    out: dict[str, float] = {}
    for cls in ("Learner", "RolloutWorker"):
        mine = [a for a in res["actors"] if a["cls"] == cls]
        if mine:
            out[f"{cls}_begin"] = max(a["start"] for a in mine) - t0
            out[f"{cls}_init"] = max(a["dur"] for a in mine)
            out[f"{cls}_end"] = max(a["start"] + a["dur"] for a in mine) - t0
            out[f"{cls}_n"] = len(mine)
    return out


def run_child(tree: Path, args, out: Path) -> dict:
    """One measured start-up of ``tree``: this file run as a script (it imports nothing of the repository at
    its top, so ``cluster`` comes from ``tree``, first on ``PYTHONPATH``), in ``tree``'s folder (Ray adds the
    driver's current folder to its workers' ``sys.path``)."""
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", "--tree", str(tree), "--out", str(out),
           "--config", args.config]
    for item in args.set:
        cmd += ["--set", item]
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(tree), env.get("PYTHONPATH", "")) if p)
    t_spawn = time.time()
    proc = subprocess.run(cmd + ["--t-spawn", repr(t_spawn)], cwd=tree, env=env, capture_output=True,
                          text=True, timeout=600)
    if proc.returncode != 0:
        raise RuntimeError(f"child for {tree} failed ({proc.returncode}):\n{proc.stderr[-4000:]}")
    res = json.loads(out.read_text())
    wfile = res.get("worker_cluster_file")
    if wfile is None or not Path(wfile).resolve().is_relative_to(tree.resolve()):
        raise RuntimeError(f"the Ray workers of the child for {tree} imported cluster from {wfile} "
                           f"({res.get('timeline_error')})")
    res["phases"] = phases(res)
    res["actor_summary"] = actor_summary(res)
    return res


def med(values: list[float]) -> float:
    return statistics.median(values) if values else float("nan")


def fmt(x: float) -> str:
    return "-" if x != x else f"{x:.2f}"


def parse_args():
    p = argparse.ArgumentParser(prog="python -m benchmarks.startup", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--tree", default=str(ROOT), help=argparse.SUPPRESS)
    p.add_argument("--out", help=argparse.SUPPRESS)
    p.add_argument("--t-spawn", help=argparse.SUPPRESS)
    p.add_argument("--config", default="default", help="shipped config name or YAML file (default: default)")
    p.add_argument("--set", action="append", default=None,
                   help=f"config overrides (default: {' '.join(DEFAULT_SETS)})")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--baseline", default=None,
                   help="a second checkout to measure the same way (e.g. a git worktree of HEAD)")
    p.add_argument("--also", action="append", default=[], metavar="LABEL=DIR",
                   help="one more checkout to measure the same way (a what-if)")
    p.add_argument("--pause", type=float, default=5.0,
                   help="seconds between two repeats (the last run's Ray processes exit)")
    p.add_argument("--report", default=str(ROOT / "benchmarks" / "results" / "startup.md"))
    args = p.parse_args()
    if args.set is None:
        args.set = list(DEFAULT_SETS)
    return args


def main() -> None:
    args = parse_args()
    if args.child:
        child(args)
        return
    # not at the top: the child runs this file as a script, where benchmarks/ may be of another checkout
    from benchmarks.machine import machine
    from benchmarks.report import write_report

    trees = {"this checkout": ROOT}
    if args.baseline:
        trees = {"baseline": Path(args.baseline).resolve(), "this checkout": ROOT}
    for item in args.also:
        label, _, folder = item.partition("=")
        trees[label] = Path(folder).resolve()
    m0 = machine()
    results: dict[str, list[dict]] = {name: [] for name in trees}
    tmp = Path(tempfile.mkdtemp(prefix="startup_bench_"))
    for r in range(args.repeats):
        for name, tree in trees.items():
            time.sleep(args.pause)
            res = run_child(tree, args, tmp / f"{name.replace(' ', '_')}_{r}.json")
            results[name].append(res)
            ph = res["phases"]
            print(f"[{r + 1}/{args.repeats}] {name}: total {ph['total']:.2f} s, cpu {ph['cpu_s']:.1f} s  "
                  + "  ".join(f"{k} {ph[k]:.2f}" for k, _ in PHASES), flush=True)
    write_report(args.report, report(args, trees, results, m0, machine()))
    (tmp / "results.json").write_text(json.dumps(results, indent=1, default=str))
    print(f"raw results: {tmp / 'results.json'}")


def report(args, trees: dict[str, Path], results: dict[str, list[dict]], m0: dict, m1: dict) -> list[str]:
    from benchmarks.report import header

    lines = header("Start-up of a local run: `climb train` to the first env step", __file__,
                   packages=("ray",), before=m0, after=m1)
    lines += [
        f"Run: `climb train {args.config} " + " ".join(f"--set {shlex.quote(s)}" for s in args.set)
        + " --no-progress` in local single-node mode (embedded Ray), each repeat a fresh process; "
        f"{args.repeats} repeats per checkout" + (", the checkouts alternating" if len(trees) > 1 else "")
        + ". Seconds, medians (min-max). The machine is shared with other jobs.",
        "",
    ]
    names = list(trees)
    head = "| phase | " + " | ".join(names) + " |"
    lines += [head, "|" + "---|" * (len(names) + 1)]
    for key, label in PHASES + [("total", "**total: to the first env step**"),
                                ("cpu_s", "CPU seconds used by then (driver, Ray, actors)")]:
        cells = []
        for name in names:
            vals = [res["phases"][key] for res in results[name]]
            cells.append(f"{fmt(med(vals))} ({fmt(min(vals))}-{fmt(max(vals))})")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    lines += ["", "Inside the actors phase (seconds after it began; medians): when the learner's and the "
              "last worker's constructor began (process start-up and imports before it), how long it took "
              "(algorithm / envs), and when it ended.", ""]
    keys = [("Learner_begin", "learner constructor begins"), ("Learner_init", "learner constructor"),
            ("Learner_end", "learner ready"), ("RolloutWorker_begin", "last worker constructor begins"),
            ("RolloutWorker_init", "longest worker constructor"), ("RolloutWorker_end", "last worker ready")]
    lines += [head, "|" + "---|" * (len(names) + 1)]
    for key, label in keys:
        cells = [fmt(med([res["actor_summary"].get(key, float("nan")) for res in results[name]]))
                 for name in names]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    lines += ["", "Per repeat (total seconds): " + "; ".join(
        f"{name}: " + ", ".join(f"{res['phases']['total']:.2f}" for res in results[name]) for name in names),
        "", "Phases: see `python -m benchmarks.startup --help`.", ""]
    return lines


if __name__ == "__main__":
    main()
