"""Training speed against what the cores give bare environments: one run, every arm interleaved.

Each round measures, one after another on the same machine:

* **ceiling**: ``--workers`` processes, each stepping ``--envs-per-worker`` plain ``gym.make(--env)``
  envs with uniform random actions (no policy, no learner, no Ray): the most env steps per second the
  cores give this env;
* **ours TRPO**: ``cluster.runtime.driver.train`` with ``--workers`` rollout workers x ``--envs-per-worker``
  envs and ``--trpo-batch`` env steps per update (64-64 tanh nets, the settings of
  ``benchmarks.end_to_end``), env steps per second over the training loop (Ray start-up excluded,
  reported apart), and how the CPU seconds split between the learner, the workers and the driver;
* **sb3-contrib TRPO**: one env in-process, the same batch and update settings;
* **ours DDPG** and **SB3 DDPG** (``--ddpg-steps``, one gradient step per env step, 400-300 nets);
* optionally **RLlib PPO** (``--rllib-python``: a Python with ``ray[rllib]`` installed, e.g. a separate
  venv; RLlib is not a dependency of this project), same workers x envs layout and batch.

A row gives the median over rounds and its ratio to the ceiling of the same round (median of the
per-round ratios), with every measurement listed. Goal (issue 13): ours TRPO >= 0.85 of the ceiling,
its learner <= 10% of the run's CPU seconds. The DDPG gradient step against its arithmetic floor is
measured by ``benchmarks.learner_step`` (``benchmarks/results/learner_step.md``).

    OMP_NUM_THREADS=1 python -m benchmarks.speed            # ~10 minutes on 2 cores

Writes ``benchmarks/results/speed.md``.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

from benchmarks.end_to_end import ours, sb3  # noqa: E402
from benchmarks.machine import machine  # noqa: E402
from benchmarks.report import header, parser, write_report  # noqa: E402

GOAL_TRPO = 0.85
GOAL_LEARNER_CPU = 0.10


# ------------------------------------------------------------------------------------------------
# the ceiling: bare envs in parallel processes
# ------------------------------------------------------------------------------------------------
def _bare_worker(env_id: str, n_envs: int, steps: int, seed: int, start, out) -> None:
    os.environ["OMP_NUM_THREADS"] = "1"
    import gymnasium as gym
    import numpy as np

    envs = [gym.make(env_id) for _ in range(n_envs)]
    for k, e in enumerate(envs):
        e.reset(seed=seed + k)
    rng = np.random.default_rng(seed)
    low, high = envs[0].action_space.low, envs[0].action_space.high
    start.wait()
    t0 = time.perf_counter()
    for _ in range(steps):
        for e in envs:
            _, _, term, trunc, _ = e.step(rng.uniform(low, high).astype(np.float32))
            if term or trunc:
                e.reset()
    out.put(time.perf_counter() - t0)


def ceiling(args) -> dict:
    """``--workers`` processes x ``--envs-per-worker`` bare envs, ``--ceiling-steps`` steps per env."""
    ctx = mp.get_context("spawn")
    start, out = ctx.Barrier(args.workers + 1), ctx.Queue()
    procs = [ctx.Process(target=_bare_worker, args=(args.env, args.envs_per_worker, args.ceiling_steps,
                                                    1000 * i, start, out)) for i in range(args.workers)]
    for p in procs:
        p.start()
    start.wait()  # every process has built its envs
    times = [out.get() for _ in procs]
    for p in procs:
        p.join()
    steps = args.workers * args.envs_per_worker * args.ceiling_steps
    return {"steps": steps, "loop_s": max(times), "sps": steps / max(times)}


def iteration_scalars(run_dir: Path) -> dict:
    """Per-iteration env steps/s and learner seconds from the run's TensorBoard file."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(run_dir))
    acc.Reload()
    tags = acc.Tags()["scalars"]
    return {key: [e.value for e in acc.Scalars(tag)] if tag in tags else []
            for key, tag in (("iter_sps", "perf/env_steps_per_sec"),
                             ("iter_learner_s", "perf/learner_update_sec"), ("iter_s", "perf/iteration_sec"))}


# ------------------------------------------------------------------------------------------------
# RLlib PPO (optional, another Python)
# ------------------------------------------------------------------------------------------------
RLLIB_SCRIPT = r'''
import json, sys, time, os
os.environ.setdefault("OMP_NUM_THREADS", "1")
import ray
from ray.rllib.algorithms.ppo import PPOConfig
env, workers, envs, batch, iters, epochs, mb = sys.argv[1], *map(int, sys.argv[2:8])
ray.init(num_cpus=workers + 1, include_dashboard=False)
cfg = (PPOConfig().environment(env).framework("torch")
       .env_runners(num_env_runners=workers, num_envs_per_env_runner=envs)
       .training(train_batch_size_per_learner=batch, num_epochs=epochs, minibatch_size=mb,
                 model={"fcnet_hiddens": [64, 64], "fcnet_activation": "tanh"}))
algo = cfg.build_algo()
algo.train()  # first iteration: start-up, excluded
t0 = time.perf_counter(); steps = 0
for _ in range(iters):
    r = algo.train()
    steps += int(r["env_runners"]["num_env_steps_sampled"])
print("RESULT " + json.dumps({"steps": steps, "loop_s": time.perf_counter() - t0}))
'''


def rllib(args, epochs: int, minibatch: int) -> dict:
    cmd = [args.rllib_python, "-c", RLLIB_SCRIPT, args.env, str(args.workers), str(args.envs_per_worker),
           str(args.trpo_batch), str(args.rllib_iters), str(epochs), str(minibatch)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=1800,
                          env=dict(os.environ, OMP_NUM_THREADS="1"))
    line = next((x for x in proc.stdout.splitlines() if x.startswith("RESULT ")), None)
    if line is None:
        raise RuntimeError(f"RLlib arm failed (exit {proc.returncode}):\n{proc.stderr[-3000:]}")
    res = json.loads(line[len("RESULT "):])
    res["sps"] = res["steps"] / res["loop_s"]
    return res


# ------------------------------------------------------------------------------------------------
def run_arm(arm: str, args, logdir: Path) -> dict:
    """One measurement of ``arm`` (our runs write their folders under ``logdir``)."""
    if arm == "ceiling":
        return ceiling(args)
    if arm == "ours-trpo":
        r = ours("trpo", args, logdir, 1)
        r.update(iteration_scalars(logdir / "ours_trpo_1"))
        return r
    if arm == "sb3-trpo":
        sb3_steps = args.trpo_batch * args.sb3_trpo_iterations
        return sb3("trpo", argparse.Namespace(**{**vars(args), "trpo_steps": sb3_steps}), 1)
    if arm == "ours-ddpg":
        return ours("ddpg", args, logdir, 1)
    if arm == "sb3-ddpg":
        return sb3("ddpg", args, 1)
    if arm == "rllib-ppo":
        return rllib(args, 10, 128)
    if arm == "rllib-ppo-1step":
        return rllib(args, 1, args.trpo_batch)
    raise SystemExit(f"unknown arm {arm!r}")


def main() -> None:
    ap = parser(__doc__, out="speed.md")
    ap.add_argument("--env", default="Ant-v5")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--envs-per-worker", type=int, default=4)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--arms", default="ceiling,ours-trpo,sb3-trpo,ours-ddpg,sb3-ddpg",
                    help="comma list (rllib-ppo, rllib-ppo-1step need --rllib-python)")
    ap.add_argument("--ceiling-steps", type=int, default=2048, help="steps per env of the ceiling arm")
    ap.add_argument("--trpo-batch", type=int, default=16384)
    ap.add_argument("--trpo-iterations", type=int, default=6)
    ap.add_argument("--sb3-trpo-iterations", type=int, default=2)
    ap.add_argument("--trpo-set", action="append", default=[], metavar="FIELD=VALUE",
                    help="algo field of our TRPO (YAML value), repeatable, e.g. fisher_max_samples=0")
    ap.add_argument("--ddpg-steps", type=int, default=3000)
    ap.add_argument("--ddpg-learning-starts", type=int, default=1000)
    ap.add_argument("--chunk-steps", type=int, default=64)
    ap.add_argument("--rllib-python", default=None)
    ap.add_argument("--rllib-iters", type=int, default=4)
    args = ap.parse_args()
    import yaml

    arms = [a.strip() for a in args.arms.split(",") if a.strip()]
    # the names end_to_end.ours / .sb3 read
    args.trpo_envs_per_worker, args.ddpg_envs_per_worker = args.envs_per_worker, 1
    args.trpo_steps = args.trpo_batch * args.trpo_iterations
    args.trpo_overrides = {k: yaml.safe_load(v) for k, _, v in (s.partition("=") for s in args.trpo_set)}
    before = machine()
    runs: dict[str, list[dict]] = {a: [] for a in arms}
    with tempfile.TemporaryDirectory(prefix="climb_speed_") as tmp:
        for rnd in range(args.rounds):
            for arm in arms:
                r = run_arm(arm, args, Path(tmp) / f"r{rnd}")
                r["round"] = rnd
                runs[arm].append(r)
                print(f"round {rnd} {arm}: {r['sps']:.0f} env steps/s", flush=True)
    after = machine()
    raw = json.dumps({"argv": sys.argv[1:], "runs": runs}, default=float, indent=1)
    write_report(Path(args.out).with_suffix(".json"), raw, echo=False)
    write_report(args.out, report(args, arms, runs, before, after))


def trpo_lines(args, rs: list[dict], ratios: dict[str, float]) -> list[str]:
    """Our TRPO: where its CPU seconds go, its goals, every iteration."""
    share = [r["learner_cpu_s"] / r["cpu_s"] for r in rs if r.get("cpu_s")]
    per_it = [r["learner_cpu_s"] / args.trpo_iterations for r in rs]
    lines = [
        "",
        "## Our TRPO: where the CPU seconds go",
        "",
        "| round | loop s | CPU s (all) | learner CPU s | workers CPU s | driver CPU s | learner share "
        "| learner CPU s per iteration | Ray start-up s |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
        *[f"| {r['round']} | {r['loop_s']:.1f} | {r['cpu_s']:.1f} | {r['learner_cpu_s']:.1f} | "
          f"{r['workers_cpu_s']:.1f} | {r['driver_cpu_s']:.1f} | {r['learner_cpu_s'] / r['cpu_s']:.1%} | "
          f"{r['learner_cpu_s'] / args.trpo_iterations:.2f} | {r['startup_s']:.1f} |" for r in rs],
        "",
        f"- ours TRPO vs the ceiling: **{ratios['ours-trpo']:.2f}** (goal >= {GOAL_TRPO}: "
        f"**{'met' if ratios['ours-trpo'] >= GOAL_TRPO else 'NOT met'}**)",
        f"- learner share of the run's CPU seconds: **{statistics.median(share):.1%}** (median; goal <= "
        f"{GOAL_LEARNER_CPU:.0%}: "
        f"**{'met' if statistics.median(share) <= GOAL_LEARNER_CPU else 'NOT met'}**); "
        f"{statistics.median(per_it):.2f} learner CPU s per {args.trpo_batch}-step iteration",
    ]
    lines += [
        "",
        "Per iteration of each run (from its TensorBoard file: `perf/env_steps_per_sec`, "
        "`perf/learner_update_sec` = the policy step plus the value fit that overlapped the collection, "
        "`perf/iteration_sec`). The first iteration has no value fit beside its collection:",
        "",
        *[f"- round {r['round']}: steps/s " + ", ".join(f"{v:.0f}" for v in r.get("iter_sps", []))
          + "; learner s " + ", ".join(f"{v:.2f}" for v in r.get("iter_learner_s", []))
          + "; iteration s " + ", ".join(f"{v:.2f}" for v in r.get("iter_s", [])) for r in rs],
    ]
    if "sb3-trpo" in ratios:
        lines.append(f"- ours TRPO / sb3-contrib TRPO: {ratios['ours-trpo'] / ratios['sb3-trpo']:.2f}x")
    return lines


def report(args, arms, runs, before, after) -> list[str]:
    ceil = {r["round"]: r["sps"] for r in runs.get("ceiling", [])}
    labels = {
        "ceiling": f"ceiling: {args.workers} processes x {args.envs_per_worker} bare `{args.env}`, "
                   "random actions",
        "ours-trpo": f"ours TRPO (`climb` driver, {args.workers} workers x {args.envs_per_worker} envs, "
                     f"{args.trpo_batch}-step batches)",
        "sb3-trpo": "sb3-contrib TRPO (1 env in-process, same batch)",
        "ours-ddpg": f"ours DDPG ({args.workers} workers x 1 env, asynchronous, UTD 1)",
        "sb3-ddpg": "SB3 DDPG (1 env in-process, UTD 1)",
        "rllib-ppo": "RLlib PPO, 10 epochs x minibatch 128 (same layout)",
        "rllib-ppo-1step": "RLlib PPO, one gradient step per batch (its sampling alone)",
    }
    lines = header("Training speed against the ceiling of bare environments", __file__,
                   env=("OMP_NUM_THREADS",), packages=("stable-baselines3", "sb3-contrib", "ray"),
                   before=before, after=after)
    lines += [
        f"{args.rounds} rounds; in each round the arms ran one after another in the order of the table. "
        "A row gives the median env steps/s over rounds and the median over rounds of its ratio to the "
        "ceiling measured in the same round.",
        "",
        "| arm | env steps per run | env steps/s (median) | vs ceiling | every round (steps/s) "
        "| every round vs its ceiling |",
        "|---|---:|---:|---:|---|---|",
    ]
    ratios: dict[str, float] = {}
    for arm in arms:
        rs = runs[arm]
        med = statistics.median(r["sps"] for r in rs)
        vs = [r["sps"] / ceil[r["round"]] for r in rs if r["round"] in ceil]
        ratios[arm] = statistics.median(vs) if vs else float("nan")
        lines.append(f"| {labels[arm]} | {rs[0]['steps']} | {med:.0f} | {ratios[arm]:.2f} | "
                     + ", ".join(f"{r['sps']:.0f}" for r in rs) + " | "
                     + ", ".join(f"{v:.2f}" for v in vs) + " |")
    if "ours-trpo" in runs:
        lines += trpo_lines(args, runs["ours-trpo"], ratios)
    if "ours-ddpg" in ratios and "sb3-ddpg" in ratios:
        lines.append(f"- ours DDPG / SB3 DDPG: {ratios['ours-ddpg'] / ratios['sb3-ddpg']:.2f}x "
                     "(both are bound by one gradient step per env step; see "
                     "benchmarks/results/learner_step.md)")
    if any(a.startswith("rllib") for a in arms):
        ver = subprocess.run([args.rllib_python, "-c", "import ray, gymnasium; print(ray.__version__, "
                              "gymnasium.__version__)"], capture_output=True, text=True).stdout.split()
        lines += ["", f"RLlib arms: `{args.rllib_python}` with ray {ver[0] if ver else '?'} and gymnasium "
                  f"{ver[1] if len(ver) > 1 else '?'}, a venv of its own made with `python -m venv V; "
                  "V/bin/pip install torch==2.13.0 'ray[rllib]==2.61.*' imageio mujoco==4.0.1; "
                  "V/bin/pip install --no-deps gymnasium==1.4.0; V/bin/pip check` (RLlib pins an older "
                  "gymnasium); PPO on the new API stack, 64-64 tanh, the first `train()` (its start-up) "
                  f"excluded, then {args.rllib_iters} iterations timed."]
    over = ", ".join(f"{k}={v}" for k, v in args.trpo_overrides.items()) or "none"
    lines += [
        "",
        f"Our TRPO: 64-64 tanh policy and value nets, max_kl 0.01, 15 CG iterations, damping 0.1, 10 value "
        f"epochs of minibatch 128, the algo's other defaults (`--trpo-set` overrides: {over}); "
        f"{args.trpo_iterations} iterations per run, measured from the first iteration on (Ray start-up "
        "excluded). CPU seconds from /proc of the learner, workers and driver processes while the actors "
        "were up. sb3-contrib: "
        f"{args.sb3_trpo_iterations} iterations of the same batch from one env. DDPG: {args.ddpg_steps} env "
        f"steps after {args.ddpg_learning_starts} warm-up steps are included.",
    ]
    return lines


if __name__ == "__main__":
    main()
