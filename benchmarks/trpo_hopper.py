"""Learning benchmark: our TRPO (algos.trpo) against sb3-contrib's TRPO on Hopper-v5.

Both sides use the same settings:

* policy and value networks 64-64 tanh, orthogonal init, state-independent log-std (init 0);
* rollout of ``--n-steps`` env steps per iteration from one env, GAE(0.99, 0.95), max KL 0.01,
  CG damping 0.1, ``--cg-iters`` CG steps, 10 backtracking steps with shrink factor 0.8,
  advantage normalization;
* value function: ``--critic-epochs`` passes of minibatch-128 Adam (lr 1e-3) per iteration;
* observation normalization (ours: ``normalize_observations``; sb3: ``VecNormalize``) and a
  reward-scale fix (ours: standardized value targets, ``normalize_values``; sb3: VecNormalize's
  reward normalization, as in the rl-baselines3-zoo Hopper settings);
* deterministic evaluation (policy mean) on a separate Hopper-v5 every ``--eval-every``
  iterations, ``--eval-episodes`` episodes with fixed seeds; evaluation time is excluded from
  the reported training wall time.

The script writes ``benchmarks/results/trpo_hopper.md`` itself (command, machine, date, table,
ratios against sb3-contrib measured in the same run, a text learning curve; a PNG curve too
when matplotlib is installed). Run it in the background, e.g.::

    nohup python -m benchmarks.trpo_hopper --steps 300000 --seeds 3 > runs/trpo_hopper.log 2>&1 &

Each finished run is cached as JSON in ``benchmarks/results/trpo_hopper_runs/`` (keyed by settings);
the report merges every cached run with the same settings, so seeds can be added by later or
parallel invocations (``--seed-start 1 --seeds 2 --impl ours``) and ``--summarize-only`` rebuilds it.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from algos.collector import Collector  # noqa: E402
from algos.config import NetConfig, TRPOConfig  # noqa: E402
from algos.trpo import TRPO  # noqa: E402
from benchmarks.report import command, header, parser, utc_now, write_report  # noqa: E402

ENV_ID = "Hopper-v5"


def evaluate(act, episodes: int, seed: int, env_id: str = ENV_ID) -> float:
    """Mean undiscounted return of ``episodes`` deterministic episodes; ``act(obs (1, D)) -> (1, A)``."""
    env = gym.make(env_id)
    rets = []
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        done, ret = False, 0.0
        while not done:
            a = act(np.asarray(obs, np.float32)[None])[0]
            obs, r, term, trunc, _ = env.step(a)
            ret += float(r)
            done = term or trunc
        rets.append(ret)
    env.close()
    return float(np.mean(rets))


def run_ours(args, seed: int) -> dict:
    cfg = TRPOConfig(
        policy_net=NetConfig((64, 64), "tanh"),
        value_net=NetConfig((64, 64), "tanh"),
        gamma=0.99,
        gae_lambda=0.95,
        max_kl=0.01,
        damping=0.1,
        cg_iters=args.cg_iters,
        line_search_steps=10,
        line_search_backtrack=0.8,
        value_lr=1e-3,
        value_epochs=args.critic_epochs,
        value_minibatch_size=128,
        # the settings sb3-contrib has too (its sub_sampling_factor=1); --ours-set changes them
        fisher_max_samples=0,
        value_holdout=0.0,
    )
    cfg = dataclasses.replace(cfg, **ours_overrides(args))
    env = gym.make(args.env)
    algo = TRPO(
        env.observation_space.shape[0],
        env.action_space.shape[0],
        env.action_space.low,
        env.action_space.high,
        cfg,
        seed=seed,
    )
    env.close()
    col = Collector([lambda: gym.make(args.env)] * args.envs, algo.make_policy(), seed=seed)
    curve, train_time, train_cpu, it = [], 0.0, 0.0, 0
    while col.total_steps < args.steps:
        t0, c0 = time.perf_counter(), time.process_time()
        col.set_weights(algo.policy_weights())
        batch, _ = col.collect(args.n_steps // args.envs)
        algo.update(batch)
        train_time += time.perf_counter() - t0
        train_cpu += time.process_time() - c0
        it += 1
        if it % args.eval_every == 0 or col.total_steps >= args.steps:
            ret = evaluate(lambda o: algo.act(o, deterministic=True), args.eval_episodes, 10_000 + seed * 100,
                           args.env)
            curve.append((col.total_steps, ret, train_time, train_cpu))
            print(
                f"ours seed={seed} steps={col.total_steps} eval={ret:.1f} train_time={train_time:.0f}s",
                flush=True,
            )
    return {"impl": ours_label(args), "seed": seed, "curve": curve}


def ours_overrides(args) -> dict:
    """``--ours-set KEY=VALUE`` as TRPOConfig fields (values parsed as the field's type)."""
    out = {}
    defaults = TRPOConfig()
    for item in args.ours_set:
        key, _, value = item.partition("=")
        if not hasattr(defaults, key) or not value:
            raise SystemExit(f"--ours-set {item!r}: expected FIELD=VALUE with a TRPOConfig field")
        out[key] = type(getattr(defaults, key))(value)
    return out


def ours_label(args) -> str:
    """"ours", or "ours[field=value,...]" for a variant (its runs are cached and reported apart)."""
    over = ours_overrides(args)
    return "ours" + (f"[{','.join(f'{k}={v}' for k, v in over.items())}]" if over else "")


def run_sb3(args, seed: int) -> dict:
    from sb3_contrib import TRPO as SB3TRPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    venv = VecNormalize(
        DummyVecEnv([lambda: gym.make(args.env)] * args.envs), norm_obs=True,
        norm_reward=args.sb3_norm_reward, gamma=0.99
    )
    model = SB3TRPO(
        "MlpPolicy",
        venv,
        learning_rate=1e-3,
        n_steps=args.n_steps // args.envs,
        batch_size=128,
        gamma=0.99,
        cg_max_steps=args.cg_iters,
        cg_damping=0.1,
        line_search_shrinking_factor=0.8,
        line_search_max_iter=10,
        n_critic_updates=args.critic_epochs,
        gae_lambda=0.95,
        normalize_advantage=True,
        target_kl=0.01,
        policy_kwargs=dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=torch.nn.Tanh),
        seed=seed,
        device="cpu",
        verbose=0,
    )
    curve: list = []

    class EvalCallback(BaseCallback):
        """Evaluates at iteration boundaries (after each update) and keeps eval time out of the clock."""

        def __init__(self):
            super().__init__()
            self.iters, self.eval_time, self.eval_cpu, self.t_start, self.c_start = 0, 0.0, 0.0, None, None

        def _on_training_start(self) -> None:
            self.t_start, self.c_start = time.perf_counter(), time.process_time()

        def _on_step(self) -> bool:
            return True

        def _on_rollout_start(self) -> None:
            # Called before each rollout after the first: the previous update has finished.
            if self.num_timesteps > 0:
                self._maybe_eval(final=False)

        def _maybe_eval(self, final: bool) -> None:
            self.iters += 1
            if self.iters % args.eval_every == 0 or final:
                t0, c0 = time.perf_counter(), time.process_time()
                vn = self.model.get_vec_normalize_env()

                def act(o):
                    return self.model.predict(vn.normalize_obs(o), deterministic=True)[0]

                ret = evaluate(act, args.eval_episodes, 10_000 + seed * 100)
                train_time = t0 - self.t_start - self.eval_time
                train_cpu = c0 - self.c_start - self.eval_cpu
                self.eval_time += time.perf_counter() - t0
                self.eval_cpu += time.process_time() - c0
                curve.append((self.num_timesteps, ret, train_time, train_cpu))
                print(
                    f"sb3 seed={seed} steps={self.num_timesteps} eval={ret:.1f} train_time={train_time:.0f}s",
                    flush=True,
                )

    cb = EvalCallback()
    model.learn(total_timesteps=args.steps, callback=cb)
    cb._maybe_eval(final=True)  # the last update happens after the last rollout
    return {"impl": "sb3-contrib", "seed": seed, "curve": curve}


def summarize(results: list[dict], args, argv: list[str] | None = None) -> str:
    """The report of the cached runs ``results``; ``argv``: the arguments of the command that rebuilt it."""
    by_impl: dict[str, list[dict]] = {}
    for r in results:
        by_impl.setdefault(r["impl"], []).append(r)
    lines = header(f"TRPO on {args.env}: ours (algos.trpo) vs sb3-contrib TRPO", __file__, argv,
                   env=("OMP_NUM_THREADS",), packages=("gymnasium", "sb3-contrib"))
    lines += [
        "Written by `python -m benchmarks.trpo_hopper` (do not edit by hand); the command above rebuilt "
        "this report, the runs' own commands are below. The machine is shared with other jobs (load "
        "averages below): wall times are indicative; both implementations ran interleaved under it. "
        "OMP_NUM_THREADS=1, torch threads 1.",
        "",
        "- runs merged into this report (each run's own command, UTC start/finish, load average at its end):",
        *[
            f"  - {r['impl']} seed {r['seed']}: `{r.get('command', '?')}` ({r.get('started', '?')} -> "
            f"{r.get('finished', '?')}, load {r.get('loadavg', '?')})"
            + (f"; {r['note']}" if r.get("note") else "")
            for r in results
        ],
        f"- settings (both): steps={args.steps}, "
        f"n_steps/iteration={args.n_steps} ({args.envs} env{'s' if args.envs > 1 else ''}), "
        f"64-64 tanh pi and vf, gamma 0.99, lambda 0.95, max_kl 0.01, damping 0.1, cg_iters {args.cg_iters}, "
        f"critic epochs {args.critic_epochs} x minibatch 128 Adam lr 1e-3; sb3 VecNormalize(obs, "
        f"reward={args.sb3_norm_reward}); ours obs normalization + standardized value targets; 'ours' "
        "without brackets: the matched settings fisher_max_samples=0 (the whole batch), value_holdout=0; "
        "ours[field=value]: those fields changed (--ours-set)",
        f"- evaluation: deterministic, {args.eval_episodes} episodes, every {args.eval_every} iterations "
        f"({args.eval_every * args.n_steps} steps); eval time excluded from training wall time",
        "",
        "## Final evaluation return and training wall time",
        "",
        "| implementation | seed | steps | final eval return | mean of last 3 evals | best eval return "
        "| training wall time (s) | training CPU time (s) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    stats = {}
    for impl, rs in by_impl.items():
        rows, stats[impl] = impl_rows(impl, rs)
        lines += rows
    for ours in [k for k in stats if k.startswith("ours")]:
        if "sb3-contrib" in stats:
            lines += ratio_lines(ours, stats, by_impl)
    lines += curve_lines(results, by_impl, args.out)
    return "\n".join(lines)


def impl_rows(impl: str, rs: list[dict]) -> tuple[list[str], tuple]:
    """The table rows of the runs ``rs`` of ``impl`` and of their mean; the means (final return, mean of the
    last 3, training seconds, runs, training CPU seconds or None)."""
    lines: list[str] = []
    finals, last3s, times, bests, cpus = [], [], [], [], []
    for r in sorted(rs, key=lambda r: r["seed"]):
        steps, ret, tt = r["curve"][-1][:3]
        cpu = r["curve"][-1][3] if len(r["curve"][-1]) > 3 else None  # older runs: wall time only
        cpus.append(cpu)
        cpu_s = "n/a" if cpu is None else f"{cpu:.0f}"
        best = max(c[1] for c in r["curve"])
        last3 = float(np.mean([c[1] for c in r["curve"][-3:]]))
        finals.append(ret)
        last3s.append(last3)
        times.append(tt)
        bests.append(best)
        lines.append(
            f"| {impl} | {r['seed']} | {steps} | {ret:.1f} | {last3:.1f} | {best:.1f} | {tt:.0f} "
            f"| {cpu_s} |"
        )
    mean_cpu = None if any(c is None for c in cpus) else float(np.mean(cpus))
    lines.append(
        f"| **{impl} mean** | {len(rs)} seeds | | **{np.mean(finals):.1f}** ± {np.std(finals):.1f} | "
        f"{np.mean(last3s):.1f} ± {np.std(last3s):.1f} | {np.mean(bests):.1f} | "
        f"**{np.mean(times):.0f}** | {'n/a' if mean_cpu is None else f'{mean_cpu:.0f}'} |"
    )
    return lines, (float(np.mean(finals)), float(np.mean(last3s)), float(np.mean(times)), len(rs), mean_cpu)


def ratio_lines(ours: str, stats: dict[str, tuple], by_impl: dict[str, list[dict]]) -> list[str]:
    """``ours`` against sb3-contrib: the means' ratios, and each seed both ran."""
    o, s = stats[ours], stats["sb3-contrib"]
    lines = [
        "",
        f"## Ratios ({ours} / sb3-contrib; means over {o[3]} and {s[3]} seeds, same machine, "
        "interleaved runs)",
        "",
        f"- final eval return: {o[0]:.1f} / {s[0]:.1f} = **{o[0] / s[0]:.2f}**",
        f"- mean of the last 3 evaluations: {o[1]:.1f} / {s[1]:.1f} = **{o[1] / s[1]:.2f}**",
        f"- training wall time: {o[2]:.0f} s / {s[2]:.0f} s = **{o[2] / s[2]:.2f}** "
        f"(speed-up x{s[2] / o[2]:.2f})",
    ]
    if o[4] is not None and s[4] is not None:
        lines.append(
            f"- training CPU time (this process; insensitive to other jobs' load): {o[4]:.0f} s / "
            f"{s[4]:.0f} s = **{o[4] / s[4]:.2f}** (speed-up x{s[4] / o[4]:.2f})"
        )
    common = sorted({r["seed"] for r in by_impl[ours]} & {r["seed"] for r in by_impl["sb3-contrib"]})
    for seed in common:
        ro = next(r for r in by_impl[ours] if r["seed"] == seed)
        rsb = next(r for r in by_impl["sb3-contrib"] if r["seed"] == seed)
        lines.append(
            f"- seed {seed} alone: final {ro['curve'][-1][1]:.1f} vs {rsb['curve'][-1][1]:.1f}, "
            f"wall time {ro['curve'][-1][2]:.0f} s vs {rsb['curve'][-1][2]:.0f} s "
            f"(x{rsb['curve'][-1][2] / ro['curve'][-1][2]:.2f})"
        )
    return lines


def curve_lines(results: list[dict], by_impl: dict[str, list[dict]], out: Path) -> list[str]:
    """The mean curve per implementation (a table and a PNG) and every run's raw curve."""
    lines = ["", "## Learning curves (mean deterministic eval return over seeds)", ""]
    all_steps = sorted({c[0] for r in results for c in r["curve"]})
    head = "| steps | " + " | ".join(by_impl) + " |"
    lines += [head, "|" + "---|" * (len(by_impl) + 1)]
    for st in all_steps:
        row = [f"{st}"]
        for _impl, rs in by_impl.items():
            vals = [c[1] for r in rs for c in r["curve"] if c[0] == st]
            row.append(f"{np.mean(vals):.1f}" if vals else "")
        lines.append("| " + " | ".join(row) + " |")
    png = _plot(by_impl, out)
    if png:
        lines += ["", f"![curve]({png.name})"]
    else:
        lines += [
            "",
            "(matplotlib is not installed in the venv: no PNG curve; the table above is the curve.)",
        ]
    lines += [
        "",
        "## Raw curves (steps, eval return, training seconds)",
        "",
        "```json",
        json.dumps(results),
        "```",
        "",
    ]
    return lines


def _plot(by_impl: dict, out: Path) -> Path | None:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    fig, ax = plt.subplots(figsize=(6, 4))
    for impl, rs in by_impl.items():
        for r in rs:
            xs, ys = [c[0] for c in r["curve"]], [c[1] for c in r["curve"]]
            ax.plot(xs, ys, label=f"{impl} seed {r['seed']}")
    ax.set_xlabel("env steps")
    ax.set_ylabel("deterministic eval return")
    ax.set_title(f"TRPO {out.stem}")
    ax.legend()
    png = out.with_suffix(".png")
    fig.savefig(png, dpi=100, bbox_inches="tight")
    return png


def settings_key(args) -> str:
    """Runs with equal keys are comparable and are merged into one report."""
    env = "" if (args.env, args.envs) == (ENV_ID, 1) else f"{args.env}x{args.envs}_"
    return env + (
        f"steps{args.steps}_n{args.n_steps}_cg{args.cg_iters}_ce{args.critic_epochs}_ee{args.eval_every}"
        f"_ep{args.eval_episodes}_nr{args.sb3_norm_reward}"
    )


def run_path(args, impl: str, seed: int) -> Path:
    name = ours_label(args) if impl == "ours" else impl
    name = name.replace("[", "-").replace("]", "").replace(",", "-").replace("=", "")
    return args.out.parent / "trpo_hopper_runs" / f"{name}_seed{seed}_{settings_key(args)}.json"


def load_runs(args) -> list[dict]:
    """Every cached run with this invocation's settings (from this or earlier/parallel invocations)."""
    runs = []
    key = f"{settings_key(args)}.json"
    for f in sorted((args.out.parent / "trpo_hopper_runs").glob(f"*_{key}")):
        # <label>_seed<N>_<key>: the default env's key has no env part, so the glob also matches the
        # other envs' runs (<label>_seed<N>_<Env>x<K>_<key>); keep the exact key only
        if f.name.split("_seed", 1)[1].split("_", 1)[1] == key:
            runs.append(json.loads(f.read_text()))
    return sorted(runs, key=lambda r: (not r["impl"].startswith("ours"), r["impl"], r["seed"]))


def main(argv: list[str] | None = None) -> int:
    p = parser(__doc__, out="trpo_hopper.md")
    p.add_argument("--steps", type=int, default=300_000)
    p.add_argument("--seeds", type=int, default=3, help="number of seeds (seed-start .. seed-start+seeds-1)")
    p.add_argument("--seed-start", type=int, default=0)
    p.add_argument("--env", default=ENV_ID, help="Gymnasium id (the cached runs are keyed by it)")
    p.add_argument("--envs", type=int, default=1, help="envs stepped in turn by the collector")
    p.add_argument("--n-steps", type=int, default=1024, help="env steps per TRPO iteration (all envs)")
    p.add_argument("--cg-iters", type=int, default=15)
    p.add_argument("--critic-epochs", type=int, default=10)
    p.add_argument("--eval-every", type=int, default=20, help="iterations between evaluations")
    p.add_argument("--eval-episodes", type=int, default=5)
    p.add_argument("--impl", choices=("both", "ours", "sb3"), default="both")
    p.add_argument("--sb3-norm-reward", type=int, default=1, help="1: VecNormalize also normalizes rewards")
    p.add_argument("--ours-set", action="append", default=[], metavar="FIELD=VALUE",
                   help="a TRPOConfig field of ours that differs from the matched settings (repeatable), "
                        "e.g. fisher_max_samples=0; such runs are reported as their own implementation")
    p.add_argument("--force", action="store_true", help="rerun runs whose cached result exists")
    p.add_argument("--summarize-only", action="store_true", help="only rebuild the report from cached runs")
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    cmd = command(__file__, argv, env=("OMP_NUM_THREADS",))
    (args.out.parent / "trpo_hopper_runs").mkdir(parents=True, exist_ok=True)
    impls = {"both": ("ours", "sb3"), "ours": ("ours",), "sb3": ("sb3",)}[args.impl]
    if not args.summarize_only:
        for seed in range(args.seed_start, args.seed_start + args.seeds):
            # Interleave the two implementations so that both see the same machine load over time.
            for impl in impls:
                path = run_path(args, impl, seed)
                if path.exists() and not args.force:
                    print(f"cached: {path}")
                    continue
                started = utc_now()
                res = run_ours(args, seed) if impl == "ours" else run_sb3(args, seed)
                res.update(
                    command=cmd,
                    started=started,
                    finished=utc_now(),
                    loadavg=", ".join(f"{x:.2f}" for x in os.getloadavg()),
                )
                path.write_text(json.dumps(res))
                # Rebuild after every run so that partial results survive an interruption.
                write_report(args.out, summarize(load_runs(args), args, argv), echo=False)
    write_report(args.out, summarize(load_runs(args), args, argv), echo=False)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
