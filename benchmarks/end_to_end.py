"""End-to-end training speed: our Ray driver against Stable-Baselines3 on the same env, batch and network.

Measured in ONE invocation (same machine, same minutes), each side training from scratch:

* TRPO: ``cluster.runtime.driver.train`` (``--workers`` rollout workers x ``--trpo-envs-per-worker`` envs, a
  Learner actor) against ``sb3_contrib.TRPO`` (one env, in-process). Same on-policy batch
  (``--trpo-batch`` env steps per update, split over our envs), 64-64 tanh policy and value nets, max
  KL 0.01, 15 CG iterations, damping 0.1, line search 10 x 0.8, 10 critic epochs of minibatch 128 at
  lr 1e-3, GAE(0.99, 0.95).
* DDPG: the asynchronous driver loop against ``stable_baselines3.DDPG``. Same update-to-data ratio (one
  gradient step per env step), 400-300 relu actor and critic, batch 256, Gaussian action noise 0.1,
  ``--ddpg-learning-starts`` warm-up steps.

Reported: env steps per second over the training loop (ours: from the first iteration on, i.e. without
Ray and actor start-up, which is reported separately; SB3: ``learn()``). Both sides get the same number
of torch threads for the learner (``--trpo-threads`` / ``--ddpg-threads``; our workers have one each).
The script writes ``benchmarks/results/end_to_end.md``.

    nohup python -m benchmarks.end_to_end > runs/end_to_end.log 2>&1 &
"""

from __future__ import annotations

import json
import os
import statistics
import tempfile
import threading
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import torch  # noqa: E402

from benchmarks.machine import machine  # noqa: E402
from benchmarks.report import header, parser, write_report  # noqa: E402
from cluster.config.loader import config_from_dict  # noqa: E402
from cluster.runtime.driver import train  # noqa: E402

#: What this machine did with the SB3 side when the speed goals were set (steps/s).
REFERENCE = {"trpo": 1270.0, "ddpg": 95.0}
GOALS = {"trpo": 3.0, "ddpg": 2.0}


# ------------------------------------------------------------------------------------------------
def ours(algo: str, args, logdir: Path, threads: int) -> dict:
    common = {
        "name": f"bench_{algo}",
        "env": {"id": args.env},
        "workers": {"num_workers": args.workers, "envs_per_worker": envs_per_worker(algo, args),
                    "cpus_per_worker": 1.0},
        "checkpoint": {"every": 0, "keep": 1},
        "logging": {"logdir": str(logdir)},
    }
    if algo == "trpo":
        data = dict(common, algo={
            "name": "trpo", "policy_net": {"hidden_sizes": [64, 64], "activation": "tanh"},
            "value_net": {"hidden_sizes": [64, 64], "activation": "tanh"}, "max_kl": 0.01, "cg_iters": 15,
            "damping": 0.1, "line_search_steps": 10, "line_search_backtrack": 0.8, "value_epochs": 10,
            "value_minibatch_size": 128, "value_lr": 1e-3, "gamma": 0.99, "gae_lambda": 0.95,
            **getattr(args, "trpo_overrides", {}),
        }, train={"total_steps": args.trpo_steps, "steps_per_iteration": args.trpo_batch})
    else:
        data = dict(common, algo={
            "name": "ddpg", "actor_net": {"hidden_sizes": [400, 300], "activation": "relu",
                                          "orthogonal_init": False},
            "critic_net": {"hidden_sizes": [400, 300], "activation": "relu", "orthogonal_init": False},
            "batch_size": 256, "utd_ratio": 1.0, "learning_starts": args.ddpg_learning_starts,
            "buffer_size": 1_000_000,
        }, exploration={"kind": "gaussian", "gaussian": {"sigma": 0.1}},
            train={"total_steps": args.ddpg_steps, "steps_per_iteration": 500,
                   "chunk_steps": args.chunk_steps, "weight_sync_every": 1})
    data["train"]["learner_threads"] = threads
    cfg = config_from_dict(data)
    run_dir = logdir / f"ours_{algo}_{threads}"
    out: dict = {}

    def run() -> None:
        try:
            out["res"] = train(cfg, run_dir, progress=False)
        except BaseException as err:  # noqa: BLE001 - re-raised in the main thread
            out["err"] = err

    t0 = time.perf_counter()
    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    cpu = _ActorCPU(run_dir / "workers.json")
    while thread.is_alive():
        cpu.poll()
        thread.join(timeout=0.25)
    total = time.perf_counter() - t0
    if "err" in out:
        raise out["err"]
    res = out["res"]
    cpu_s = cpu.total()
    return {"steps": res["total_steps"], "loop_s": res["wall_time"], "total_s": total,
            "learner_cpu_s": cpu.learner(), "workers_cpu_s": cpu.workers(), "driver_cpu_s": cpu.driver(),
            "sps": res["total_steps"] / res["wall_time"], "startup_s": total - res["wall_time"],
            "cpu_s": cpu_s, "steps_per_cpu_s": res["total_steps"] / cpu_s if cpu_s > 0 else float("nan"),
            "return": res["mean_return"]}


def _proc_cpu_seconds(pid: int) -> float | None:
    """utime + stime of a process from /proc (None once it is gone)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class _ActorCPU:
    """CPU seconds used by our driver, learner and workers from the moment the actors are up.

    On a machine shared with other jobs the wall-clock ratio is skewed by the kernel's per-process fair
    share (our 4 processes can get more CPU than SB3's one); steps per CPU-second is not.
    """

    def __init__(self, workers_json: Path):
        self.path = workers_json
        self.first: dict[int, float] = {}
        self.last: dict[int, float] = {}
        self.driver0: float | None = None

    def poll(self) -> None:
        try:
            info = json.loads(self.path.read_text())
        except (OSError, ValueError):
            return
        if self.driver0 is None:
            self.driver0 = time.process_time()
        self.learner_pid = info.get("learner_pid")
        pids = [self.learner_pid] + [w["pid"] for w in info.get("workers", [])]
        for pid in pids:
            if pid is None:
                continue
            value = _proc_cpu_seconds(int(pid))
            if value is not None:
                self.first.setdefault(pid, value)
                self.last[pid] = value

    def driver(self) -> float:
        return time.process_time() - self.driver0 if self.driver0 is not None else 0.0

    def learner(self) -> float:
        p = getattr(self, "learner_pid", None)
        return self.last[p] - self.first[p] if p in self.last else 0.0

    def workers(self) -> float:
        return sum(self.last[p] - self.first[p] for p in self.last) - self.learner()

    def total(self) -> float:
        return self.driver() + sum(self.last[p] - self.first[p] for p in self.last)


def median_run(runs: list[dict]) -> dict:
    """The run with the median env steps per second (the lower middle one for an even count)."""
    return sorted(runs, key=lambda r: r["sps"])[(len(runs) - 1) // 2]


def envs_per_worker(algo: str, args) -> int:
    return args.trpo_envs_per_worker if algo == "trpo" else args.ddpg_envs_per_worker


def sb3(algo: str, args, threads: int) -> dict:
    import gymnasium as gym
    import numpy as np

    torch.set_num_threads(threads)

    env = gym.make(args.env)
    if algo == "trpo":
        from sb3_contrib import TRPO

        nets = {"net_arch": {"pi": [64, 64], "vf": [64, 64]}, "activation_fn": torch.nn.Tanh}
        model = TRPO("MlpPolicy", env, n_steps=args.trpo_batch, batch_size=128, learning_rate=1e-3,
                     cg_max_steps=15, cg_damping=0.1, line_search_shrinking_factor=0.8,
                     line_search_max_iter=10, n_critic_updates=10, gamma=0.99, gae_lambda=0.95,
                     target_kl=0.01, policy_kwargs=nets, device="cpu", seed=0)
        steps = args.trpo_steps
    else:
        from stable_baselines3 import DDPG
        from stable_baselines3.common.noise import NormalActionNoise

        a = env.action_space.shape[0]
        model = DDPG("MlpPolicy", env, batch_size=256, learning_starts=args.ddpg_learning_starts,
                     train_freq=1, gradient_steps=1, buffer_size=1_000_000,
                     action_noise=NormalActionNoise(np.zeros(a), 0.1 * np.ones(a)),
                     policy_kwargs={"net_arch": [400, 300]}, device="cpu", seed=0)
        steps = args.ddpg_steps
    t0, c0 = time.perf_counter(), time.process_time()
    model.learn(total_timesteps=steps)
    elapsed, cpu_s = time.perf_counter() - t0, time.process_time() - c0
    env.close()
    return {"steps": steps, "loop_s": elapsed, "sps": steps / elapsed, "cpu_s": cpu_s,
            "steps_per_cpu_s": steps / cpu_s}


# ------------------------------------------------------------------------------------------------
def main() -> None:
    ap = parser(__doc__, out="end_to_end.md")
    ap.add_argument("--env", default="Ant-v5")
    ap.add_argument("--algos", default="trpo,ddpg")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--trpo-envs-per-worker", type=int, default=4,
                    help="envs stepped by each of our TRPO rollout workers (SB3 always steps one env)")
    ap.add_argument("--ddpg-envs-per-worker", type=int, default=1)
    ap.add_argument("--trpo-threads", default="1",
                    help="comma list of learner torch threads (the same on both sides); a row pair each")
    ap.add_argument("--ddpg-threads", default="1,2", help="as --trpo-threads")
    ap.add_argument("--trpo-batch", type=int, default=2048)
    ap.add_argument("--trpo-steps", type=int, default=5 * 2048)
    ap.add_argument("--ddpg-steps", type=int, default=3000)
    ap.add_argument("--ddpg-learning-starts", type=int, default=1000)
    ap.add_argument("--chunk-steps", type=int, default=64)
    ap.add_argument("--trpo-repeats", type=int, default=5,
                    help="alternating runs per side (SB3, ours, SB3, ours, ...); the table shows the median")
    ap.add_argument("--ddpg-repeats", type=int, default=3, help="as --trpo-repeats")
    args = ap.parse_args()
    before = machine()
    rows, all_sps = measure(args)
    write_report(args.out, report(args, rows, all_sps, before, machine()))


def measure(args) -> tuple[dict, dict]:
    """Per (algorithm, learner threads): the median run of each side, and every run's env steps/s."""
    algos = [a.strip() for a in args.algos.split(",") if a.strip()]
    rows = {}
    all_sps: dict = {}
    with tempfile.TemporaryDirectory(prefix="climb_e2e_") as tmp:
        for algo in algos:
            for t in (int(x) for x in getattr(args, f"{algo}_threads").split(",") if x.strip()):
                key = (algo, t)
                runs: dict[str, list[dict]] = {"sb3": [], "ours": []}
                for _ in range(getattr(args, f"{algo}_repeats")):
                    runs["sb3"].append(sb3(algo, args, t))
                    runs["ours"].append(ours(algo, args, Path(tmp), t))
                    print(key, runs["sb3"][-1]["sps"], runs["ours"][-1]["sps"], flush=True)
                rows[key] = {side: median_run(v) for side, v in runs.items()}
                all_sps[key] = {side: [r["sps"] for r in v] for side, v in runs.items()}
    return rows, all_sps


def report(args, rows: dict, all_sps: dict, before: dict, after: dict) -> list[str]:
    lines = header("End-to-end training speed: our Ray driver vs Stable-Baselines3", __file__,
                   env=("OMP_NUM_THREADS",), packages=("stable-baselines3", "sb3-contrib", "ray"),
                   before=before, after=after)
    lines += [
        ("The cores were shared with other jobs: numbers are noisy." if before["load"][0] > 1.0
         else "No other jobs were running."),
        "",
        f"Env `{args.env}`; ours: {args.workers} rollout workers (TRPO: {args.trpo_envs_per_worker} envs "
        f"each, DDPG: {args.ddpg_envs_per_worker}) + 1 learner actor (local Ray); SB3: one env in-process. "
        "Learner torch threads: the same on both sides, given in the first column (our workers: 1 each).",
        "",
        f"Each side ran {args.trpo_repeats} (TRPO) / {args.ddpg_repeats} (DDPG) times, alternating SB3 and "
        "ours; a row shows the median run (by env steps/s) and the last column every run. The ratio column "
        "divides the two medians; the pair column gives the median of the per-pair ratios (each of our runs "
        "against the SB3 run just before it), which is less sensitive to the host's speed drifting.",
        "",
        "| algorithm (learner threads) | side | env steps | loop time (s) | env steps/s "
        "| ratio of medians vs SB3 | median per-pair ratio | goal "
        "| CPU s | env steps per CPU s | CPU-efficiency ratio | env steps/s, every run |",
        "|---|---|---:|---:|---:|---:|---:|---|---:|---:|---:|---|",
    ]
    for (algo, t), r in rows.items():
        ratio = r["ours"]["sps"] / r["sb3"]["sps"]
        eff = r["ours"]["steps_per_cpu_s"] / r["sb3"]["steps_per_cpu_s"]
        goal = GOALS[algo]
        label = f"{algo} ({t})"
        runs = all_sps[(algo, t)]
        pair = statistics.median(o / b for o, b in zip(runs["ours"], runs["sb3"], strict=True))
        met = ratio >= goal and pair >= goal
        lines.append(f"| {label} | SB3{'-contrib' if algo == 'trpo' else ''} | {r['sb3']['steps']} | "
                     f"{r['sb3']['loop_s']:.1f} | {r['sb3']['sps']:.0f} | 1.00x | | | "
                     f"{r['sb3']['cpu_s']:.1f} | {r['sb3']['steps_per_cpu_s']:.0f} | 1.00x | "
                     + ", ".join(f"{v:.0f}" for v in all_sps[(algo, t)]["sb3"]) + " |")
        lines.append(f"| {label} | ours | {r['ours']['steps']} | {r['ours']['loop_s']:.1f} | "
                     f"{r['ours']['sps']:.0f} | {ratio:.2f}x | {pair:.2f}x | >= {goal:g}x (both ratios): "
                     f"**{'met' if met else 'NOT met'}** | {r['ours']['cpu_s']:.1f} | "
                     f"{r['ours']['steps_per_cpu_s']:.0f} | {eff:.2f}x | "
                     + ", ".join(f"{v:.0f}" for v in all_sps[(algo, t)]["ours"]) + " |")
    return lines + notes(args, rows)


def notes(args, rows: dict) -> list[str]:
    """Our start-up, and what the CPU columns and the goals mean."""
    lines = ["", "Our Ray start-up (cluster, actors, env construction), excluded above:"]
    for (algo, t), r in rows.items():
        lines.append(f"- {algo} ({t}): {r['ours']['startup_s']:.1f} s "
                     f"(whole `train()` call {r['ours']['total_s']:.1f} s, "
                     f"{r['ours']['steps'] / r['ours']['total_s']:.0f} steps/s including it)")
    lines += [
        "",
        "CPU s: CPU time of all our processes (driver, learner, workers; from the moment the actors were up) "
        "or of the SB3 process during `learn()`. On a machine shared with other jobs the wall-clock ratio is "
        "skewed by the kernel's per-process fair share (our 4 processes can receive more CPU than SB3's "
        "single one); the CPU-efficiency ratio is much less so. Our wall-clock gain over SB3 comes from "
        "stepping envs in parallel worker processes (and, for DDPG, collecting while the learner updates), "
        "so it needs free cores: it cannot be read off a machine whose cores are all busy with other jobs.",
        "",
        "Reference numbers for the SB3 side on the machine where the goals were set: "
        + ", ".join(f"{k} about {v:g} steps/s" for k, v in REFERENCE.items()) + ".",
        "Batches: TRPO "
        f"{args.trpo_batch} env steps per update on both sides; DDPG one gradient step per env step "
        f"(UTD 1) after {args.ddpg_learning_starts} warm-up steps, chunks of {args.chunk_steps} steps per "
        "worker in our asynchronous loop.",
    ]
    return lines


if __name__ == "__main__":
    main()
