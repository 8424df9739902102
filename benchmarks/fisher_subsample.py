"""How much a subsampled Fisher changes TRPO's step, on real batches (``algo.fisher_max_samples``).

For each case a real batch is collected with MuJoCo (``--envs`` envs x ``--steps`` steps, the policy of
the case), then one TRPO update is made from the same starting state with each sample cap: the
whole batch (0), and ``--caps``. Reported per cap: the Fisher stride and samples, the cosine between
its parameter step and the whole-batch step, its surrogate gain and KL after the line search (relative
to the whole batch's), and the policy step's seconds (median of ``--repeats``). Cases:

* ``ant-init``: ``Ant-v5`` with a freshly initialised 64-64 policy (the first update of a run);
* ``grooved-trained``: ``climb/AntGroovedSlope-v0`` at 18 degrees with the policy of the committed
  10M-step headline run (benchmarks/results/grooved_headline/curriculum/checkpoints).

    OMP_NUM_THREADS=1 python -m benchmarks.fisher_subsample

Writes ``benchmarks/results/fisher_subsample.md``.
"""

from __future__ import annotations

import copy
import dataclasses
import os
import statistics
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import gymnasium as gym  # noqa: E402
import torch  # noqa: E402

import climb  # noqa: E402,F401  (registers the climb envs)
from algos.collector import Collector  # noqa: E402
from algos.config import NetConfig, TRPOConfig  # noqa: E402
from algos.maths import flat_params  # noqa: E402
from algos.trpo import TRPO, fisher_stride  # noqa: E402
from benchmarks.machine import machine  # noqa: E402
from benchmarks.report import RESULTS, header, parser, write_report  # noqa: E402
from cluster.config.loader import load_config  # noqa: E402
from cluster.outputs.checkpoint import load_checkpoint  # noqa: E402

HEADLINE = RESULTS / "grooved_headline" / "curriculum"


def case_ant_init(args) -> tuple[TRPO, list]:
    env = gym.make("Ant-v5")
    net = NetConfig((64, 64), "tanh")
    cfg = TRPOConfig(policy_net=net, value_net=net, cg_iters=15, fisher_max_samples=0)
    algo = TRPO(env.observation_space.shape[0], env.action_space.shape[0], env.action_space.low,
                env.action_space.high, cfg, seed=0)
    env.close()
    return algo, [lambda: gym.make("Ant-v5")] * args.envs


def headline_learner(envs: int):
    """The committed headline run's learner (its config, weights, normalizers) and ``envs`` factories of
    its env: ``(algo, run config, env factories)``."""
    run_cfg = load_config(HEADLINE / "config.yaml")
    env_id, kwargs, steps = run_cfg.env.id, dict(run_cfg.env.kwargs), run_cfg.env.max_episode_steps
    env = gym.make(env_id, **kwargs)
    algo = TRPO(env.observation_space.shape[0], env.action_space.shape[0], env.action_space.low,
                env.action_space.high, run_cfg.algo.config, seed=0)
    env.close()
    algo.load_state_dict(load_checkpoint(HEADLINE)["learner"]["algo"])
    return algo, run_cfg, [lambda: gym.make(env_id, max_episode_steps=steps, **kwargs)] * envs


def case_grooved_trained(args) -> tuple[TRPO, list]:
    algo, _, fns = headline_learner(args.envs)
    algo.config = dataclasses.replace(algo.config, fisher_max_samples=0)
    return algo, fns


CASES = {"ant-init": case_ant_init, "grooved-trained": case_grooved_trained}


def measure(base: TRPO, batch, cap: int, repeats: int) -> dict:
    times, out = [], {}
    for _ in range(repeats):
        algo = copy.deepcopy(base)
        algo.config = dataclasses.replace(algo.config, fisher_max_samples=cap)
        theta0 = flat_params(list(algo.pi.parameters())).clone()
        t0 = time.perf_counter()
        metrics = algo.update(batch, defer=True)
        times.append(time.perf_counter() - t0)
        out = {"step": flat_params(list(algo.pi.parameters())) - theta0, "gain": metrics["surrogate_gain"],
               "kl": metrics["kl"], "accepted": metrics["step_accepted"], "ls": metrics["linesearch_steps"]}
    out["seconds"] = statistics.median(times)
    return out


def case_lines(args, name: str, caps: list[int]) -> list[str]:
    """One case: its batch collected, one update per cap; its section of the report."""
    algo, fns = CASES[name](args)
    col = Collector(fns, algo.make_policy(), seed=1)
    col.collect(64)  # past the first resets
    batch, _ = col.collect(args.steps)
    col.close()
    b = args.envs * args.steps
    full = measure(algo, batch, 0, args.repeats)
    lines = [f"## {name}", "",
             "| fisher_max_samples | stride | samples | cosine to whole batch "
             "| surrogate gain (x whole) | KL | line-search steps | policy step s |",
             "|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for cap in caps:
        r = full if cap == 0 else measure(algo, batch, cap, args.repeats)
        k = fisher_stride(b, cap)
        cos = float(torch.nn.functional.cosine_similarity(r["step"], full["step"], dim=0)) \
            if float(r["step"].norm()) > 0 and float(full["step"].norm()) > 0 else float("nan")
        rel = r["gain"] / full["gain"] if full["gain"] else float("nan")
        lines.append(f"| {cap or 'all'} | {k} | {len(range(0, b, k))} | {cos:.4f} | {rel:.3f} | "
                     f"{r['kl']:.5f} | {r['ls']:.0f} | {r['seconds']:.3f} |")
        print(name, cap, f"cos={cos:.4f} gain={rel:.3f} s={r['seconds']:.3f}", flush=True)
    return lines + [""]


def main() -> None:
    ap = parser(__doc__, out="fisher_subsample.md")
    ap.add_argument("--cases", default="ant-init,grooved-trained")
    ap.add_argument("--envs", type=int, default=8)
    ap.add_argument("--steps", type=int, default=2048, help="steps per env (batch = envs x steps)")
    ap.add_argument("--caps", default="8192,4096,2048,1024,205")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    torch.set_num_threads(1)
    caps = [0] + [int(c) for c in args.caps.split(",") if c.strip()]
    before = machine()
    sections = [line for name in args.cases.split(",") if name.strip()
                for line in case_lines(args, name.strip(), caps)]
    lines = header("TRPO: the step with a subsampled Fisher against the whole batch's", __file__,
                   env=("OMP_NUM_THREADS",), before=before, after=machine())
    lines += [
        f"1 torch thread. One real batch per case ({args.envs} envs x {args.steps} steps = "
        f"{args.envs * args.steps} samples), one update from the same state per cap. cosine: between "
        "the cap's parameter step and the whole "
        "batch's (1 = the same direction); gain and KL: the accepted step's surrogate improvement and mean "
        f"KL; seconds: the policy step (update with the value fit deferred), median of {args.repeats}. "
        "The seconds are noisy on a shared machine; the cosines and gains are not timing.",
        "",
        *sections,
    ]
    write_report(args.out, lines)


if __name__ == "__main__":
    main()
