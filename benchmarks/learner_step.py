"""Learner cost per DDPG gradient step: ours (``algos.ddpg.DDPG``) against Stable-Baselines3's ``DDPG.train``.

DDPG at one gradient step per env step is learner-bound, so its end-to-end speed is set by this number.
Both sides get the same networks (400-300 relu actor and critic), batch 256, the Ant-v5 sizes (105 obs,
8 actions), a replay buffer with the same 5,000 random transitions, and the same torch thread count.
Measurements alternate between the two sides (``--repeats`` rounds of ``--steps`` gradient steps each);
the table gives the median milliseconds per gradient step.

The floor is the arithmetic: one step is about ten forward-pass equivalents of a 400-300 network on 256
rows (targets 2, critic forward and backward 3, actor forward and backward through the critic 5), so the
script also times one such forward pass and a 256x400x300 matrix product (GFLOP/s) on this machine.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/learner_step.py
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

import numpy as np  # noqa: E402
import torch  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from machine import fmt_load, machine, write_report  # noqa: E402  (benchmarks/machine.py)

from algos.config import DDPGConfig, NetConfig  # noqa: E402
from algos.ddpg import DDPG  # noqa: E402

OBS, ACT, N = 105, 8, 5000


def data(seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {"obs": rng.standard_normal((N, OBS)).astype(np.float32),
            "actions": rng.uniform(-1, 1, (N, ACT)).astype(np.float32),
            "rewards": rng.standard_normal(N).astype(np.float32),
            "next_obs": rng.standard_normal((N, OBS)).astype(np.float32),
            "terminated": np.zeros(N, bool), "truncated": np.zeros(N, bool)}


def ours():
    net = NetConfig((400, 300), activation="relu", orthogonal_init=False)
    algo = DDPG(OBS, ACT, -np.ones(ACT, np.float32), np.ones(ACT, np.float32),
                DDPGConfig(actor_net=net, critic_net=net, batch_size=256, learning_starts=1), seed=0)
    algo.add(data())
    return lambda steps: [algo._gradient_step() for _ in range(steps)]


def sb3():
    import gymnasium as gym
    from stable_baselines3 import DDPG as SB3DDPG

    env = gym.make("Ant-v5")
    model = SB3DDPG("MlpPolicy", env, batch_size=256, learning_starts=0, buffer_size=N,
                    policy_kwargs={"net_arch": [400, 300]}, device="cpu", seed=0)
    model.learn(total_timesteps=1)  # sets up the logger that train() writes to
    d = data()
    for i in range(N):
        model.replay_buffer.add(d["obs"][i:i + 1], d["next_obs"][i:i + 1], d["actions"][i:i + 1],
                                d["rewards"][i:i + 1], d["terminated"][i:i + 1], [{}])
    return lambda steps: model.train(gradient_steps=steps, batch_size=256)


def timed(fn, steps: int) -> float:
    t0 = time.perf_counter()
    fn(steps)
    return (time.perf_counter() - t0) / steps * 1e3


def floor(threads: int) -> tuple[float, float]:
    torch.set_num_threads(threads)
    net = torch.nn.Sequential(torch.nn.Linear(OBS + ACT, 400), torch.nn.ReLU(), torch.nn.Linear(400, 300),
                              torch.nn.ReLU(), torch.nn.Linear(300, 1))
    x = torch.randn(256, OBS + ACT)
    a, b = torch.randn(256, 400), torch.randn(400, 300)
    with torch.no_grad():
        for _ in range(50):
            net(x)
            a @ b
        t0 = time.perf_counter()
        for _ in range(300):
            net(x)
        fwd = (time.perf_counter() - t0) / 300 * 1e3
        t0 = time.perf_counter()
        for _ in range(1000):
            a @ b
        gemm = (time.perf_counter() - t0) / 1000
    return fwd, 2 * 256 * 400 * 300 / gemm / 1e9


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", default="1,2", help="comma list of torch thread counts")
    ap.add_argument("--steps", type=int, default=100, help="gradient steps per measurement")
    ap.add_argument("--repeats", type=int, default=5, help="alternating measurements per side")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "learner_step.md"))
    args = ap.parse_args()
    before = machine()
    sides = {"ours": ours(), "SB3": sb3()}
    rows = []
    for t in (int(x) for x in args.threads.split(",") if x.strip()):
        torch.set_num_threads(t)
        ms: dict[str, list[float]] = {k: [] for k in sides}
        for fn in sides.values():
            fn(20)  # warm-up
        for _ in range(args.repeats):
            for name, fn in sides.items():
                ms[name].append(timed(fn, args.steps))
        fwd, gflops = floor(t)
        rows.append((t, {k: statistics.median(v) for k, v in ms.items()}, ms, fwd, gflops))
        print(t, rows[-1][1], flush=True)
    after = machine()

    command = "OMP_NUM_THREADS=1 .venv/bin/python benchmarks/learner_step.py " + " ".join(
        shlex.quote(a) for a in sys.argv[1:])
    lines = [
        "# DDPG learner: milliseconds per gradient step, ours vs Stable-Baselines3",
        "",
        f"Command: `{command.strip()}`",
        "",
        f"Date (UTC): {dt.datetime.now(dt.UTC).strftime('%Y-%m-%d %H:%M')}; machine: nproc={os.cpu_count()}, "
        f"CPU: {before['cpu']}; Python {before['python']}, torch {before['torch']}.",
        f"Load average (1/5/15 min) before: {fmt_load(before)}, after: {fmt_load(after)}.",
        "",
        f"400-300 relu actor and critic, batch 256, obs 105 / action 8 (Ant-v5), {args.steps} gradient steps "
        f"per measurement, median of {args.repeats} alternating measurements per side.",
        "",
        "| torch threads | ours (ms/step) | SB3 (ms/step) | SB3 / ours | all ours | all SB3 "
        "| one 400-300 forward, 256 rows (ms) | 256x400x300 matmul (GFLOP/s) |",
        "|---:|---:|---:|---:|---|---|---:|---:|",
    ]
    for t, med, ms, fwd, gflops in rows:
        lines.append(f"| {t} | {med['ours']:.2f} | {med['SB3']:.2f} | {med['SB3'] / med['ours']:.2f}x | "
                     + ", ".join(f"{v:.1f}" for v in ms["ours"]) + " | "
                     + ", ".join(f"{v:.1f}" for v in ms["SB3"]) + f" | {fwd:.2f} | {gflops:.0f} |")
    lines += [
        "",
        "Reading: a gradient step is about ten forward-pass equivalents (see the script's docstring), so "
        "ten times the forward column is the arithmetic floor of one step on this machine. Ours skips the "
        "critic's weight gradients in the actor step (SB3 computes and discards them), uses the fused Adam "
        "kernel and one multi-tensor polyak update. DDPG at one gradient step per env step runs at about "
        "1000 / (ms per step) env steps per second end to end, whatever the collection speed.",
    ]
    write_report(args.out, lines)


if __name__ == "__main__":
    main()
