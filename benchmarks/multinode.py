"""Several Ray nodes: what the cross-node transfer costs per iteration, and a paper estimate of scaling.

Part 1, measured. One Ray cluster of two nodes on this machine (``ray.cluster_utils.Cluster``: each node
its own raylet and object store, talking over loopback TCP) holds two sets of ``--workers`` rollout
workers (``cluster.runtime.pool.WorkerPool``, the run's own code) and one learner actor on the head node:

* ``one node``: all workers on the head node, with the learner and the driver;
* ``two nodes``: the same number of workers, half of them on the second node (``workers.placement:
  spread``): their batches cross into the head node's object store, the weights cross the other way.

Both sets use the same cores (the logical CPUs of the two nodes are the machine's), so only the layout
differs. One iteration is the synchronous loop's collection: the learner's weights to every worker
(``set_weights``), one ``sample(--steps)`` per worker, the metadata through the pool, then every batch
onto the learner's node (``Learner.prefetch``, which is how the run hands batches over), timed apart as
the transfer. The layouts alternate within each round (ABBA order over the rounds), so a load spike from
the machine's other jobs hits both; medians and per-round ratios are reported. Also measured, in this
process (plain classes, no Ray): one TRPO update of the default experiment's batch (its policy step and
its deferred value fit), and DDPG's gradient steps per chunk for the 400-300 networks of
``configs/hopper_ddpg.yaml`` on the same env; and the driver's CPU time per worker per iteration.

Part 2, on paper. From those bytes and times, env steps/s of TRPO (``configs/default.yaml``: 16384 steps
per iteration, 4 envs per worker) and DDPG (chunks of 64 steps, one gradient step per env step) for 2 to 64
workers, each worker on a core of its own, with a network of ``--gbit`` Gbit/s into the learner's node.
See the report for the model. The script writes ``benchmarks/results/multinode.md`` itself.

    nice -n 10 python -m benchmarks.multinode            # defaults: 2 workers x 4 envs, 512 steps
"""

from __future__ import annotations

import dataclasses
import os
import statistics
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import torch  # noqa: E402

from algos.storage import TransitionBatch  # noqa: E402
from benchmarks.machine import machine  # noqa: E402
from benchmarks.report import ROOT, header, parser, write_report  # noqa: E402
from cluster.config.loader import load_config  # noqa: E402
from cluster.runtime.actors import Learner  # noqa: E402
from cluster.runtime.backend import RayBackend  # noqa: E402
from cluster.runtime.pool import WorkerPool  # noqa: E402
from cluster.runtime.prepare import prepare  # noqa: E402

LAYOUTS = ("one node", "two nodes")
SCALE = (2, 4, 8, 16, 32, 64)


def nbytes(obj) -> int:
    """Bytes of the arrays in a TransitionBatch or a weights dict."""
    if dataclasses.is_dataclass(obj):
        obj = {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)}
    return int(sum(v.nbytes for v in obj.values() if isinstance(v, np.ndarray)))


# -- part 1: the two layouts ------------------------------------------------------------------------------


def start_cluster(workers: int):
    """Head: the driver, the learner, all of ``one node`` and half of ``two nodes``; a second node: the other
    half. Custom resources keep each set where it belongs."""
    import ray
    from ray.cluster_utils import Cluster

    half = workers // 2
    cluster = Cluster(initialize_head=True, head_node_args={
        "num_cpus": 2 * workers + 1, "include_dashboard": False,
        "resources": {"learner": 1, "one": workers, "two": workers - half},
        "object_store_memory": 512 * 1024**2})
    cluster.add_node(num_cpus=workers, resources={"two": half}, object_store_memory=512 * 1024**2)
    ray.init(address=cluster.address, log_to_driver=False)
    return cluster


def make_actors(args, run_dir: Path):
    """The learner and the two worker sets, built from the default experiment's specs."""
    cfg = load_config(ROOT / "configs/default.yaml", [
        f"workers.num_workers={args.workers}", f"workers.envs_per_worker={args.envs_per_worker}",
        f"train.steps_per_iteration={args.workers * args.envs_per_worker * args.steps}"])
    setup = prepare(cfg, run_dir)
    backend = RayBackend()
    learner = backend.start_actor(Learner, setup.learner_spec, num_cpus=1, resources={"learner": 1})
    pools = {name: WorkerPool(setup.worker_spec, args.workers, 0, 1.0, backend=backend, spread=True,
                              resources={res: 1})
             for name, res in zip(LAYOUTS, ("one", "two"), strict=True)}
    return backend, learner, pools


def iteration(backend, learner, pool, steps: int) -> dict:
    """One collection as the synchronous loop does it; wall, transfer and driver CPU seconds."""
    c0, t0 = time.process_time(), time.perf_counter()
    version_ref, weights_ref = learner.get_weights.options(num_returns=2).remote()
    version = backend.get(version_ref)
    pool.set_weights(weights_ref, version)
    pairs = [pool.submit(i, steps) for i in range(len(pool))]
    metas = [pool.fetch_meta(i, meta_ref, expect_version=version) for i, (_, meta_ref) in enumerate(pairs)]
    if any(m is None for m in metas):
        raise RuntimeError("a worker restarted during the benchmark")
    t1 = time.perf_counter()
    backend.get(learner.prefetch.remote(*[batch for batch, _ in pairs]))
    t2 = time.perf_counter()
    slowest = max(m["sample_time"] for m in metas)
    return {"wall": t2 - t0, "transfer": t2 - t1, "driver_cpu": time.process_time() - c0,
            "steps": sum(m["steps"] for m in metas), "sample": slowest, "overhead": t2 - t0 - slowest,
            "env_rate": statistics.median(m["steps"] / m["sample_time"] for m in metas),
            "batch_ref": pairs[0][0], "weights_ref": weights_ref}


def measure_layouts(args, backend, learner, pools) -> tuple[dict, dict]:
    """``--rounds`` rounds, both layouts in each (ABBA); per layout the list of iteration results."""
    for pool in pools.values():
        iteration(backend, learner, pool, args.steps)  # warm-up
    results: dict[str, list[dict]] = {name: [] for name in LAYOUTS}
    for r in range(args.rounds):
        for name in LAYOUTS if r % 2 == 0 else LAYOUTS[::-1]:
            results[name].append(iteration(backend, learner, pools[name], args.steps))
    last = results["one node"][-1]
    sizes = {"batch": nbytes(backend.get(last["batch_ref"])),
             "weights": nbytes(backend.get(last["weights_ref"]))}
    return results, sizes


# -- learner times, in this process -----------------------------------------------------------------------


def random_batch(t: int, n: int, obs_dim: int, act_dim: int, rng) -> TransitionBatch:
    z = np.zeros((t, n), dtype=bool)
    return TransitionBatch(obs=rng.standard_normal((t, n, obs_dim)),
                           actions=rng.uniform(-1, 1, (t, n, act_dim)), rewards=rng.standard_normal((t, n)),
                           next_obs=rng.standard_normal((t, n, obs_dim)), terminated=z, truncated=z,
                           exploratory=z)


def learner_times(run_dir: Path, repeats: int) -> dict:
    """TRPO's update of the default batch (policy step, deferred value fit) and DDPG's seconds per
    gradient step (400-300 nets, batch 256), median of ``repeats``; one torch thread, random data of the
    right shape."""
    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    trpo = Learner(prepare(load_config(ROOT / "configs/default.yaml"), run_dir / "trpo").learner_spec)
    s = trpo.spec
    per_env = 16384 // 8
    policy, value = [], []
    for _ in range(repeats):
        batch = random_batch(per_env, 8, s.obs_dim, s.act_dim, rng)
        t0 = time.perf_counter()
        trpo.update(batch, defer=True)
        t1 = time.perf_counter()
        trpo.finish_update()
        policy.append(t1 - t0)
        value.append(time.perf_counter() - t1)
    ddpg_cfg = load_config(ROOT / "configs/hopper_ddpg.yaml", [
        "env.id=climb/AntSlope-v0", "env.kwargs={course: slope-9, reward_mode: climb}",
        "algo.learning_starts=0"])
    ddpg = Learner(prepare(ddpg_cfg, run_dir / "ddpg").learner_spec)
    ddpg.update(random_batch(512, 1, s.obs_dim, s.act_dim, rng))  # fill past one batch
    per_step = []
    for _ in range(repeats):
        chunk = random_batch(64, 1, s.obs_dim, s.act_dim, rng)
        t0 = time.perf_counter()
        steps = ddpg.update(chunk)["grad_steps"]
        per_step.append((time.perf_counter() - t0) / steps)
    return {"trpo_policy": statistics.median(policy), "trpo_value": statistics.median(value),
            "ddpg_step": statistics.median(per_step), "ddpg_weights": nbytes(ddpg.get_weights()[1])}


# -- part 2: on paper --------------------------------------------------------------------------------------


def trpo_row(w: int, m: dict, bandwidth: float) -> dict:
    """Seconds per iteration of TRPO with ``w`` workers (default experiment: S = 16384, K = 4)."""
    s = 16384
    t_c = s / (w * m["env_rate"])
    t_n = (s * m["bytes_per_step"] + w * m["trpo_weights"]) / bandwidth
    t_d = w * m["driver_per_worker"]
    parts = {"collection": max(t_c, m["trpo_value"]), "network": t_n, "driver": t_d,
             "learner": m["trpo_policy"] + max(0.0, m["trpo_value"] - t_c)}
    total = t_c + t_n + t_d + m["trpo_policy"] + max(0.0, m["trpo_value"] - t_c)
    limit = max(("collection", t_c), ("learner", m["trpo_policy"] + max(0.0, m["trpo_value"] - t_c)),
                ("network", t_n), ("driver", t_d), key=lambda kv: kv[1])[0]
    return {"w": w, "t_c": t_c, "t_n": t_n, "t_d": t_d, "total": total, "sps": s / total, "limit": limit,
            "parts": parts}


def ddpg_row(w: int, m: dict, bandwidth: float) -> dict:
    """Env steps/s of DDPG with ``w`` workers: the least of what each part can handle (chunks of 64 steps,
    one env per worker, weights to the worker after every chunk, one gradient step per env step)."""
    chunk = 64
    caps = {"collection": w * m["env_rate"], "learner": 1.0 / m["ddpg_step"],
            "driver": chunk / m["driver_per_worker"],
            "network": bandwidth / (m["bytes_per_step"] + m["ddpg_weights"] / chunk)}
    limit = min(caps, key=caps.get)
    return {"w": w, **caps, "sps": caps[limit], "limit": limit}


# -- report ------------------------------------------------------------------------------------------------


def med(rows: list[dict], key: str) -> float:
    return statistics.median(r[key] for r in rows)


def part1_lines(args, results: dict, sizes: dict, m: dict) -> list[str]:
    one, two = results["one node"], results["two nodes"]
    per_round = [b["steps"] / b["wall"] / (a["steps"] / a["wall"]) for a, b in zip(one, two, strict=True)]
    ratio = statistics.median(per_round)
    stepping = statistics.median(b["env_rate"] / a["env_rate"] for a, b in zip(one, two, strict=True))
    half = args.workers // 2
    crossed = half * sizes["batch"]
    extra = med(two, "transfer") - med(one, "transfer")
    lines = [
        "## 1. Measured: one node against two nodes of this machine",
        "",
        f"{args.workers} workers x {args.envs_per_worker} envs (`climb/AntSlope-v0`, the default "
        f"experiment's 64-64 policy), {args.steps} steps per env per iteration "
        f"({args.workers * args.envs_per_worker * args.steps} env steps), {args.rounds} rounds, the two "
        "layouts alternating (ABBA).",
        "",
        "| layout | env steps/s (median) | every round | transfer to the learner (ms, median) "
        "| driver CPU per iteration (ms, median) | slowest sample (s, median) | iteration minus slowest "
        "sample (ms, median) | env steps/s inside `sample`, per worker (median) |",
        "|---|---:|---|---:|---:|---:|---:|---:|",
    ]
    for name in LAYOUTS:
        rows = results[name]
        every = ", ".join(f"{r['steps'] / r['wall']:.0f}" for r in rows)
        lines.append(f"| {name} | {med(rows, 'steps') / med(rows, 'wall'):.0f} | {every} | "
                     f"{1e3 * med(rows, 'transfer'):.1f} | {1e3 * med(rows, 'driver_cpu'):.1f} | "
                     f"{med(rows, 'sample'):.2f} | {1e3 * med(rows, 'overhead'):.1f} | "
                     f"{med(rows, 'env_rate'):.0f} |")
    lines += [
        "",
        f"Two nodes / one node, median of the per-round ratios: **{ratio:.3f}x** env steps/s (rounds: "
        f"{min(per_round):.2f}x to {max(per_round):.2f}x). The workers' own stepping inside `sample`, where "
        f"nothing crosses a node, differed by {stepping:.3f}x (median per-round ratio): what the other jobs "
        "on the machine did to the two layouts, not their transfer. Per iteration "
        f"{crossed / 1e6:.2f} MB of batches cross to the learner's node ({half} of {args.workers} batches of "
        f"{sizes['batch'] / 1e6:.2f} MB, {m['bytes_per_step']:.0f} bytes per env step) and the weights "
        f"({sizes['weights'] / 1e3:.1f} kB, under Ray's 100 KiB limit for objects passed inline) to {half} "
        "worker(s); the transfer "
        f"step took {1e3 * extra:+.1f} ms more than on one node"
        + (f" (an effective {crossed / extra / 1e9:.2f} GB/s over loopback, call latency included)."
           if extra > 0 else "."),
        "",
        f"Learner, in this process with one torch thread: TRPO update of 16384 steps (default experiment) "
        f"{m['trpo_policy']:.2f} s policy step + {m['trpo_value']:.2f} s deferred value fit; DDPG "
        f"{1e3 * m['ddpg_step']:.1f} ms per gradient step (400-300, batch 256; actor weights "
        f"{m['ddpg_weights'] / 1e6:.2f} MB). Worker: {m['env_rate']:.0f} env steps/s inside `sample` (median "
        f"per worker, one node). Driver: {1e3 * m['driver_per_worker']:.2f} ms CPU per worker per iteration.",
    ]
    return lines


def part2_lines(args, m: dict, title: str, source: str) -> list[str]:
    """The paper estimate from the values ``m`` (``source`` says where they come from)."""
    bw = args.gbit * 1e9 / 8
    lines = [
        f"### {title}",
        "",
        f"Each worker on a core of its own at {m['env_rate']:.0f} env steps/s; DDPG "
        f"{1e3 * m['ddpg_step']:.1f} ms per gradient step; TRPO {m['trpo_policy']:.2f} s policy step + "
        f"{m['trpo_value']:.2f} s value fit ({source}). A network of {args.gbit:g} Gbit/s "
        f"({bw / 1e9:.2f} GB/s) into the learner's node, every byte counted as if nothing overlapped; the "
        "driver's measured CPU per worker and call round. The learner on the CPU, one thread (a GPU learner "
        "is not measured here).",
        "",
        "TRPO (S = 16384 env steps per iteration, 4 envs per worker): iteration = max(collection S / (W r), "
        "deferred value fit) + transfer (S b + W weights) / bandwidth + W x driver per worker + policy step.",
        "",
        "| workers | collection (s) | transfer (s) | driver (s) | iteration (s) | env steps/s | limit |",
        "|---:|---:|---:|---:|---:|---:|---|",
    ]
    trpo = [trpo_row(w, m, bw) for w in SCALE]
    for r in trpo:
        lines.append(f"| {r['w']} | {r['t_c']:.3f} | {r['t_n']:.4f} | {r['t_d']:.4f} | {r['total']:.3f} | "
                     f"{r['sps']:.0f} | {r['limit']} |")
    lines += [
        "",
        "DDPG (chunks of 64 steps, 1 env per worker, weights after every chunk, one gradient step per env "
        "step): env steps/s = the least of the workers' W r, the learner's 1 / (s per gradient step), the "
        "driver's 64 / (CPU s per chunk, taken as the per-worker call round above) and the network's "
        "bandwidth / (b + weights / 64).",
        "",
        "| workers | collection | learner | driver | network | env steps/s | limit |",
        "|---:|---:|---:|---:|---:|---:|---|",
    ]
    ddpg = [ddpg_row(w, m, bw) for w in SCALE]
    for r in ddpg:
        lines.append(f"| {r['w']} | {r['collection']:.0f} | {r['learner']:.0f} | {r['driver']:.0f} | "
                     f"{r['network']:.0f} | {r['sps']:.0f} | {r['limit']} |")
    first = next((r["w"] for r in trpo if r["limit"] != "collection"), None)
    best = max(trpo, key=lambda r: r["sps"])
    reading = "Reading: TRPO grows with the workers while the collection is the limit"
    if first is None:
        reading += ", up to 64 workers."
    else:
        reading += (f"; from {first} workers on, the learner is (its policy step, which never overlaps, "
                    "plus what of the value fit no longer hides behind the shorter collection): at most "
                    f"{best['sps']:.0f} env steps/s ({best['w']} workers)")
        reading += (", and more workers only add the driver's calls." if trpo[-1]["sps"] < best["sps"]
                    else ".")
    held = ddpg[-1]["limit"]
    since = next(r["w"] for r in ddpg if all(q["limit"] == held for q in ddpg if q["w"] >= r["w"]))
    reading += f" DDPG is held by its {held} at {ddpg[-1]['sps']:.0f} env steps/s from {since} workers on."
    share = max(r["t_n"] / r["total"] for r in trpo)
    net = any(r["limit"] == "network" for r in trpo + ddpg)
    reading += (f" The network is {'the limit in some rows' if net else 'the limit in no row'} at this "
                f"bandwidth (TRPO's transfer: at most {share:.1%} of an iteration).")
    lines += ["", reading]
    return lines


def main() -> None:
    ap = parser(__doc__, out="multinode.md")
    ap.add_argument("--workers", type=int, default=2, help="workers in each layout (half of them cross)")
    ap.add_argument("--envs-per-worker", type=int, default=4)
    ap.add_argument("--steps", type=int, default=512, help="steps per env per iteration")
    ap.add_argument("--rounds", type=int, default=8, help="rounds, each with both layouts")
    ap.add_argument("--learner-repeats", type=int, default=3)
    ap.add_argument("--gbit", type=float, default=10.0, help="network into the learner's node (paper part)")
    ap.add_argument("--env-rate", type=float, default=None,
                    help="paper part: env steps/s per worker instead of the measured one")
    ap.add_argument("--ddpg-step-ms", type=float, default=None,
                    help="paper part: ms per DDPG gradient step instead of the measured one")
    ap.add_argument("--given-source", default="as given on the command line",
                    help="where --env-rate / --ddpg-step-ms come from (printed in the report)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    before = machine()
    results, sizes, m = measure(args)
    write_report(args.out, report(args, results, sizes, m, before, machine()))


def measure(args) -> tuple[dict, dict, dict]:
    """Part 1's iterations per layout, the batch and weights sizes, and the values part 2 takes."""
    import ray

    with tempfile.TemporaryDirectory() as tmp:
        cluster = start_cluster(args.workers)
        try:
            backend, learner, pools = make_actors(args, Path(tmp) / "run")
            nodes = {name: sorted({s.node_id for s in pool.slots}) for name, pool in pools.items()}
            assert len(nodes["one node"]) == 1 and len(nodes["two nodes"]) == 2, nodes
            results, sizes = measure_layouts(args, backend, learner, pools)
            for pool in pools.values():
                pool.shutdown()
        finally:
            ray.shutdown()
            cluster.shutdown()
        m = learner_times(Path(tmp), args.learner_repeats)
    one = results["one node"]
    m.update(env_rate=med(one, "env_rate"), driver_per_worker=med(one, "driver_cpu") / args.workers,
             bytes_per_step=sizes["batch"] / (args.envs_per_worker * args.steps),
             trpo_weights=sizes["weights"])
    return results, sizes, m


def report(args, results: dict, sizes: dict, m: dict, before: dict, after: dict) -> list[str]:
    given = dict(m)
    if args.env_rate:
        given["env_rate"] = args.env_rate
    if args.ddpg_step_ms:
        given["ddpg_step"] = args.ddpg_step_ms / 1e3
    lines = header("Several Ray nodes: the cost of crossing nodes, and how far the workers scale", __file__,
                   env=("OMP_NUM_THREADS",), packages=("ray",), before=before, after=after)
    lines += [
        *part1_lines(args, results, sizes, m),
        "",
        "## 2. On paper: 2 to 64 workers",
        "",
        *part2_lines(args, m, "With this run's measurements", "measured above, on this loaded machine"),
    ]
    if given != m:
        lines += ["", *part2_lines(args, given, "With the given worker and learner speeds",
                                   f"worker and DDPG speeds {args.given_source}; the TRPO learner as "
                                   "measured")]
    return lines


if __name__ == "__main__":
    main()
