"""Learning benchmark: our DDPG (algos.ddpg) against Stable-Baselines3's DDPG on Hopper-v5.

Both arms use the same network (two hidden relu layers, default PyTorch init, critic input [s, a]), the same
optimizer settings (Adam, lr 1e-3 for actor and critic), batch size, replay size, discount, tau, Gaussian
action noise (sigma 0.1 of the half box; Hopper's box is [-1, 1]), the same number of uniformly random
warm-up steps (= learning_starts) and the same update-to-data ratio (1 gradient step per env step). The one
structural difference: SB3 takes its gradient step after every env step, ours after every chunk of
``--chunk`` env steps (``utd_ratio * chunk`` steps at once), which is how the asynchronous cluster learner
consumes worker chunks. ``--with-chunk1`` adds a third arm, ``ours_chunk1``: ours with a gradient step after
every env step, like SB3, to tell that difference apart from the rest.

Each (arm, seed) runs in its own process, pinned to one torch thread, side by side with the other arms so
that every arm sees the same machine load. An arm stops at ``--steps`` env steps or at ``--time-limit``
seconds, whichever comes first; the report says how far each arm got. Evaluation: every ``--eval-every``
env steps, ``--eval-episodes`` deterministic episodes on a separate env with fixed seeds.

The script writes ``benchmarks/results/ddpg_hopper.md`` itself (command, machine, date, curves, ratios).
``--env`` runs another task with the same settings (the DDPG row of ``benchmarks.seed_table``):

    OMP_NUM_THREADS=1 python -m benchmarks.ddpg_hopper --steps 60000 --seeds 0
    OMP_NUM_THREADS=1 python -m benchmarks.ddpg_hopper --env Walker2d-v5 --arms ours \\
        --steps 50000 --out benchmarks/results/seed_table/ddpg_Walker2d.md
"""

from __future__ import annotations

import argparse
import functools
import json
import multiprocessing as mp
import os
import time
from collections.abc import Callable

import numpy as np

from benchmarks.machine import machine
from benchmarks.report import RESULTS, header, parser, utc_now, write_report


# ----------------------------------------------------------------------------------------------- evaluation
def evaluate(act: Callable[[np.ndarray], np.ndarray], make_env: Callable, episodes: int, seed: int) -> dict:
    """Deterministic episodes with seeds seed..seed+episodes-1: mean return and mean of final infos."""
    env = make_env()
    returns, extras = [], {}
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed + ep)
        done, ret, info = False, 0.0, {}
        while not done:
            obs, r, term, trunc, info = env.step(act(np.asarray(obs, np.float32)[None])[0])
            ret += float(r)
            done = term or trunc
        returns.append(ret)
        for k in ("max_x_displacement", "success"):
            if k in info:
                extras.setdefault(k, []).append(float(info[k]))
    env.close()
    out = {"return": float(np.mean(returns)), "return_std": float(np.std(returns))}
    out.update({k: float(np.mean(v)) for k, v in extras.items()})
    return out


# ----------------------------------------------------------------------------------------------- arms
def run_ours(spec: dict) -> dict:
    """Our DDPG with the plain collector. ``spec`` holds every setting (picklable for a subprocess)."""
    import torch

    torch.set_num_threads(1)
    from algos.collector import Collector
    from algos.config import DDPGConfig, ExplorationConfig, NetConfig
    from algos.ddpg import DDPG
    from algos.exploration import make_exploration

    make_env = spec["make_env"]
    env = make_env()
    low, high = env.action_space.low, env.action_space.high
    obs_dim = int(np.prod(env.observation_space.shape))
    env.close()
    net = NetConfig(hidden_sizes=tuple(spec["net"]), activation="relu", orthogonal_init=False)
    cfg = DDPGConfig(
        actor_net=net, critic_net=net, batch_size=spec["batch_size"], buffer_size=spec["buffer_size"],
        learning_starts=spec["learning_starts"], utd_ratio=spec["utd"], gamma=0.99, tau=0.005,
        actor_lr=1e-3, critic_lr=1e-3, exploration_buffer=spec.get("exploration_buffer", "shared"),
    )
    algo = DDPG(obs_dim, len(low), low, high, cfg, seed=spec["seed"])
    # spec["exploration"] is plain (picklable): {"kind": ..., "<kind>": {field: value}}
    ex = spec["exploration"]
    sections = {name: cls(**ex[name]) for name, cls in ExplorationConfig.SECTIONS.items() if name in ex}
    ecfg = ExplorationConfig(kind=ex["kind"], warmup_steps=spec["learning_starts"], **sections)
    expl = make_exploration(ecfg, 1, low, high, seed=spec["seed"])
    col = Collector([make_env], algo.make_policy(), expl, seed=spec["seed"])
    return _train_loop(spec, algo.act, lambda n: _ours_chunk(col, algo, n), lambda: col.total_steps)


def _ours_chunk(col, algo, n: int) -> list[dict]:
    col.set_weights(algo.policy_weights())
    batch, episodes = col.collect(n)
    algo.update(batch)
    return episodes


def run_sb3(spec: dict) -> dict:
    """Stable-Baselines3 DDPG with the same settings; trained in chunks so evaluation points line up."""
    import torch

    torch.set_num_threads(1)
    from stable_baselines3 import DDPG as SB3DDPG
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.noise import NormalActionNoise

    make_env = spec["make_env"]
    env = make_env()
    act_dim = env.action_space.shape[0]
    half_box = (env.action_space.high - env.action_space.low) / 2
    sigma = spec["exploration"].get("gaussian", {}).get("sigma", 0.1) * half_box
    model = SB3DDPG(
        "MlpPolicy", env, learning_rate=1e-3, buffer_size=spec["buffer_size"],
        learning_starts=spec["learning_starts"], batch_size=spec["batch_size"], tau=0.005, gamma=0.99,
        train_freq=1, gradient_steps=max(1, int(round(spec["utd"]))),
        action_noise=NormalActionNoise(np.zeros(act_dim), sigma),
        policy_kwargs={"net_arch": list(spec["net"])}, seed=spec["seed"], device="cpu", verbose=0,
    )
    episodes: list[dict] = []

    class _Episodes(BaseCallback):
        def _on_step(self) -> bool:
            for info, done in zip(self.locals["infos"], self.locals["dones"], strict=True):
                if done and "episode" in info:
                    ep = info["episode"]
                    episodes.append({"return": float(ep["r"]), "length": int(ep["l"])})
            return True

    cb = _Episodes()
    state = {"first": True}

    def chunk(n: int) -> list[dict]:
        model.learn(n, reset_num_timesteps=state["first"], callback=cb)
        state["first"] = False
        out = list(episodes)
        episodes.clear()
        return out

    def act(obs: np.ndarray) -> np.ndarray:
        return model.predict(obs, deterministic=True)[0]

    return _train_loop(spec, act, chunk, lambda: int(model.num_timesteps))


def _train_loop(spec: dict, act, chunk, steps_done) -> dict:
    """Shared driver: chunks of env steps, evaluation every eval_every steps, time limit, progress file."""
    t_start = time.perf_counter()
    train_time = 0.0
    curve = [dict(step=0, wall=0.0, **evaluate(act, spec["make_env"], spec["eval_episodes"], 10_000))]
    train_eps: list[dict] = []
    next_eval = spec["eval_every"]
    stopped = "steps"
    while steps_done() < spec["steps"]:
        if time.perf_counter() - t_start > spec["time_limit"]:
            stopped = "time limit"
            break
        t0 = time.perf_counter()
        train_eps += chunk(spec["chunk"])
        train_time += time.perf_counter() - t0
        if steps_done() >= next_eval:
            ev = evaluate(act, spec["make_env"], spec["eval_episodes"], 10_000)
            curve.append(dict(step=int(steps_done()), wall=time.perf_counter() - t_start, **ev))
            next_eval += spec["eval_every"]
            _write_progress(spec, curve, train_eps, train_time, steps_done(), "running")
    out = _write_progress(spec, curve, train_eps, train_time, steps_done(), stopped)
    return out


def _write_progress(spec, curve, train_eps, train_time, steps, stopped) -> dict:
    keys = sorted({k for e in train_eps for k, v in e.items() if isinstance(v, int | float | bool)})
    summary = {
        "arm": spec["arm"], "seed": spec["seed"], "steps": int(steps), "stopped": stopped,
        "train_time_s": train_time, "steps_per_s": steps / train_time if train_time > 0 else float("nan"),
        "curve": curve, "train_episodes": len(train_eps),
        "train_episode_means": {k: float(np.mean([float(e[k]) for e in train_eps if k in e])) for k in keys},
        "train_episode_stats": [
            {k: float(e[k]) for k in ("return", "length", "max_x_displacement", "success") if k in e}
            for e in train_eps
        ],
    }
    raw = RESULTS / "raw"
    raw.mkdir(parents=True, exist_ok=True)
    (raw / f"{spec['bench']}_{spec['arm']}_seed{spec['seed']}.json").write_text(json.dumps(summary))
    return summary


def _dispatch(spec: dict) -> dict:
    fn = {"ours": run_ours, "sb3": run_sb3}[spec["runner"]]
    return fn(spec)


def run_arms(specs: list[dict], procs: int | None = None) -> list[dict]:
    """Every spec in its own process; ``procs`` at a time (default: all at once, so that every arm sees the
    same machine load; with fewer, the specs start in the order given)."""
    ctx = mp.get_context("spawn")
    with ctx.Pool(min(len(specs), procs or len(specs))) as pool:
        return pool.map(_dispatch, specs, chunksize=1)


# ----------------------------------------------------------------------------------------------- report
def curves_table(results: list[dict], arms: list[str], metric: str = "return", fmt: str = ".1f") -> list[str]:
    """Markdown table: eval step -> mean over seeds of ``metric`` for each arm (steps common to all arms)."""
    by_arm: dict[str, dict[int, list[float]]] = {a: {} for a in arms}
    for r in results:
        for pt in r["curve"]:
            by_arm[r["arm"]].setdefault(pt["step"], []).append(pt.get(metric, float("nan")))
    steps = sorted(set.intersection(*[set(v) for v in by_arm.values()])) if by_arm else []
    lines = ["| env steps | " + " | ".join(arms) + " |", "|---:|" + "---:|" * len(arms)]
    for s in steps:
        cells = []
        for a in arms:
            v = by_arm[a][s]
            cells.append(f"{np.mean(v):{fmt}}" + (f" ± {np.std(v):{fmt}}" if len(v) > 1 else ""))
        lines.append(f"| {s} | " + " | ".join(cells) + " |")
    return lines


def ascii_curve(results: list[dict], arms: list[str], metric: str = "return", width: int = 50) -> list[str]:
    """A small text plot of the mean eval curve of each arm (one row per eval point)."""
    table = {a: {} for a in arms}
    for r in results:
        for pt in r["curve"]:
            table[r["arm"]].setdefault(pt["step"], []).append(pt.get(metric, float("nan")))
    vals = [np.mean(v) for t in table.values() for v in t.values()]
    lo, hi = (min(vals), max(vals)) if vals else (0.0, 1.0)
    hi = hi if hi > lo else lo + 1.0
    marks = "oxv+"
    legend = ", ".join(f"{c}={a}" for c, a in zip(marks, arms, strict=False))
    lines = ["```", f"{metric}: {lo:.1f} .. {hi:.1f}   ({legend}; * = both)"]
    steps = sorted({s for t in table.values() for s in t})
    for s in steps:
        row = [" "] * (width + 1)
        for mark, a in zip(marks, arms, strict=False):
            if s in table[a]:
                pos = int(round((np.mean(table[a][s]) - lo) / (hi - lo) * width))
                row[pos] = mark if row[pos] == " " else "*"
        lines.append(f"{s:>8} |" + "".join(row) + "|")
    lines.append("```")
    return lines


def report(results: list[dict], args, before: dict, started: str) -> list[str]:
    arms = [a for a in ("ours", "sb3", "ours_chunk1") if any(r["arm"] == a for r in results)]
    res = {a: [r for r in results if r["arm"] == a] for a in arms}
    title = f"DDPG on {args.env}: ours (algos.ddpg)" + (" vs Stable-Baselines3 DDPG" if "sb3" in arms else "")
    lines = header(title, __file__, env=("OMP_NUM_THREADS",), packages=("gymnasium", "stable-baselines3"),
                   before=before, after=machine(), started=started)
    lines += [
        "Written by `python -m benchmarks.ddpg_hopper` (do not edit by hand). The machine is shared; every "
        "arm ran at the same time in its own process with one torch thread, so all arms saw the same load.",
        "",
        f"- settings (both arms): net {tuple(args.net)} relu, batch {args.batch_size}, "
        f"buffer {args.buffer_size}, learning_starts {args.learning_starts} (uniform random warm-up), "
        f"UTD {args.utd}, gamma 0.99, tau 0.005, "
        f"Adam 1e-3, Gaussian noise sigma 0.1; ours updates every {args.chunk} env steps, SB3 every step"
        + (", ours_chunk1 every step" if "ours_chunk1" in arms else ""),
        f"- budget per arm: {args.steps} env steps or {args.time_limit:.0f} s; seeds {args.seeds}; "
        f"evaluation every {args.eval_every} steps, {args.eval_episodes} deterministic episodes",
        "",
        "## Evaluation return (mean over seeds)",
        "",
        *curves_table(results, arms),
        "",
        *ascii_curve(results, arms),
        "",
        "## Speed and final numbers",
        "",
        "| arm | seed | env steps reached | stopped by | train wall s | env steps/s | final eval return |",
        "|---|---:|---:|---|---:|---:|---:|",
    ]
    for r in results:
        lines.append(
            f"| {r['arm']} | {r['seed']} | {r['steps']} | {r['stopped']} | {r['train_time_s']:.0f} | "
            f"{r['steps_per_s']:.1f} | {r['curve'][-1]['return']:.1f} |"
        )
    sps = {a: np.mean([r["steps_per_s"] for r in res[a]]) for a in arms if res[a]}
    common = curves_table(results, arms)[2:]
    lines += ["", "## Ratios (ours / SB3, same run, same machine)", ""]
    for a in arms:
        if a != "sb3" and a in sps and "sb3" in sps:
            lines.append(f"- env steps per second, {a} / sb3: {sps[a]:.1f} / {sps['sb3']:.1f} = "
                         f"{sps[a] / sps['sb3']:.2f}")
    if common:
        last = [c.strip() for c in common[-1].strip("|").split("|")]
        lines.append(f"- eval return at the last common step ({last[0]}): "
                     + ", ".join(f"{a} {v}" for a, v in zip(arms, last[1:], strict=True)))
    lines += ["", "Mean eval return over the evaluations from 10000 steps on (mean over seeds):", ""]
    for a in arms:
        pts = [pt["return"] for r in res[a] for pt in r["curve"] if pt["step"] >= 10_000]
        if pts:
            lines.append(f"- {a}: {np.mean(pts):.1f} ({len(pts)} evaluations)")
    lines += [
        "",
        "Reading guide: MuJoCo benchmarks are usually run for 1M steps; on this shared 2-core machine the "
        "budget above is far shorter, so this compares the two implementations early in learning, not their "
        "final performance. DDPG evaluation returns jump by hundreds between neighbouring evaluations, so "
        "with one or two seeds only a large, persistent difference between arms means anything.",
    ]
    return lines


# ----------------------------------------------------------------------------------------------- main
def make_gym(env_id: str = "Hopper-v5"):
    import gymnasium as gym

    return gym.make(env_id)



def base_parser(doc: str | None) -> argparse.ArgumentParser:
    """The options every DDPG learning benchmark has (this one, ``benchmarks.polyrl_sparse``)."""
    p = parser(doc)
    p.add_argument("--steps", type=int, default=60_000, help="env steps per arm")
    p.add_argument("--time-limit", type=float, default=3600.0, help="wall seconds per arm")
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--net", type=int, nargs="+", default=[64, 64])
    p.add_argument("--batch-size", type=int, default=128)
    p.add_argument("--buffer-size", type=int, default=1_000_000)
    p.add_argument("--learning-starts", type=int, default=5000)
    p.add_argument("--utd", type=float, default=1.0)
    p.add_argument("--chunk", type=int, default=50)
    p.add_argument("--eval-every", type=int, default=5000)
    p.add_argument("--eval-episodes", type=int, default=5)
    return p


def spec_from_args(args, bench: str, arm: str, runner: str, seed: int, make_env, exploration: dict) -> dict:
    return {
        "bench": bench, "arm": arm, "runner": runner, "seed": seed, "make_env": make_env,
        "exploration": exploration, "steps": args.steps, "time_limit": args.time_limit,
        "net": list(args.net), "batch_size": args.batch_size, "buffer_size": args.buffer_size,
        "learning_starts": args.learning_starts, "utd": args.utd, "chunk": args.chunk,
        "eval_every": args.eval_every, "eval_episodes": args.eval_episodes,
    }


def main() -> None:
    p = base_parser(__doc__)
    p.add_argument("--with-chunk1", action="store_true",
                   help="add the arm ours_chunk1: ours with a gradient step after every env step")
    p.add_argument("--out", default=RESULTS / "ddpg_hopper.md",
                   help="report file (default benchmarks/results/ddpg_hopper.md)")
    p.add_argument("--env", default="Hopper-v5",
                   help="Gymnasium id; raw runs of another env are named ddpg_<Task>_<arm>_seed<N>.json")
    p.add_argument("--arms", nargs="+", choices=("ours", "sb3"), default=["ours", "sb3"])
    p.add_argument("--procs", type=int, default=None, help="runs at a time (default: all at once)")
    args = p.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    before = machine()
    started = utc_now()
    noise = {"kind": "gaussian", "gaussian": {"sigma": 0.1}}
    bench = "ddpg_hopper" if args.env == "Hopper-v5" else f"ddpg_{args.env.split('-')[0]}"
    make_env = functools.partial(make_gym, args.env)
    specs = [
        spec_from_args(args, bench, arm, arm, seed, make_env, noise)
        for seed in args.seeds
        for arm in args.arms
    ]
    if args.with_chunk1:
        for seed in args.seeds:
            spec = spec_from_args(args, bench, "ours_chunk1", "ours", seed, make_env, noise)
            specs.append(dict(spec, chunk=1))
    results = run_arms(specs, args.procs)
    print(write_report(args.out, report(results, args, before, started), echo=False))


if __name__ == "__main__":
    main()
