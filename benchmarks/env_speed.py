"""Env steps per second of every preset vs raw MuJoCo and vs Gymnasium's Ant-v5, in one run.

For each preset (random actions, fixed seed):

* ``raw``: ``mujoco.mj_step(model, data, nstep=frame_skip)`` on the preset's own compiled model, the
  same actions and initial state as the env run, reported in env steps/s (substeps/s / frame_skip);
* ``env``: ``ClimbAntEnv.step`` (unwrapped) with terminations off, so it integrates exactly the
  same trajectory as ``raw``: ``env/raw`` is the cost of everything the env adds (rewards, terrain
  lookups, contact checks, ``mj_rnePostConstraint`` for the contact cost, observation, info);
* ``make``: ``gymnasium.make`` with default terminations and auto-reset: what a collector sees;
* ``Ant-v5``: ``gymnasium.make("Ant-v5")``, random actions, auto-reset, measured in the same run.

Each measurement is repeated ``--rounds`` times interleaved (raw, env, make, ...) and the best
round is kept, which is the least disturbed by other processes on a shared machine.

    OMP_NUM_THREADS=1 python -m benchmarks.env_speed --steps 2000 --rounds 3

Writes ``benchmarks/results/env_speed.md`` (itself), including this command and the machine.
"""

from __future__ import annotations

import time

import gymnasium
import mujoco
import numpy as np

import climb  # noqa: F401  (registers the ids)
from benchmarks.machine import machine
from benchmarks.report import header, parser, write_report
from climb.courses import PRESETS
from climb.env import ClimbAntEnv


def _actions(n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1.0, 1.0, size=(n, 8))


class _Clock:
    """Wall-clock and process-CPU rates of one timed loop: (wall steps/s, cpu steps/s)."""

    def __enter__(self):
        self.w, self.c = time.perf_counter(), time.process_time()
        return self

    def __exit__(self, *exc):
        self.wall = time.perf_counter() - self.w
        self.cpu = time.process_time() - self.c

    def rates(self, n: int) -> tuple[float, float]:
        return n / self.wall, n / max(self.cpu, 1e-9)


def time_env(env: ClimbAntEnv, actions: np.ndarray, seed: int) -> tuple[float, float]:
    env.reset(seed=seed)
    with _Clock() as c:
        for a in actions:
            env.step(a)
    return c.rates(len(actions))


def time_raw(env: ClimbAntEnv, actions: np.ndarray, seed: int) -> tuple[float, float]:
    """Same model, same initial state and actions as :func:`time_env`, bare mj_step."""
    env.reset(seed=seed)
    m = env.model
    d = mujoco.MjData(m)
    d.qpos[:] = env.data.qpos
    d.qvel[:] = env.data.qvel
    mujoco.mj_forward(m, d)
    n = env.cfg.frame_skip
    with _Clock() as c:
        for a in actions:
            d.ctrl[:] = a
            mujoco.mj_step(m, d, nstep=n)
    return c.rates(len(actions))


def time_make(env: gymnasium.Env, actions: np.ndarray, seed: int) -> tuple[float, float]:
    env.reset(seed=seed)
    with _Clock() as c:
        for a in actions:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()
    return c.rates(len(actions))


def measure(args) -> tuple[list[tuple], tuple[float, float]]:
    """Per preset ``(name, (raw wall, cpu), (env wall, cpu), (make wall, cpu))`` steps/s, the best of the
    rounds; and Ant-v5's best ``(wall, cpu)``."""
    actions = _actions(args.steps, args.seed)
    ant = gymnasium.make("Ant-v5")
    ant.action_space.seed(args.seed)
    ant_rates = []
    rows = []
    for name in args.presets:
        free = ClimbAntEnv(course=name, terminate_when_unhealthy=False, terminate_on_torso_contact=False)
        made = gymnasium.make("climb/AntClimb-v0", course=name)
        raw, env, mk = [], [], []
        for r in range(args.rounds):
            raw.append(time_raw(free, actions, args.seed + r))
            env.append(time_env(free, actions, args.seed + r))
            mk.append(time_make(made, actions, args.seed + r))
            ant_rates.append(time_make(ant, actions, args.seed + r))
        best = [tuple(max(v[k] for v in vals) for k in (0, 1)) for vals in (raw, env, mk)]
        rows.append((name, *best))
        (rw, rc), (ew, ec), (mw, mc) = best
        print(f"{name:22s} cpu: raw {rc:7.0f} env {ec:7.0f} ({ec / rc:.3f}) make {mc:7.0f} | "
              f"wall: raw {rw:7.0f} env {ew:7.0f} ({ew / rw:.3f}) steps/s", flush=True)
        free.close()
        made.close()
    ant_w, ant_c = max(r[0] for r in ant_rates), max(r[1] for r in ant_rates)
    print(f"Ant-v5 (gymnasium.make, auto-reset): cpu {ant_c:.0f}, wall {ant_w:.0f} steps/s")
    return rows, (ant_w, ant_c)


def report(args, rows: list[tuple], ant: tuple[float, float], before: dict, argv) -> list[str]:
    ant_w, ant_c = ant
    lines = header("Env speed: climbing Ant vs raw MuJoCo vs Gymnasium Ant-v5", __file__, argv,
                   env=("OMP_NUM_THREADS",), packages=("mujoco", "gymnasium"), before=before, after=machine())
    lines += [
        f"{args.steps} random-action env steps per measurement (frame_skip 5, dt 0.05 s), best of "
        f"{args.rounds} interleaved rounds. `raw` = bare `mj_step(nstep=5)` on the same compiled model, same "
        "actions and initial state, in env steps/s; `env` = `ClimbAntEnv.step` unwrapped with terminations "
        "off (the same trajectory as raw); `make` = `gymnasium.make` with default terminations and resets. "
        "Rates from process CPU time (robust to other processes on a shared machine) and, in brackets, "
        f"wall-clock. Ant-v5 (`gymnasium.make`, auto-reset) in the same run: **{ant_c:.0f}** "
        f"({ant_w:.0f} wall) steps/s.",
        "",
        "| preset | raw | env | env / raw (goal >= 0.75) | make | make / Ant-v5 |",
        "|---|---|---|---|---|---|",
    ]
    for name, (rw, rc), (ew, ec), (mw, mc) in rows:
        lines.append(f"| {name} | {rc:.0f} ({rw:.0f}) | {ec:.0f} ({ew:.0f}) | **{ec / rc:.3f}** "
                     f"({ew / rw:.3f}) | {mc:.0f} ({mw:.0f}) | {mc / ant_c:.3f} ({mw / ant_w:.3f}) |")
    ratios = [r[2][1] / r[1][1] for r in rows]
    wall = [r[2][0] / r[1][0] for r in rows]
    lines += ["", f"env / raw (CPU time): min {min(ratios):.3f}, median {float(np.median(ratios)):.3f}; "
              f"wall-clock: min {min(wall):.3f}, median {float(np.median(wall)):.3f}, "
              f"over {len(rows)} presets."]
    return lines


def main(argv: list[str] | None = None) -> int:
    p = parser(__doc__, out="env_speed.md")
    p.add_argument("--steps", type=int, default=2000, help="env steps per measurement")
    p.add_argument("--rounds", type=int, default=3, help="interleaved repetitions (best kept)")
    p.add_argument("--presets", nargs="*", default=list(PRESETS), help="preset names (default: all)")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    for name in args.presets:
        if name not in PRESETS:
            raise SystemExit(f"--presets: {name!r} is not a preset; allowed: {sorted(PRESETS)}")
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:
        pass
    before = machine()
    rows, ant = measure(args)
    write_report(args.out, report(args, rows, ant, before, argv), echo=False)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
