"""How much two processes get out of this machine's cores, per kind of work (the ceiling of section 8).

The collection and end-to-end speed goals ask two worker processes for 1.7x one process. Whether a
machine can give that depends on the work: vCPUs that share a physical core's floating-point units
(hyperthread siblings on the host, or a host that packs VMs) scale integer-bound code well and
floating-point-bound code badly. This script runs three kinds of work for ``--seconds`` each, first in one
process, then in ``--procs`` processes at once, alternating ``--rounds`` times, and reports the throughput
of the processes together against one process alone:

* ``python``: a pure-Python counting loop (the interpreter; integer work, no memory traffic);
* ``matmul``: 256x400 @ 400x300 float32 products in torch, one thread (the DDPG learner's arithmetic);
* ``mj_step``: bare ``mujoco.mj_step(nstep=5)`` of Gymnasium's Ant-v5 with random controls (the rollout
  workers' physics, without any of our code).

A ratio near the process count means the cores are really separate for that work; the ``mj_step`` ratio is
the most any rollout-worker code can reach against one process on this machine.

    OMP_NUM_THREADS=1 python -m benchmarks.cpu_scaling
"""

from __future__ import annotations

import multiprocessing as mp
import os
import statistics
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

from benchmarks.machine import machine  # noqa: E402
from benchmarks.report import header, parser, write_report  # noqa: E402

KINDS = ("python", "matmul", "mj_step")


def _work(kind: str, seconds: float, start, out) -> None:
    """Run ``kind`` for ``seconds`` after ``start`` is set; put the number of work units done in ``out``."""
    if kind == "python":
        def unit():
            n = 0
            for _ in range(10_000):
                n += 1
    elif kind == "matmul":
        import torch

        torch.set_num_threads(1)
        a, b = torch.randn(256, 400), torch.randn(400, 300)

        def unit():
            a @ b
    else:
        import gymnasium as gym
        import mujoco
        import numpy as np

        env = gym.make("Ant-v5")
        env.reset(seed=0)
        m, d = env.unwrapped.model, env.unwrapped.data
        rng = np.random.default_rng(os.getpid())
        count = [0]

        def unit():
            d.ctrl[:] = rng.uniform(-1.0, 1.0, m.nu)
            mujoco.mj_step(m, d, nstep=5)
            count[0] += 1
            if count[0] % 1000 == 0:  # keep the Ant in a physical state (random controls tip it over)
                mujoco.mj_resetData(m, d)
                mujoco.mj_forward(m, d)
    for _ in range(20):  # warm-up (imports, caches)
        unit()
    start.wait()
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        unit()
        n += 1
    out.put(n / (time.perf_counter() - t0))


def rate(kind: str, procs: int, seconds: float) -> float:
    """Units per second of ``procs`` processes running ``kind`` at the same time, summed."""
    ctx = mp.get_context("spawn")
    start, out = ctx.Event(), ctx.Queue()
    ps = [ctx.Process(target=_work, args=(kind, seconds, start, out)) for _ in range(procs)]
    for p in ps:
        p.start()
    time.sleep(3.0)  # let every process finish its imports and warm-up before the clock starts
    start.set()
    total = sum(out.get(timeout=seconds + 120) for _ in ps)
    for p in ps:
        p.join()
    return total


def main() -> None:
    ap = parser(__doc__, out="cpu_scaling.md")
    ap.add_argument("--seconds", type=float, default=4.0)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--procs", type=int, default=2)
    args = ap.parse_args()

    m0 = machine()
    results: dict[str, dict[int, list[float]]] = {k: {1: [], args.procs: []} for k in KINDS}
    for r in range(args.rounds):
        for kind in KINDS:
            for procs in (1, args.procs):
                results[kind][procs].append(rate(kind, procs, args.seconds))
                print(f"round {r + 1} {kind} x{procs}: {results[kind][procs][-1]:.0f} units/s", flush=True)
    write_report(args.out, report(args, results, m0, machine()))


def report(args, results: dict[str, dict[int, list[float]]], m0: dict, m1: dict) -> list[str]:
    units = {"python": "loops of 10k increments", "matmul": "256x400x300 products",
             "mj_step": "Ant-v5 env steps"}
    lines = header(f"CPU scaling: what {args.procs} processes get against one, per kind of work", __file__,
                   env=("OMP_NUM_THREADS",), packages=("mujoco",), before=m0, after=m1)
    lines += [
        f"{args.seconds:g} s per measurement, {args.rounds} rounds alternating 1 and {args.procs} processes; "
        "the ratio divides the medians (all processes' units per second together, against one process), the "
        "per-round column divides each round's two measurements (less sensitive to the host drifting).",
        "",
        f"| work | unit | 1 process (median) | {args.procs} processes together (median) | ratio | "
        f"per-round ratios (median) | all 1-process | all {args.procs}-process |",
        "|---|---|---:|---:|---:|---|---|---|",
    ]
    for kind in KINDS:
        one, many = results[kind][1], results[kind][args.procs]
        ratio = statistics.median(many) / statistics.median(one)
        rounds = [b / a for a, b in zip(one, many, strict=True)]
        lines.append(f"| {kind} | {units[kind]} | {statistics.median(one):.0f} | "
                     f"{statistics.median(many):.0f} | {ratio:.2f}x | "
                     f"{', '.join(f'{x:.2f}' for x in rounds)} ({statistics.median(rounds):.2f}x) | "
                     f"{', '.join(f'{x:.0f}' for x in one)} | {', '.join(f'{x:.0f}' for x in many)} |")
    lines += [
        "",
        "Reading: the `mj_step` ratio bounds what any number of rollout workers can gain over one process "
        "here (the collection goal asks 1.7x of two workers). When `python` scales near the process count "
        "and `mj_step` or `matmul` does not, the cores are not short of time slices: the processes share "
        "floating-point execution resources (for example two vCPUs that are hyperthread siblings on the "
        "host). On a shared host the ratios also move with the neighbours' load: compare rounds.",
    ]
    return lines


if __name__ == "__main__":
    main()
