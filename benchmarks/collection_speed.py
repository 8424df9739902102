"""Collection speed: env steps per second of 1 and 2 Ray rollout workers against the plain collector.

All configurations run in ONE invocation, on the same envs (``--env``, ``--envs-per-worker`` envs in
each worker), the same policy (a 64-64 tanh Gaussian TRPO policy with observation normalizer, random
weights) and the same batch length (``--steps`` per env per round):

* ``plain``: ``algos.collector.Collector`` in this process (the single-process baseline);
* ``1 bare process``: the same collector alone in a ``multiprocessing`` process, without the Ray client
  threads that share this process with ``plain``: a second baseline, so a slow ``plain`` cannot flatter
  the Ray rows;
* ``ray x1`` / ``ray x2``: :class:`cluster.runtime.actors.RolloutWorker` actors driven the way the TRPO
  loop drives them: each round one ``ray.put`` of the weights, ``set_weights`` on every worker, one ``sample``
  per worker, and the batches fetched back (so serialisation and transfer are inside the measurement);
* ``2 bare processes``: the machine's ceiling for two collectors, without Ray: two plain collectors in two
  ``multiprocessing`` processes start each round together and run it without any transfer. Two
  processes on two cores do not run at twice one process' speed on every machine (shared caches and
  memory bandwidth, or two vCPUs that share a physical core): this row shows what the hardware allows,
  so the Ray rows can be read as the share of it that the Ray shell keeps.

Actor start-up and one warm-up round are excluded. Each configuration is measured ``--repeats`` times,
interleaved (plain, x1, x2, plain, ...) so a load spike from other processes on a shared machine hits all
of them, and the median is reported. The script writes ``benchmarks/results/collection_speed.md`` itself.

    .venv/bin/python benchmarks/collection_speed.py            # defaults: climb/AntSlope-v0, 4 envs
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import shlex
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import torch  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from machine import fmt_load, machine, write_report  # noqa: E402  (benchmarks/machine.py)

from algos.collector import Collector  # noqa: E402
from algos.config import NetConfig, TRPOConfig  # noqa: E402
from algos.trpo import TRPO  # noqa: E402
from cluster.runtime.actors import remote_worker_class  # noqa: E402
from cluster.runtime.factory import EnvFactory, WorkerSpec, env_spaces, make_worker_policy  # noqa: E402


def proc_cpu_seconds(pid: int) -> float:
    """utime + stime of a (worker) process, from /proc."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


CFG = TRPOConfig(policy_net=NetConfig((64, 64)), value_net=NetConfig((64, 64)))


def plain_collector(env_id: str, k: int, seed: int, steps: int) -> tuple[Collector, dict]:
    """The benchmark's plain collector (k envs, the 64-64 policy with seed-0 random weights), warmed up;
    returns it with the weights dict a worker would be sent."""
    spaces = env_spaces(env_id, {})
    weights = TRPO(*spaces, CFG, seed=0).policy_weights()
    col = Collector([EnvFactory(env_id)] * k, make_worker_policy("trpo", CFG, spaces, seed=seed), seed=seed)
    col.set_weights(weights)
    col.collect(steps)  # warm-up
    return col, weights


def _bare_worker(conn, barrier, env_id: str, k: int, steps: int, seed: int) -> None:
    """A plain collector in its own process: on each "go" it runs the rounds it is told and reports."""
    torch.set_num_threads(1)
    col, _ = plain_collector(env_id, k, seed, steps)
    conn.send("ready")
    while True:
        msg = conn.recv()
        if msg is None:
            break
        rounds, together = msg
        if together:
            barrier.wait()
        c0 = time.process_time()
        t0 = time.perf_counter()
        for _ in range(rounds):
            col.collect(steps)
        conn.send((time.perf_counter() - t0, time.process_time() - c0))
    col.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="climb/AntSlope-v0")
    ap.add_argument("--envs-per-worker", type=int, default=4)
    ap.add_argument("--steps", type=int, default=256, help="steps per env per round")
    ap.add_argument("--rounds", type=int, default=4, help="timed rounds per measurement")
    ap.add_argument("--repeats", type=int, default=7, help="interleaved measurements per configuration")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "collection_speed.md"))
    args = ap.parse_args()
    torch.set_num_threads(1)

    import ray

    k = args.envs_per_worker
    spec = WorkerSpec(env_id=args.env, num_envs=k, base_seed=0, algo="trpo", algo_config=CFG)

    # -- plain single-process collector ---------------------------------------------------------
    collector, weights = plain_collector(args.env, k, 0, args.steps)

    def plain() -> tuple[float, float]:
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(args.rounds):
            collector.set_weights(weights)
            collector.collect(args.steps)
        steps = args.rounds * args.steps * k
        return steps / (time.perf_counter() - t0), steps / (time.process_time() - c0)

    # -- two bare processes (no Ray): the hardware ceiling --------------------------------------
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    barrier = ctx.Barrier(3)
    bare = []
    for i in range(2):
        parent, child = ctx.Pipe()
        proc = ctx.Process(target=_bare_worker, daemon=True,
                           args=(child, barrier, args.env, k, args.steps, 1000 * (i + 1)))
        proc.start()
        bare.append((proc, parent))
    for _, conn in bare:
        assert conn.recv() == "ready"

    def bare_one() -> tuple[float, float]:
        # the plain collector alone in a process of its own (no Ray client threads beside it)
        conn = bare[0][1]
        t0 = time.perf_counter()
        conn.send((args.rounds, False))
        _, cpu = conn.recv()
        steps = args.rounds * args.steps * k
        return steps / (time.perf_counter() - t0), steps / cpu

    def bare_pair() -> tuple[float, float]:
        for _, conn in bare:
            conn.send((args.rounds, True))
        barrier.wait()
        t0 = time.perf_counter()
        results = [conn.recv() for _, conn in bare]
        elapsed = time.perf_counter() - t0
        steps = args.rounds * args.steps * k * 2
        return steps / elapsed, steps / sum(c for _, c in results)

    # -- Ray workers ----------------------------------------------------------------------------
    ray.init(num_cpus=max(2, os.cpu_count() or 1), include_dashboard=False, log_to_driver=False)
    cls = remote_worker_class(max_restarts=0, num_cpus=1)
    actors = [cls.remote(spec, i) for i in range(2)]
    pids = [info["pid"] for info in ray.get([a.info.remote() for a in actors])]

    def ray_round(workers) -> None:
        ref = ray.put(weights)  # one object per broadcast, passed by reference
        for w in workers:
            w.set_weights.remote(ref, 0)
        pairs = [w.sample.options(num_returns=2).remote(args.steps) for w in workers]
        ray.get([m for _, m in pairs])
        ray.get([b for b, _ in pairs])

    def with_workers(n: int) -> tuple[float, float]:
        workers = actors[:n]
        cpu0 = [proc_cpu_seconds(p) for p in pids[:n]]
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(args.rounds):
            ray_round(workers)
        elapsed, driver_cpu = time.perf_counter() - t0, time.process_time() - c0
        cpu = driver_cpu + sum(proc_cpu_seconds(p) - c for p, c in zip(pids[:n], cpu0, strict=True))
        steps = args.rounds * args.steps * k * n
        return steps / elapsed, steps / cpu

    ray_round(actors)  # warm-up both
    names = ("plain", "1 bare process", "ray x1", "ray x2", "2 bare processes")
    results: dict[str, list[float]] = {n: [] for n in names}
    per_cpu: dict[str, list[float]] = {n: [] for n in names}
    before = machine()
    for _ in range(args.repeats):
        for name in names:
            if name == "plain":
                sps, spc = plain()
            elif name == "2 bare processes":
                sps, spc = bare_pair()
            elif name == "1 bare process":
                sps, spc = bare_one()
            else:
                sps, spc = with_workers(int(name[-1]))
            results[name].append(sps)
            per_cpu[name].append(spc)
    after = machine()
    ray.shutdown()
    collector.close()
    for proc, conn in bare:
        conn.send(None)
        proc.join(timeout=30)

    med = {name: statistics.median(v) for name, v in results.items()}
    med_cpu = {name: statistics.median(v) for name, v in per_cpu.items()}

    def ratios(name: str, baseline: str) -> tuple[float, float]:
        """(ratio of medians, median per-repeat ratio) of ``name`` against ``baseline``. Each repeat measures
        every configuration one after the other, so its own ratio is less sensitive to the host's speed
        drifting between repeats."""
        per = statistics.median(v / b for v, b in zip(results[name], results[baseline], strict=True))
        return med[name] / med[baseline], per

    baselines = ("plain", "1 bare process")
    goal = all(min(ratios("ray x2", b)) >= 1.7 for b in baselines)
    command = "OMP_NUM_THREADS=1 .venv/bin/python benchmarks/collection_speed.py " + " ".join(
        shlex.quote(a) for a in sys.argv[1:])
    lines = [
        "# Collection speed: Ray rollout workers vs the plain single-process collector",
        "",
        f"Command: `{command.strip()}`",
        "",
        f"Date (UTC): {dt.datetime.now(dt.UTC).strftime('%Y-%m-%d %H:%M')}; machine: "
        f"nproc={before['nproc']}, CPU: {before['cpu']}; Python {before['python']}, torch {before['torch']}.",
        f"Load average (1/5/15 min) before: {fmt_load(before)}, after: {fmt_load(after)}.",
        "",
        f"Env `{args.env}`, {k} envs per worker (the plain collector also steps {k} envs), "
        f"{args.steps} steps per env per round, {args.rounds} rounds per measurement, median of "
        f"{args.repeats} interleaved measurements. Policy: 64-64 tanh Gaussian + observation normalizer. "
        "Ratios: of medians / median of the per-repeat ratios.",
        "",
        "| configuration | envs | env steps/s (median) | all measurements | vs plain | vs 1 bare process "
        "| env steps per CPU s (median) | CPU efficiency vs plain |",
        "|---|---:|---:|---|---:|---:|---:|---:|",
    ]
    envs = {"plain": k, "1 bare process": k, "ray x1": k, "ray x2": 2 * k, "2 bare processes": 2 * k}
    for name in names:
        runs = ", ".join(f"{v:.0f}" for v in results[name])
        vs = " | ".join("{:.2f}x / {:.2f}x".format(*ratios(name, b)) for b in baselines)
        lines.append(f"| {name} | {envs[name]} | {med[name]:.0f} | {runs} | {vs} | "
                     f"{med_cpu[name]:.0f} | {med_cpu[name] / med_cpu['plain']:.2f}x |")
    x2 = {b: ratios("ray x2", b) for b in baselines}
    ceiling = ratios("2 bare processes", "1 bare process")
    lines += [
        "",
        "Goal: 2 workers >= 1.7x one process, against both baselines and by both ratios: "
        f"**{'met' if goal else 'NOT met'}** (vs plain {x2['plain'][0]:.2f}x / {x2['plain'][1]:.2f}x, "
        "vs the collector alone in a bare process "
        f"{x2['1 bare process'][0]:.2f}x / {x2['1 bare process'][1]:.2f}x). `plain` shares its process "
        "with the Ray client's threads (which also count in its CPU time); the bare process does not, so it "
        "is the fairer single-process baseline.",
        "",
        f"The hardware's ceiling: two bare processes reached {ceiling[0]:.2f}x / {ceiling[1]:.2f}x one "
        "bare process in the same run; the two Ray workers reached "
        f"{med['ray x2'] / med['2 bare processes']:.0%} of the two bare processes' throughput "
        "(`benchmarks/cpu_scaling.py` measures the ceiling for bare MuJoCo).",
        "",
        "CPU s: CPU time of this process plus the worker processes (from /proc) during the measurement: the "
        "CPU efficiency column shows the cost of the Ray shell (serialisation, transfer, task overhead) and "
        "is much less sensitive to other load than the wall-clock columns.",
        "",
        ("Notes: the machine's cores were shared with other processes during the run (see the load average);"
         if before["load"][0] > 1.0 else
         "Notes: the load average before the run was low (no other jobs);")
        + " on a machine with fewer free cores than workers, two workers cannot run in parallel and the"
        " ratio is bounded by the free cores, not by the code.",
    ]
    write_report(args.out, lines)


if __name__ == "__main__":
    main()
