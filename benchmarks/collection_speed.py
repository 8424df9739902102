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

    python -m benchmarks.collection_speed            # defaults: climb/AntSlope-v0, 4 envs
"""

from __future__ import annotations

import multiprocessing as mp
import os
import statistics
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import torch  # noqa: E402

from algos.collector import Collector  # noqa: E402
from algos.config import NetConfig, TRPOConfig  # noqa: E402
from algos.trpo import TRPO  # noqa: E402
from benchmarks.machine import machine  # noqa: E402
from benchmarks.report import header, parser, write_report  # noqa: E402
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


NAMES = ("plain", "1 bare process", "ray x1", "ray x2", "2 bare processes")
BASELINES = ("plain", "1 bare process")


class Plain:
    """The plain collector in this process (beside the Ray client's threads)."""

    def __init__(self, args):
        self.args, self.k = args, args.envs_per_worker
        self.collector, self.weights = plain_collector(args.env, self.k, 0, args.steps)

    def __call__(self) -> tuple[float, float]:
        a = self.args
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(a.rounds):
            self.collector.set_weights(self.weights)
            self.collector.collect(a.steps)
        steps = a.rounds * a.steps * self.k
        return steps / (time.perf_counter() - t0), steps / (time.process_time() - c0)

    def close(self) -> None:
        self.collector.close()


class Bare:
    """Two plain collectors in ``multiprocessing`` processes of their own (no Ray): one alone, or both at once
    (the hardware's ceiling)."""

    def __init__(self, args):
        self.args, self.k = args, args.envs_per_worker
        ctx = mp.get_context("spawn")
        self.barrier = ctx.Barrier(3)
        self.procs = []
        for i in range(2):
            parent, child = ctx.Pipe()
            proc = ctx.Process(target=_bare_worker, daemon=True,
                               args=(child, self.barrier, args.env, self.k, args.steps, 1000 * (i + 1)))
            proc.start()
            self.procs.append((proc, parent))
        for _, conn in self.procs:
            assert conn.recv() == "ready"

    def one(self) -> tuple[float, float]:
        conn = self.procs[0][1]
        t0 = time.perf_counter()
        conn.send((self.args.rounds, False))
        _, cpu = conn.recv()
        steps = self.args.rounds * self.args.steps * self.k
        return steps / (time.perf_counter() - t0), steps / cpu

    def pair(self) -> tuple[float, float]:
        for _, conn in self.procs:
            conn.send((self.args.rounds, True))
        self.barrier.wait()
        t0 = time.perf_counter()
        results = [conn.recv() for _, conn in self.procs]
        elapsed = time.perf_counter() - t0
        steps = self.args.rounds * self.args.steps * self.k * 2
        return steps / elapsed, steps / sum(c for _, c in results)

    def close(self) -> None:
        for proc, conn in self.procs:
            conn.send(None)
            proc.join(timeout=30)


class RayWorkers:
    """Two RolloutWorker actors, driven as the TRPO loop drives them; ``n`` of them per measurement."""

    def __init__(self, args, weights: dict):
        import ray

        self.args, self.k, self.weights = args, args.envs_per_worker, weights
        spec = WorkerSpec(env_id=args.env, num_envs=self.k, base_seed=0, algo="trpo", algo_config=CFG)
        ray.init(num_cpus=max(2, os.cpu_count() or 1), include_dashboard=False, log_to_driver=False)
        cls = remote_worker_class(max_restarts=0, num_cpus=1)
        self.actors = [cls.remote(spec, i) for i in range(2)]
        self.pids = [info["pid"] for info in ray.get([a.info.remote() for a in self.actors])]

    def round(self, workers) -> None:
        import ray

        ref = ray.put(self.weights)  # one object per broadcast, passed by reference
        for w in workers:
            w.set_weights.remote(ref, 0)
        pairs = [w.sample.options(num_returns=2).remote(self.args.steps) for w in workers]
        ray.get([m for _, m in pairs])
        ray.get([b for b, _ in pairs])

    def __call__(self, n: int) -> tuple[float, float]:
        workers, pids = self.actors[:n], self.pids[:n]
        cpu0 = [proc_cpu_seconds(p) for p in pids]
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(self.args.rounds):
            self.round(workers)
        elapsed, driver_cpu = time.perf_counter() - t0, time.process_time() - c0
        cpu = driver_cpu + sum(proc_cpu_seconds(p) - c for p, c in zip(pids, cpu0, strict=True))
        steps = self.args.rounds * self.args.steps * self.k * n
        return steps / elapsed, steps / cpu

    def close(self) -> None:
        import ray

        ray.shutdown()


def measure(args) -> tuple[dict[str, list[float]], dict[str, list[float]], dict, dict]:
    """Env steps per wall second and per CPU second of every configuration, ``--repeats`` times interleaved;
    :func:`machine` before and after."""
    plain = Plain(args)
    bare = Bare(args)
    ray_workers = RayWorkers(args, plain.weights)
    ray_workers.round(ray_workers.actors)  # warm-up both
    arms = {"plain": plain, "1 bare process": bare.one, "ray x1": lambda: ray_workers(1),
            "ray x2": lambda: ray_workers(2), "2 bare processes": bare.pair}
    results: dict[str, list[float]] = {n: [] for n in NAMES}
    per_cpu: dict[str, list[float]] = {n: [] for n in NAMES}
    before = machine()
    for _ in range(args.repeats):
        for name in NAMES:
            sps, spc = arms[name]()
            results[name].append(sps)
            per_cpu[name].append(spc)
    after = machine()
    ray_workers.close()
    plain.close()
    bare.close()
    return results, per_cpu, before, after


def report(args, results: dict[str, list[float]], per_cpu: dict[str, list[float]], before: dict,
           after: dict) -> list[str]:
    k = args.envs_per_worker
    med = {name: statistics.median(v) for name, v in results.items()}
    med_cpu = {name: statistics.median(v) for name, v in per_cpu.items()}

    def ratios(name: str, baseline: str) -> tuple[float, float]:
        """(ratio of medians, median per-repeat ratio) of ``name`` against ``baseline``. Each repeat measures
        every configuration one after the other, so its own ratio is less sensitive to the host's speed
        drifting between repeats."""
        per = statistics.median(v / b for v, b in zip(results[name], results[baseline], strict=True))
        return med[name] / med[baseline], per

    lines = header("Collection speed: Ray rollout workers vs the plain single-process collector", __file__,
                   env=("OMP_NUM_THREADS",), before=before, after=after)
    lines += [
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
    for name in NAMES:
        runs = ", ".join(f"{v:.0f}" for v in results[name])
        vs = " | ".join("{:.2f}x / {:.2f}x".format(*ratios(name, b)) for b in BASELINES)
        lines.append(f"| {name} | {envs[name]} | {med[name]:.0f} | {runs} | {vs} | "
                     f"{med_cpu[name]:.0f} | {med_cpu[name] / med_cpu['plain']:.2f}x |")
    x2 = {b: ratios("ray x2", b) for b in BASELINES}
    goal = all(min(x2[b]) >= 1.7 for b in BASELINES)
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
        "(`python -m benchmarks.cpu_scaling` measures the ceiling for bare MuJoCo).",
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
    return lines


def main() -> None:
    ap = parser(__doc__, out="collection_speed.md")
    ap.add_argument("--env", default="climb/AntSlope-v0")
    ap.add_argument("--envs-per-worker", type=int, default=4)
    ap.add_argument("--steps", type=int, default=256, help="steps per env per round")
    ap.add_argument("--rounds", type=int, default=4, help="timed rounds per measurement")
    ap.add_argument("--repeats", type=int, default=7, help="interleaved measurements per configuration")
    args = ap.parse_args()
    torch.set_num_threads(1)
    write_report(args.out, report(args, *measure(args)))


if __name__ == "__main__":
    main()
