"""Learning benchmark: PolyRL against Gaussian action noise, both on our DDPG, on a sparse-reward Hopper.

Sparse Hopper (after Amin et al., ICML 2021, "Locally Persistent Exploration in Continuous Control Tasks
with Sparse Rewards"): Hopper-v5 dynamics and termination, but the reward is 1 at every step at which the
torso's x-displacement from its start exceeds ``--threshold`` and 0 otherwise (:class:`SparseXReward`).
Uniformly random actions almost never get there (the hopper falls within ~25 steps), so the reward is found
only by exploring.

Arms (same seeds, same env-step budget, same DDPG settings and warm-up, run side by side):

- ``gaussian``: Gaussian noise sigma 0.1 (normalized units), one shared replay buffer.
- ``polyrl``: :class:`algos.polyrl.PolyRLExploration` (chain of persistent actions, radius-of-gyration
  check, hand-over to the policy when the chain leaves the box, decaying restart probability); its
  exploratory transitions go to their own buffer B^e, which trains only the critic (the slides' Alg. 1).

Reported: deterministic evaluation return (sparse), evaluation success rate (threshold reached), and the
exploration statistics of the training episodes (fraction that reached the threshold, mean of the
maximal x-displacement). Writes ``benchmarks/results/polyrl_sparse.md`` itself.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/polyrl_sparse.py --steps 60000 --seeds 0 1
"""

from __future__ import annotations

import datetime as _dt
import functools
import os
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from ddpg_hopper import (  # noqa: E402  (benchmarks/ is not a package)
    RESULTS,
    ascii_curve,
    base_parser,
    command_line,
    curves_table,
    machine_info,
    run_arms,
    spec_from_args,
)


class SparseXReward(gym.Wrapper):
    """Reward 1 while the x-displacement of the body from its reset position exceeds ``threshold``, else 0.

    ``info`` gains ``x_displacement`` (current), ``max_x_displacement`` (episode maximum) and ``success``
    (threshold reached at least once this episode). The wrapped env's own reward is discarded.
    """

    def __init__(self, env: gym.Env, threshold: float = 0.5):
        super().__init__(env)
        if not threshold > 0:
            raise ValueError(f"threshold must be > 0, got {threshold}")
        self.threshold = float(threshold)
        self._x0 = 0.0
        self._max = 0.0

    def _x(self) -> float:
        return float(self.env.unwrapped.data.qpos[0])

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._x0, self._max = self._x(), 0.0
        info.update(x_displacement=0.0, max_x_displacement=0.0, success=False)
        return obs, info

    def step(self, action):
        obs, _, terminated, truncated, info = self.env.step(action)
        disp = self._x() - self._x0
        self._max = max(self._max, disp)
        reward = 1.0 if disp > self.threshold else 0.0
        info.update(x_displacement=disp, max_x_displacement=self._max, success=self._max > self.threshold)
        return obs, reward, terminated, truncated, info


def make_sparse_hopper(threshold: float = 0.5) -> gym.Env:
    return SparseXReward(gym.make("Hopper-v5"), threshold)


def write_report(results: list[dict], args, info: dict, started: str, polyrl: dict) -> Path:
    arms = ["gaussian", "polyrl"]
    lines = [
        "# PolyRL vs Gaussian noise on DDPG, sparse Hopper",
        "",
        "Written by `benchmarks/polyrl_sparse.py` (do not edit by hand).",
        "",
        f"- command: `{command_line()}`",
        f"- machine: nproc={info['nproc']}, CPU: {info['cpu']}, python {info['python']}, load average "
        f"at start {info['load_at_start']} (shared machine; all arms ran at the same time, one torch "
        "thread each)",
        f"- date (UTC): started {started}, finished {_dt.datetime.now(_dt.UTC).strftime('%Y-%m-%d %H:%M')}",
        f"- task: Hopper-v5 dynamics/termination, reward 1 per step while x-displacement > {args.threshold}",
        f"- DDPG (both arms): net {tuple(args.net)} relu, batch {args.batch_size}, UTD {args.utd}, "
        f"learning_starts = uniform warm-up {args.learning_starts}, update every {args.chunk} env steps",
        "- gaussian arm: sigma 0.1, shared buffer; polyrl arm: "
        + ", ".join(f"polyrl.{k}={v}" for k, v in polyrl["polyrl"].items())
        + ", exploration buffer B^e (critic only), exploration_batch_fraction 0.5",
        f"- budget per arm: {args.steps} env steps or {args.time_limit:.0f} s; seeds {args.seeds}; "
        f"evaluation every {args.eval_every} steps, {args.eval_episodes} deterministic episodes",
        "",
        "## Evaluation: sparse return (mean over seeds)",
        "",
        *curves_table(results, arms, "return"),
        "",
        *ascii_curve(results, arms, "return"),
        "",
        "## Evaluation: success rate (threshold reached in an evaluation episode)",
        "",
        *curves_table(results, arms, "success", ".2f"),
        "",
        "## Evaluation: mean max x-displacement",
        "",
        *curves_table(results, arms, "max_x_displacement", ".3f"),
        "",
        "## Training episodes (exploration statistics) and speed",
        "",
        "| arm | seed | env steps | stopped by | episodes | reached threshold | mean max x-disp | "
        "mean length | env steps/s | final eval return |",
        "|---|---:|---:|---|---:|---:|---:|---:|---:|---:|",
    ]
    for r in results:
        eps = r["train_episode_stats"]
        succ = np.mean([e.get("success", 0.0) for e in eps]) if eps else float("nan")
        mx = np.mean([e.get("max_x_displacement", 0.0) for e in eps]) if eps else float("nan")
        ln = np.mean([e["length"] for e in eps]) if eps else float("nan")
        lines.append(
            f"| {r['arm']} | {r['seed']} | {r['steps']} | {r['stopped']} | {len(eps)} | {succ:.4f} | "
            f"{mx:.3f} | {ln:.1f} | {r['steps_per_s']:.1f} | {r['curve'][-1]['return']:.1f} |"
        )
    common = curves_table(results, arms, "return")[2:]
    lines += ["", "## Ratios (same run)", ""]
    if common:
        last = common[-1].strip("|").split("|")
        lines.append(f"- eval sparse return at the last common step ({last[0].strip()}): gaussian "
                     f"{last[1].strip()}, polyrl {last[2].strip()}")
    by = {a: [r for r in results if r["arm"] == a] for a in arms}
    if all(by.values()):
        rate = {a: np.mean([np.mean([e.get("success", 0.0) for e in r["train_episode_stats"]] or [0.0])
                            for r in by[a]]) for a in arms}
        ratio = f"{rate['polyrl'] / rate['gaussian']:.2f}" if rate["gaussian"] > 0 else "n/a (gaussian 0)"
        lines.append(f"- training episodes that reached the threshold: polyrl {rate['polyrl']:.4f} / "
                     f"gaussian {rate['gaussian']:.4f} = {ratio}")
    lines += [
        "",
        "Reading guide: a return of 0 means the agent never got past the threshold in evaluation. With a "
        "budget this short (MuJoCo benchmarks usually run 1M steps) and few seeds, a difference between "
        "arms is suggestive, not conclusive.",
    ]
    path = RESULTS / "polyrl_sparse.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def main() -> None:
    p = base_parser(__doc__.splitlines()[0])
    p.add_argument("--threshold", type=float, default=0.5, help="x-displacement for reward 1")
    args = p.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    info = machine_info()
    started = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M")
    make_env = functools.partial(make_sparse_hopper, args.threshold)
    gaussian = {"kind": "gaussian", "gaussian": {"sigma": 0.1}}
    polyrl = {"kind": "polyrl", "polyrl": {
        "bond_length": 0.2, "persistence_length": 2.0, "sigma": 0.1, "epsilon": 0.9, "on_exit": "policy",
        "start": "policy", "restart_prob": 0.05, "restart_decay": 0.999, "restart_min": 0.01,
    }}
    specs = []
    for seed in args.seeds:
        specs.append(spec_from_args(args, "polyrl_sparse", "gaussian", "ours", seed, make_env, gaussian))
        s = spec_from_args(args, "polyrl_sparse", "polyrl", "ours", seed, make_env, polyrl)
        s["exploration_buffer"] = "separate"
        specs.append(s)
    results = run_arms(specs)
    print(write_report(results, args, info, started, polyrl))


if __name__ == "__main__":
    main()
