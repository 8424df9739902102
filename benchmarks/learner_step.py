"""Learner cost per DDPG gradient step: ours (``algos.ddpg.DDPG``) against Stable-Baselines3's ``DDPG.train``.

DDPG at one gradient step per env step is learner-bound, so its end-to-end speed is set by this number.
Both sides get the same networks (400-300 relu actor and critic), batch 256, the Ant-v5 sizes (105 obs,
8 actions), a replay buffer with the same 5,000 random transitions, and the same torch thread count.
Measurements alternate between the arms (``--repeats`` rounds of ``--steps`` gradient steps each, the
floor's forward passes timed in the same rounds); the table gives the median milliseconds per gradient step,
by the wall clock and by the process's CPU time (``time.process_time``: on a machine shared with other jobs
it leaves out the time the process waits for a core; with 2 threads it adds up both threads).

Arms: ours (``algos.ddpg.DDPG``, float32, the default), ours with ``matmul_dtype="bfloat16"`` (opt-in
autocast; only fast where the CPU has bfloat16 matrix units), SB3.

The floor is the arithmetic: one step is about ten forward-pass equivalents of a 400-300 network on 256
rows (targets 2, critic forward and backward 3, actor forward and backward through the critic 5; counted
exactly, the step's 28 matrix products are 800 MFLOP, 9.45 forward passes), so the script times one such
forward pass (the floor is ten of them) and a 256x400x300 matrix product (GFLOP/s) on this machine. Where
our float32 step's time goes: the matrix products' share (``torch.profiler`` self time of ``aten::mm`` and
``aten::addmm`` inside real steps) and the Python / dispatch cost alone (the same step on 4-4 networks
and batch 4, where the arithmetic is nil).

    OMP_NUM_THREADS=1 python -m benchmarks.learner_step
"""

from __future__ import annotations

import os
import statistics
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import torch  # noqa: E402

from algos.config import DDPGConfig, NetConfig  # noqa: E402
from algos.ddpg import DDPG  # noqa: E402
from benchmarks.machine import machine  # noqa: E402
from benchmarks.report import header, parser, write_report  # noqa: E402

OBS, ACT, N = 105, 8, 5000


def data(seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {"obs": rng.standard_normal((N, OBS)).astype(np.float32),
            "actions": rng.uniform(-1, 1, (N, ACT)).astype(np.float32),
            "rewards": rng.standard_normal(N).astype(np.float32),
            "next_obs": rng.standard_normal((N, OBS)).astype(np.float32),
            "terminated": np.zeros(N, bool), "truncated": np.zeros(N, bool)}


def make_ours(hidden=(400, 300), batch=256, **kw) -> DDPG:
    net = NetConfig(hidden, activation="relu", orthogonal_init=False)
    algo = DDPG(OBS, ACT, -np.ones(ACT, np.float32), np.ones(ACT, np.float32),
                DDPGConfig(actor_net=net, critic_net=net, batch_size=batch, learning_starts=1, **kw), seed=0)
    algo.add(data())
    return algo


def ours(**kw):
    algo = make_ours(**kw)
    return lambda steps: [algo._gradient_step() for _ in range(steps)]


def floor_net():
    net = torch.nn.Sequential(torch.nn.Linear(OBS + ACT, 400), torch.nn.ReLU(), torch.nn.Linear(400, 300),
                              torch.nn.ReLU(), torch.nn.Linear(300, 1))
    x = torch.randn(256, OBS + ACT)

    def ten_forwards(steps: int) -> None:  # one "step" of the floor arm: ten forward passes
        with torch.no_grad():
            for _ in range(10 * steps):
                net(x)
    return ten_forwards


def matmul_share(steps: int = 30) -> tuple[float, float]:
    """(ms per step in aten::mm / aten::addmm, ms per step in all ops) for our float32 step, by the
    profiler's self CPU time inside real steps (so with the caches as a step leaves them)."""
    from torch.profiler import ProfilerActivity, profile

    algo = make_ours()
    for _ in range(10):
        algo._gradient_step()
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for _ in range(steps):
            algo._gradient_step()
    avg = prof.key_averages()
    mm = sum(e.self_cpu_time_total for e in avg if e.key in ("aten::mm", "aten::addmm"))
    total = sum(e.self_cpu_time_total for e in avg)
    return mm / steps / 1e3, total / steps / 1e3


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


def timed(fn, steps: int) -> tuple[float, float]:
    """(wall ms, CPU ms) per step."""
    t0, c0 = time.perf_counter(), time.process_time()
    fn(steps)
    return (time.perf_counter() - t0) / steps * 1e3, (time.process_time() - c0) / steps * 1e3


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


def measure(args) -> list[tuple]:
    """Per torch thread count: the median wall and CPU ms per step of every arm, every wall measurement, one
    forward pass (ms), the GEMM rate, the tiny step's CPU ms and the profiler's matrix-product share."""
    sides = {"ours": ours(), "ours bf16": ours(matmul_dtype="bfloat16"), "SB3": sb3(), "floor": floor_net()}
    tiny = ours(hidden=(4, 4), batch=4)
    rows = []
    for t in (int(x) for x in args.threads.split(",") if x.strip()):
        torch.set_num_threads(t)
        wall: dict[str, list[float]] = {k: [] for k in sides}
        cpu: dict[str, list[float]] = {k: [] for k in sides}
        for fn in sides.values():
            fn(20)  # warm-up
        for _ in range(args.repeats):
            for name, fn in sides.items():
                w, c = timed(fn, args.steps)
                wall[name].append(w)
                cpu[name].append(c)
        fwd, gflops = floor(t)
        tiny(50)
        overhead = statistics.median(timed(tiny, args.steps)[1] for _ in range(5))
        mm, prof_total = matmul_share()
        med_w = {k: statistics.median(v) for k, v in wall.items()}
        med_c = {k: statistics.median(v) for k, v in cpu.items()}
        rows.append((t, med_w, med_c, wall, fwd, gflops, overhead, mm, prof_total))
        print(t, "wall", med_w, "cpu", med_c, flush=True)
    return rows


def report(args, rows: list[tuple], before: dict) -> list[str]:
    lines = header("DDPG learner: milliseconds per gradient step, ours vs Stable-Baselines3", __file__,
                   env=("OMP_NUM_THREADS",), packages=("stable-baselines3",), before=before, after=machine())
    lines += [
        f"400-300 relu actor and critic, batch 256, obs 105 / action 8 (Ant-v5), {args.steps} gradient steps "
        f"per measurement, median of {args.repeats} alternating measurements per arm. Floor: ten 400-300 "
        "forward passes on 256 rows, timed as an arm of the same rounds; x floor = ms / floor.",
        "",
        "| torch threads | clock | ours float32 (ms/step) | x floor | ours bf16 (opt-in) | x floor "
        "| SB3 | x floor | floor | SB3 / ours |",
        "|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for t, med_w, med_c, _, _, _, _, _, _ in rows:
        for clock, med in (("wall", med_w), ("CPU", med_c)):
            fl = med["floor"]
            lines.append(
                f"| {t} | {clock} | {med['ours']:.2f} | {med['ours'] / fl:.2f} | {med['ours bf16']:.2f} | "
                f"{med['ours bf16'] / fl:.2f} | {med['SB3']:.2f} | {med['SB3'] / fl:.2f} | {fl:.2f} | "
                f"{med['SB3'] / med['ours']:.2f}x |")
    return lines + breakdown(rows)


def breakdown(rows: list[tuple]) -> list[str]:
    """Every measurement, and where our float32 step's time goes."""
    lines = [
        "",
        "All wall-clock measurements (ms/step, in the order taken):",
        "",
    ]
    for t, _, _, wall, _, _, _, _, _ in rows:
        lines.append(f"* {t} thread(s): " + "; ".join(
            f"{k}: " + ", ".join(f"{v:.1f}" for v in vals) for k, vals in wall.items()))
    lines += [
        "",
        "Where our float32 step's time goes. Matrix products: the share of aten::mm + aten::addmm in the "
        "profiler's self time inside real steps (the profiler adds its own cost to every op, so the share "
        "is a lower bound), and that share of the CPU ms per step above. Python + dispatch alone: CPU ms "
        "of the same step on 4-4 networks with batch 4, where the arithmetic is nil. The rest (elementwise "
        "kernels, Adam, polyak, the matrix products' cache misses) is what remains. One forward pass and "
        "the GEMM rate are timed hot, outside the steps (wall clock).",
        "",
        "| torch threads | ours, CPU ms/step | matrix products: share | ~ms | x floor "
        "| Python + dispatch alone (ms) | rest (ms) | one 400-300 forward, 256 rows (ms) "
        "| 256x400x300 matmul (GFLOP/s) |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for t, _, med_c, _, fwd, gflops, overhead, mm, prof_total in rows:
        share = mm / prof_total
        est = share * med_c["ours"]
        lines.append(f"| {t} | {med_c['ours']:.2f} | {share:.0%} | {est:.2f} | {est / med_c['floor']:.2f} | "
                     f"{overhead:.2f} | {med_c['ours'] - est - overhead:.2f} | {fwd:.2f} | {gflops:.0f} |")
    lines += [
        "",
        "Reading: ten times a forward pass is the arithmetic floor of one step on this machine (see the "
        "script's docstring). Ours skips the critic's weight gradients in the actor step (SB3 computes and "
        "discards them), uses the fused Adam kernel, clears gradients without the optimizer's zero_grad, "
        "draws only the five fields a step reads from the replay buffer (one gather each, no further copy), "
        "and blends both target networks in one multi-tensor polyak call. DDPG at one gradient step per env "
        "step runs at about 1000 / (ms per step) env steps per second end to end, whatever the collection "
        "speed.",
    ]
    return lines


def main() -> None:
    ap = parser(__doc__, out="learner_step.md")
    ap.add_argument("--threads", default="1,2", help="comma list of torch thread counts")
    ap.add_argument("--steps", type=int, default=100, help="gradient steps per measurement")
    ap.add_argument("--repeats", type=int, default=5, help="alternating measurements per side")
    args = ap.parse_args()
    before = machine()
    rows = measure(args)
    write_report(args.out, report(args, rows, before))


if __name__ == "__main__":
    main()
