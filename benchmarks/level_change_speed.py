"""Cost of curriculum level changes at reset, as a fraction of collection time, in one run.

The worst scheduler for level changes draws a new continuous level for every episode. This script runs
``--envs`` envs of each of ``--ids`` with uniform random actions and short episodes (time limit
``--episode-steps``; random actions end many earlier, the mean length is reported), in three modes,
interleaved in the same run:

* ``fixed``: no level change (every reset keeps the env's level): the baseline;
* ``random``: every reset gets a new level, ``slope_deg`` uniform in ``--slope`` and ``friction`` uniform
  in ``--friction`` (drawn per episode by a thin wrapper, as a scheduler would): the terrain is edited in
  place;
* ``recompile``: the same levels with in-place edits off (``ClimbAntEnv.in_place_edits = False``): every
  level is compiled, the path every level change took before.

and two loops: ``plain``, the envs stepped one after the other with a finished env reset at once (the
collector's loop, nothing else), and ``collector``, ``algos.collector.Collector`` with a random policy
(the collection a rollout worker runs: batch storage and episode records included).

Reported per loop, id and mode: env steps per second (process CPU time), the mean episode length, the
time of one ``reset`` and the **level-change share**: ``resets x (ms per reset - ms per reset of
fixed) / collection time``, the fraction of the collection time that level changes cost. Each
configuration runs ``--rounds`` times, interleaved; the median round is kept.

    OMP_NUM_THREADS=1 python -m benchmarks.level_change_speed

Writes ``benchmarks/results/level_change_speed.md`` (itself), including this command and the machine.
"""

from __future__ import annotations

import argparse
import time

import gymnasium
import numpy as np

import climb  # noqa: F401  (registers the ids)
from algos.collector import Collector
from benchmarks.machine import machine
from benchmarks.report import header, parser, write_report

MODES = ("fixed", "random", "recompile")
LOOPS = ("plain", "collector")
#: ``{(loop, env id, mode): [one result per round]}``
Results = dict[tuple[str, str, str], list[dict[str, float]]]


class Levels(gymnasium.Wrapper):
    """Draws a new level at every reset (unless ``fixed``) and times the env's resets."""

    def __init__(self, env: gymnasium.Env, mode: str, slope: tuple[float, float],
                 friction: tuple[float, float], seed: int) -> None:
        super().__init__(env)
        env.unwrapped.in_place_edits = mode != "recompile"
        self.mode, self.slope, self.friction = mode, slope, friction
        self.rng = np.random.default_rng(seed)
        self.resets, self.reset_s, self.lengths, self._length = 0, 0.0, [], 0

    def reset(self, *, seed=None, options=None):
        if self.mode != "fixed":
            options = {"slope_deg": float(self.rng.uniform(*self.slope)),
                       "friction": float(self.rng.uniform(*self.friction))}
        t0 = time.process_time()
        out = self.env.reset(seed=seed, options=options)
        self.reset_s += time.process_time() - t0
        self.resets += 1
        if self._length:
            self.lengths.append(self._length)
        self._length = 0
        return out

    def step(self, action):
        self._length += 1
        return self.env.step(action)


class RandomPolicy:
    """Uniform random actions in [-1, 1] (the collector's policy protocol, no weights)."""

    def __init__(self, act_dim: int, seed: int) -> None:
        self.act_dim, self.rng = act_dim, np.random.default_rng(seed)

    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        return self.rng.uniform(-1.0, 1.0, size=(len(obs), self.act_dim)).astype(np.float32)

    def load_weights(self, weights) -> None:
        pass


def run(loop: str, env_id: str, mode: str, args: argparse.Namespace, seed: int) -> dict[str, float]:
    """One measurement: ``args.steps`` steps of each of ``args.envs`` envs (after their first reset)."""
    def make(i: int) -> Levels:
        return Levels(gymnasium.make(env_id, max_episode_steps=args.episode_steps), mode, args.slope,
                      args.friction, seed + 100 + i)

    if loop == "plain":
        envs = [make(i) for i in range(args.envs)]
        for i, env in enumerate(envs):
            env.reset(seed=seed + i)
        actions = np.random.default_rng(seed).uniform(-1.0, 1.0, size=(args.steps, args.envs, 8))
        for env in envs:  # the first resets (and the compiles of __init__) are not part of the measurement
            env.resets, env.reset_s = 0, 0.0
        c0, w0 = time.process_time(), time.perf_counter()
        for t in range(args.steps):
            for i, env in enumerate(envs):
                _, _, terminated, truncated, _ = env.step(actions[t, i])
                if terminated or truncated:
                    env.reset()
        cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    else:
        col = Collector([lambda i=i: make(i) for i in range(args.envs)], RandomPolicy(8, seed), seed=seed)
        envs = col.envs
        col.collect(1)  # the first resets
        for env in envs:
            env.resets, env.reset_s = 0, 0.0
        c0, w0 = time.process_time(), time.perf_counter()
        col.collect(args.steps)
        cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    resets = sum(env.resets for env in envs)
    reset_s = sum(env.reset_s for env in envs)
    lengths = [n for env in envs for n in env.lengths]
    for env in envs:
        env.close()
    n = args.steps * args.envs
    return {"rate": n / cpu, "wall_rate": n / wall, "cpu": cpu, "resets": resets,
            "reset_ms": 1e3 * reset_s / max(resets, 1),
            "episode": float(np.mean(lengths)) if lengths else 0.0}


def measure(args) -> Results:
    """Every configuration, interleaved in every round."""
    results: Results = {}
    for r in range(args.rounds):
        for loop in args.loops:
            for env_id in args.ids:
                for mode in MODES:
                    res = run(loop, env_id, mode, args, args.seed + 1000 * r)
                    results.setdefault((loop, env_id, mode), []).append(res)
                    print(f"round {r} {loop:9s} {env_id:26s} {mode:9s} {res['rate']:6.0f} steps/s (cpu), "
                          f"{res['resets']:4d} resets of {res['reset_ms']:.2f} ms, "
                          f"mean episode {res['episode']:.1f} steps", flush=True)
    return results


def report(args, results: Results, before: dict, argv) -> list[str]:
    def median(key: tuple[str, str, str]) -> dict[str, float]:
        runs = sorted(results[key], key=lambda x: x["rate"])
        return runs[len(runs) // 2]

    lines = header("Level-change speed: a new continuous level at every reset vs a fixed level", __file__,
                   argv, env=("OMP_NUM_THREADS",), packages=("mujoco", "gymnasium"), before=before,
                   after=machine())
    lines += [
        f"{args.envs} envs per id, uniform random actions, {args.steps} steps of each env per measurement, "
        f"`max_episode_steps` {args.episode_steps} (random actions end most episodes earlier: see the mean "
        f"length). `fixed`: no level change; `random`: every reset gets `slope_deg` ~ U{tuple(args.slope)} "
        f"and `friction` ~ U{tuple(args.friction)}, edited in place; `recompile`: the same levels with "
        "`ClimbAntEnv.in_place_edits = False`, so every level is compiled (the old path). `plain`: the envs "
        "stepped in a loop, nothing else; `collector`: `algos.collector.Collector` with a random policy. "
        "Rates from process CPU time (wall-clock in brackets); median of "
        f"{args.rounds} interleaved rounds. **Level-change share** = resets x (ms per reset - ms per reset "
        "of `fixed`) / collection time: the share of collection time that level changes cost (target: "
        "below 5% for `random`).",
        "",
        "| loop | env id | mode | env steps/s | mean episode (steps) | resets | ms per reset | "
        "level-change share |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for loop in args.loops:
        for env_id in args.ids:
            base = median((loop, env_id, "fixed"))
            for mode in MODES:
                m = median((loop, env_id, mode))
                share = m["resets"] * (m["reset_ms"] - base["reset_ms"]) / 1e3 / m["cpu"]
                cell = "-" if mode == "fixed" else f"**{100 * share:.1f}%**"
                lines.append(f"| {loop} | {env_id} | {mode} | {m['rate']:.0f} ({m['wall_rate']:.0f}) | "
                             f"{m['episode']:.1f} | {m['resets']} | {m['reset_ms']:.2f} | {cell} |")
    lines += ["", "One level change (ms per reset minus that of `fixed`, median rounds):", ""]
    for loop in args.loops:
        for env_id in args.ids:
            f, r, c = (median((loop, env_id, mode))["reset_ms"] for mode in MODES)
            lines.append(f"* {loop}, {env_id}: in place +{r - f:.2f} ms, recompiling +{c - f:.2f} ms "
                         f"({(c - f) / max(r - f, 1e-9):.0f}x).")
    return lines


def main(argv: list[str] | None = None) -> int:
    p = parser(__doc__, out="level_change_speed.md")
    p.add_argument("--ids", nargs="*", default=["climb/AntSlope-v0", "climb/AntGroovedSlope-v0"])
    p.add_argument("--loops", nargs="*", default=list(LOOPS), choices=LOOPS)
    p.add_argument("--envs", type=int, default=4, help="envs stepped together (as one collector's)")
    p.add_argument("--steps", type=int, default=1000, help="steps of every env per measurement")
    p.add_argument("--episode-steps", type=int, default=50, help="max_episode_steps (time limit)")
    p.add_argument("--slope", type=float, nargs=2, default=(0.0, 45.0), help="slope_deg range of the levels")
    p.add_argument("--friction", type=float, nargs=2, default=(0.5, 1.5), help="friction range of the levels")
    p.add_argument("--rounds", type=int, default=3, help="interleaved repetitions (median kept)")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    before = machine()
    results = measure(args)
    write_report(args.out, report(args, results, before, argv))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
