"""Learning benchmark: our PPO against Stable-Baselines3's at rl-baselines3-zoo's Hopper and Walker2d values.

The two sides, on Hopper-v5 and Walker2d-v5:

* **sb3**: ``stable_baselines3.PPO`` with the numbers of rl-baselines3-zoo's ``hyperparams/ppo.yml``
  (entries Hopper-v4 and Walker2d-v4, the same as their -v3 entries; :data:`ZOO`), wrapped as the zoo does
  for ``normalize: true``: ``VecNormalize`` of observations and rewards with the algorithm's gamma, one env.
* **ours**: ``climb train configs/hopper_ppo.yaml`` / ``configs/walker2d_ppo.yaml`` in a subprocess (real
  Ray actors: one worker with one env, one learner), its curve read back from the run's TensorBoard events
  (``eval/episodic_return``). The configs' headers say where each value comes from and what differs.

Both are evaluated at the same env steps, after the update that ends every ``--eval-every`` steps (a
multiple of the 512-step rollout) and after the last one, with ``--eval-episodes`` deterministic episodes
(policy mean) reset with the same seeds (``cluster.runtime.evaluate.eval_seed(seed) + e``, ours' evaluation
stream). Wall times: ``wall`` is the whole run, evaluations included on both sides (ours: the spans of its
event files, so a resume's gap does not count; sb3: the process's clock around ``learn``); ``train`` leaves
sb3's evaluations out, and for ours is the sum of ``perf/iteration_sec`` (its evaluations run in a
background thread beside training, so they are not waited for but do take CPU).

Resumable: every finished run is a JSON file in ``<out stem>_runs/<settings>/`` and is skipped when it
exists, so later invocations add seeds or envs and ``--summarize-only`` rebuilds the report. An sb3 run
saves its model and normalizer at every evaluation and continues from them (with fresh generators, and a
reset of the env) after an interruption; an unfinished run of ours is continued with ``climb train
--resume`` from its newest checkpoint (``checkpoint.every`` of the config). The report, Markdown with the
commands that produced it, and one PNG of the curves per env are rebuilt after every run::

    nohup python -m benchmarks.ppo_mujoco > runs/ppo_mujoco.log 2>&1 &

Needs ``stable-baselines3`` and ``rliable`` (``pip install -e '.[bench]'``).
"""

from __future__ import annotations

import json
import os
import shlex
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from benchmarks import rl_stats  # noqa: E402
from benchmarks.compare_runs import wall_minutes  # noqa: E402
from benchmarks.machine import fmt_load, machine  # noqa: E402
from benchmarks.report import ROOT, command, header, parser, utc_now, write_report  # noqa: E402
from benchmarks.trpo_hopper import evaluate  # noqa: E402
from cluster.config.loader import load_config  # noqa: E402
from cluster.outputs import tags  # noqa: E402
from cluster.outputs.tb import read_scalars  # noqa: E402
from cluster.runtime.evaluate import eval_seed  # noqa: E402

#: rl-baselines3-zoo, hyperparams/ppo.yml (DLR-RM/rl-baselines3-zoo): the tuned Hopper-v4 and Walker2d-v4
#: entries (the same numbers as Hopper-v3 / Walker2d-v3), all with ``normalize: true``, ``n_envs: 1``,
#: ``n_timesteps: 1e6``, a constant learning rate. Walker2d has no policy_kwargs: SB3's MlpPolicy defaults.
ZOO: dict[str, dict] = {
    "Hopper-v5": dict(n_steps=512, batch_size=32, gamma=0.999, learning_rate=9.80828e-05,
                      ent_coef=0.00229519, clip_range=0.2, n_epochs=5, gae_lambda=0.99, max_grad_norm=0.7,
                      vf_coef=0.835671,
                      policy_kwargs=dict(log_std_init=-2.0, ortho_init=False, activation_fn="relu",
                                         net_arch=dict(pi=[256, 256], vf=[256, 256]))),
    "Walker2d-v5": dict(n_steps=512, batch_size=32, gamma=0.99, learning_rate=5.05041e-05,
                        ent_coef=0.000585045, clip_range=0.1, n_epochs=20, gae_lambda=0.95, max_grad_norm=1.0,
                        vf_coef=0.871923, policy_kwargs={}),
}
#: the shipped experiment of ours per env
CONFIGS = {"Hopper-v5": "configs/hopper_ppo.yaml", "Walker2d-v5": "configs/walker2d_ppo.yaml"}
IMPLS = ("ours", "sb3")
_ACTIVATIONS = {"relu": torch.nn.ReLU, "tanh": torch.nn.Tanh}


def shown(path: Path) -> str:
    """``path`` relative to the repository when it is inside it."""
    path = Path(path).resolve()
    return str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path)


# ----------------------------------------------------------------------------------------------------------
# the zoo's numbers in our configs, and where runs live
# ----------------------------------------------------------------------------------------------------------


def config_mismatches(env_id: str) -> list[str]:
    """Where the shipped config of ours differs from the zoo's numbers it stands for (none, unless someone
    edited one side): the batch, the update, the networks, the normalizers and SB3's defaults."""
    cfg = load_config(ROOT / CONFIGS[env_id])
    hp, pk, algo = ZOO[env_id], ZOO[env_id]["policy_kwargs"], cfg.algo.config
    same = ("gamma", "gae_lambda", "clip_range", "learning_rate", "n_epochs", "ent_coef", "vf_coef",
            "max_grad_norm")
    want = {**{k: hp[k] for k in same}, "minibatch_size": hp["batch_size"], "lr_schedule": "constant",
            "init_log_std": pk.get("log_std_init", 0.0), "normalize_observations": True, "obs_clip": 10.0,
            "normalize_advantages": "minibatch", "clip_range_vf": 0.0, "target_kl": 0.0, "adam_eps": 1e-5}
    arch = pk.get("net_arch", {"pi": [64, 64], "vf": [64, 64]})
    for name, key in (("policy_net", "pi"), ("value_net", "vf")):
        want[name] = (tuple(arch[key]), pk.get("activation_fn", "tanh"), pk.get("ortho_init", True))
    got = {k: getattr(algo, k) for k in want}
    for name in ("policy_net", "value_net"):
        net = got[name]
        got[name] = (net.hidden_sizes, net.activation, net.orthogonal_init)
    out = [f"algo.{k} {got[k]!r}, zoo {v!r}" for k, v in want.items() if got[k] != v]
    run = (cfg.env.id, cfg.algo.name, cfg.train.steps_per_iteration, cfg.workers.num_envs)
    if run != (env_id, "ppo", hp["n_steps"], 1):
        out.append(f"env id, algo, steps_per_iteration, envs {run!r}, zoo {env_id}, ppo, {hp['n_steps']}, 1")
    return out


def settings_key(args) -> str:
    """Runs with equal keys are comparable and are merged into one report."""
    return f"steps{args.steps}_ee{args.eval_every}_ep{args.eval_episodes}"


def runs_dir(args) -> Path:
    return args.out.parent / f"{args.out.stem}_runs" / settings_key(args)


def result_path(args, impl: str, env_id: str, seed: int) -> Path:
    return runs_dir(args) / f"{impl}_{env_id}_s{seed}.json"


def load_results(args) -> list[dict]:
    """Every finished run with this invocation's settings, of the envs asked for."""
    out = []
    for path in sorted(runs_dir(args).glob("*.json")):
        if path.name.endswith(".partial.json"):
            continue
        res = json.loads(path.read_text())
        if res["env"] in args.envs:
            out.append(res)
    return out


# ----------------------------------------------------------------------------------------------------------
# sb3: the zoo's settings, evaluated at iteration boundaries, saved at every evaluation
# ----------------------------------------------------------------------------------------------------------


def sb3_kwargs(env_id: str) -> dict:
    """``PPO(...)`` keyword arguments of the zoo's entry (the activation named by its torch class)."""
    hp = dict(ZOO[env_id])
    pk = dict(hp.pop("policy_kwargs"))
    if "activation_fn" in pk:
        pk["activation_fn"] = _ACTIVATIONS[pk["activation_fn"]]
    return dict(hp, policy_kwargs=pk)


def sb3_model(env_id: str, seed: int, partial: Path, resumes: int):
    """A fresh PPO in VecNormalize (the zoo's ``normalize: true``), or after ``resumes`` > 0 interruptions the
    one saved at ``partial``, its generators and env seeded anew from ``seed`` and ``resumes``."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    venv = DummyVecEnv([lambda: gym.make(env_id)])
    if resumes:
        venv = VecNormalize.load(str(partial.with_suffix(".pkl")), venv)
        model = PPO.load(str(partial.with_suffix(".zip")), env=venv, device="cpu")
        model.set_random_seed(seed + 1000 * resumes)
        return model
    venv = VecNormalize(venv, norm_obs=True, norm_reward=True, gamma=ZOO[env_id]["gamma"])
    return PPO("MlpPolicy", venv, seed=seed, device="cpu", verbose=0, **sb3_kwargs(env_id))


def _evaluator(env_id: str, seed: int, args, state: dict, partial: Path):
    """A callback that evaluates every ``--eval-every`` steps, after the update (before the next rollout),
    counts training and evaluation seconds apart, and saves model, normalizer and ``state`` for a resume."""
    from stable_baselines3.common.callbacks import BaseCallback

    class Evaluator(BaseCallback):
        mark = 0.0

        def _on_training_start(self) -> None:
            self.mark = time.perf_counter()

        def _on_step(self) -> bool:
            return True

        def _on_rollout_start(self) -> None:
            due = self.num_timesteps > 0 and self.num_timesteps % args.eval_every == 0
            if due and (not state["curve"] or state["curve"][-1][0] != self.num_timesteps):  # not a resume's
                self.point()

        def point(self) -> None:
            t0 = time.perf_counter()
            state["train"] += t0 - self.mark
            vn = self.model.get_vec_normalize_env()
            ret = evaluate(lambda o: self.model.predict(vn.normalize_obs(o), deterministic=True)[0],
                           args.eval_episodes, eval_seed(seed), env_id)
            self.mark = time.perf_counter()
            state["eval"] += self.mark - t0
            state["curve"].append([int(self.num_timesteps), ret])
            print(f"sb3 {env_id} seed={seed} steps={self.num_timesteps} eval={ret:.1f} "
                  f"train={state['train']:.0f}s", flush=True)
            self.model.save(str(partial.with_suffix(".zip")))
            vn.save(str(partial.with_suffix(".pkl")))
            partial.with_suffix(".json").write_text(json.dumps(state))

    return Evaluator()


def run_sb3(env_id: str, seed: int, args) -> dict:
    """One sb3 run, continued from its partial save when there is one (the seconds between that save and
    the interruption are lost and redone, so they are not counted); the curve and the times."""
    partial = runs_dir(args) / f"sb3_{env_id}_s{seed}.partial"
    state = {"curve": [], "train": 0.0, "eval": 0.0, "resumes": 0}
    if all(partial.with_suffix(x).exists() for x in (".json", ".zip", ".pkl")):
        state = json.loads(partial.with_suffix(".json").read_text())
        state["resumes"] += 1
    model = sb3_model(env_id, seed, partial, state["resumes"])
    cb = _evaluator(env_id, seed, args, state, partial)
    done = model.num_timesteps
    if done < args.steps:
        model.learn(total_timesteps=args.steps - done, callback=cb, reset_num_timesteps=done == 0)
    else:  # interrupted between the final evaluation and the result file
        cb.init_callback(model)
        cb.mark = time.perf_counter()
    if not state["curve"] or state["curve"][-1][0] != model.num_timesteps:
        cb.point()  # the last update comes after the last rollout: evaluate its weights
    for suffix in (".zip", ".pkl", ".json"):
        partial.with_suffix(suffix).unlink(missing_ok=True)
    return {"curve": state["curve"], "wall": state["train"] + state["eval"], "train": state["train"],
            "resumes": state["resumes"]}


# ----------------------------------------------------------------------------------------------------------
# ours: climb train in a subprocess, read back from its event files
# ----------------------------------------------------------------------------------------------------------


def climb_command(env_id: str, seed: int, args, run_dir: Path) -> list[str]:
    """``climb train`` of the env's config at this benchmark's settings; ``--resume`` when ``run_dir`` has a
    checkpoint (an earlier invocation was interrupted)."""
    climb = Path(sys.executable).with_name("climb")
    every = args.eval_every // ZOO[env_id]["n_steps"]
    cmd = [str(climb) if climb.exists() else "climb", "train", CONFIGS[env_id],
           "--set", f"train.seed={seed}", "--set", f"train.total_steps={args.steps}",
           "--set", f"logging.eval_every={every}", "--set", f"logging.eval_episodes={args.eval_episodes}",
           "--set", f"logging.run_name={run_dir.name}", "--no-progress"]
    if list(run_dir.glob("checkpoints/ckpt_*.pt")):
        return cmd + ["--resume", str(run_dir)]
    return cmd + ["--logdir", str(run_dir.parent)]


def ours_curves(run_dir: Path) -> dict:
    """The eval-return curve, ``wall`` (spans of the event files), ``train`` (summed iteration seconds)
    and ``resumes`` (one event file per start) of a run folder; a repeated step keeps its last value."""
    scalars = read_scalars(run_dir)
    curve = dict(scalars.get(tags.EVAL_RETURN, []))
    iteration = dict(scalars.get(tags.ITERATION_SEC, []))
    return {"curve": [[int(s), float(v)] for s, v in sorted(curve.items())],
            "wall": 60.0 * wall_minutes(run_dir, None), "train": float(sum(iteration.values())),
            "resumes": max(0, len(list(run_dir.glob("events.out.tfevents.*"))) - 1)}


def run_ours(env_id: str, seed: int, args) -> dict:
    """One run of ours (continued with ``--resume`` after an interruption), its log next to its folder."""
    run_dir = runs_dir(args) / "ours" / f"{env_id}_s{seed}"
    run_dir.parent.mkdir(parents=True, exist_ok=True)
    cmd = climb_command(env_id, seed, args, run_dir)
    if run_dir.exists() and "--resume" not in cmd:  # stopped before its first checkpoint: start it again
        run_dir.rename(run_dir.with_name(f"{run_dir.name}.abandoned-{int(time.time())}"))
    print(" ".join(shlex.quote(c) for c in cmd), flush=True)
    with open(run_dir.parent / f"{run_dir.name}.log", "a") as log:
        rc = subprocess.run(cmd, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT, check=False).returncode
    if rc != 0:
        raise SystemExit(f"ours {env_id} seed {seed}: climb train exited {rc}; see {log.name} (run the "
                         "benchmark again to continue it from its newest checkpoint)")
    return dict(ours_curves(run_dir), run_dir=shown(run_dir))


def run_one(impl: str, env_id: str, seed: int, args, command: str) -> Path:
    """Train, evaluate and store one run (skipped when its result file exists)."""
    path = result_path(args, impl, env_id, seed)
    if path.exists():
        print(f"cached: {path}", flush=True)
        return path
    path.parent.mkdir(parents=True, exist_ok=True)
    started = utc_now()
    res = run_ours(env_id, seed, args) if impl == "ours" else run_sb3(env_id, seed, args)
    res.update(impl=impl, env=env_id, seed=seed, command=command, started=started, finished=utc_now(),
               load=fmt_load(machine()))
    path.write_text(json.dumps(res))
    return path


# ----------------------------------------------------------------------------------------------------------
# the report
# ----------------------------------------------------------------------------------------------------------


def scores(run: dict) -> tuple[float, float, float]:
    """Final evaluation return, mean of the last 3 evaluations, best evaluation."""
    rets = [r for _, r in run["curve"]]
    return rets[-1], float(np.mean(rets[-3:])), max(rets)


def _mean_std(values: list[float]) -> str:
    return f"{np.mean(values):.1f} ± {np.std(values):.1f}"


def run_table(runs: list[dict]) -> list[str]:
    """One row per run and one per side: returns, wall and training seconds, steps per second."""
    lines = ["| side | seed | steps | final eval return | mean of last 3 | best | wall (s) | train (s) "
             "| steps/s (train) |", "|---|---|---|---|---|---|---|---|---|"]
    for impl in IMPLS:
        mine = sorted((r for r in runs if r["impl"] == impl), key=lambda r: r["seed"])
        for r in mine:
            final, last3, best = scores(r)
            steps = r["curve"][-1][0]
            resumed = f" (resumed {r['resumes']}x)" if r.get("resumes") else ""
            lines.append(f"| {impl} | {r['seed']}{resumed} | {steps} | {final:.1f} | {last3:.1f} "
                         f"| {best:.1f} | {r['wall']:.0f} | {r['train']:.0f} "
                         f"| {steps / max(r['train'], 1e-9):.0f} |")
        if mine:
            cols = list(zip(*(scores(r) for r in mine), strict=True))
            lines.append(f"| **{impl}** | {len(mine)} seeds | | **{_mean_std(cols[0])}** "
                         f"| {_mean_std(cols[1])} | {_mean_std(cols[2])} "
                         f"| {np.mean([r['wall'] for r in mine]):.0f} "
                         f"| {np.mean([r['train'] for r in mine]):.0f} | |")
    return lines


def iqm_lines(runs: list[dict]) -> list[str]:
    """rliable's IQM and mean of the final returns with 95% stratified-bootstrap intervals, per side."""
    finals = {impl: [scores(r)[0] for r in runs if r["impl"] == impl] for impl in IMPLS}
    finals = {k: v for k, v in finals.items() if v}
    try:
        rows = rl_stats.interval_table(finals, fmt=".1f")
    except (SystemExit, ValueError, IndexError) as err:  # rliable missing, or too few runs
        return [f"(no interval estimates: {err})"]
    counts = "/".join(str(len(v)) for v in finals.values())
    return [f"Final evaluation return over seeds ({rl_stats.REPS} bootstrap repetitions; with {counts} runs "
            "the intervals are wide):", "", *rows]


def common_steps(runs: list[dict]) -> list[int]:
    """Evaluation steps every run has (both sides evaluate at the same ones)."""
    sets = [{s for s, _ in r["curve"]} for r in runs]
    return sorted(set.intersection(*sets)) if sets else []


def curves_at(runs: list[dict], steps: list[int]) -> dict[str, np.ndarray]:
    """side -> (runs, steps) evaluation returns at ``steps``."""
    out = {}
    for impl in IMPLS:
        rows = [[dict(r["curve"])[s] for s in steps] for r in runs if r["impl"] == impl]
        if rows:
            out[impl] = np.asarray(rows)
    return out


def curve_lines(env_id: str, runs: list[dict], out: Path) -> list[str]:
    """The PNG of the IQM curves with bootstrap bands, and a table of the mean curve (at most ~20 rows)."""
    steps = common_steps(runs)
    if not steps:
        return ["(the runs share no evaluation step: no curve)"]
    curves = curves_at(runs, steps)
    png = out.with_name(f"{out.stem}_{env_id}.png")
    rl_stats.plot_curves(png, steps, curves, f"PPO on {env_id}: ours vs SB3 (rl-zoo hyperparameters)",
                         "deterministic eval return")
    lines = [f"![{env_id} curves]({png.name})", "", "| steps | " + " | ".join(f"{k} (mean)" for k in curves)
             + " |", "|---|" + "---|" * len(curves)]
    stride = max(1, len(steps) // 20)
    for j in sorted(set(range(0, len(steps), stride)) | {len(steps) - 1}):
        lines.append(f"| {steps[j]} | " + " | ".join(f"{c[:, j].mean():.1f}" for c in curves.values()) + " |")
    return lines


def env_section(env_id: str, runs: list[dict], out: Path) -> list[str]:
    zoo = f"rl-zoo's {env_id.replace('-v5', '-v4')} entry {ZOO[env_id]}"
    return [f"## {env_id}", "", f"Ours: `{CONFIGS[env_id]}`; sb3: {zoo}.", "", *run_table(runs), "",
            *iqm_lines(runs), "", *curve_lines(env_id, runs, out), ""]


def report_header(args, runs: list[dict], argv: list[str] | None) -> list[str]:
    lines = header("PPO on MuJoCo: ours (climb train) vs Stable-Baselines3 with rl-baselines3-zoo's "
                   "hyperparameters", __file__, argv, env=("OMP_NUM_THREADS",),
                   packages=("gymnasium", "stable-baselines3"))
    return lines + [
        "Written by `python -m benchmarks.ppo_mujoco` (do not edit by hand); the command above rebuilt this "
        "report, the runs' own commands are below. The machine is shared with other jobs, so wall times are "
        "indicative (the sides ran interleaved under the same load); one torch thread per process.", "",
        "- runs merged into this report (each run's own command, UTC start -> finish, load at its end):",
        *[f"  - {r['impl']} {r['env']} seed {r['seed']}: `{r['command']}` ({r['started']} -> "
          f"{r['finished']}, load {r['load']})" for r in runs],
        f"- settings: {args.steps} env steps per run; deterministic evaluation of {args.eval_episodes} "
        f"episodes every {args.eval_every} steps and after the last update, the same reset seeds on both "
        "sides",
        "- wall (s): the whole run, evaluations included (ours: its event files' spans; sb3: around "
        "`learn`); train (s): sb3 without its evaluations, ours the sum of `perf/iteration_sec` (its "
        "evaluations run in a background thread beside training); steps/s = steps / train",
        "- what differs between the sides: the header of each config (reward normalization has no "
        "counterpart in ours: `normalize_values` standardizes the value targets instead; observation "
        "statistics are updated once per update instead of every step)", "",
    ]


def summarize(args, argv: list[str] | None = None) -> list[str]:
    """The report of the finished runs; ``argv``: the arguments of the command that rebuilt it."""
    runs = load_results(args)
    lines = report_header(args, runs, argv)
    for env_id in args.envs:
        mine = [r for r in runs if r["env"] == env_id]
        lines += env_section(env_id, mine, args.out) if mine else [f"## {env_id}", "", "(no run yet)", ""]
    return lines


# ----------------------------------------------------------------------------------------------------------
# command line
# ----------------------------------------------------------------------------------------------------------


def parse_args(argv: list[str] | None):
    p = parser(__doc__, out="ppo_mujoco.md")
    p.add_argument("--envs", nargs="+", choices=sorted(ZOO), default=sorted(ZOO), metavar="ENV",
                   help=f"Gymnasium ids (default: all of {sorted(ZOO)})")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--steps", type=int, default=1_000_000, help="env steps per run (the zoo's n_timesteps)")
    p.add_argument("--eval-every", type=int, default=25_600,
                   help="env steps between evaluations, a multiple of the 512-step rollout (zoo: 25000)")
    p.add_argument("--eval-episodes", type=int, default=5, help="deterministic episodes per evaluation")
    p.add_argument("--impl", choices=("both", *IMPLS), default="both")
    p.add_argument("--summarize-only", action="store_true", help="only rebuild the report from finished runs")
    args = p.parse_args(argv)
    n_steps = {ZOO[e]["n_steps"] for e in args.envs}
    if args.steps < 1 or args.eval_episodes < 1 or any(args.eval_every % n or args.eval_every < n
                                                        for n in n_steps):
        p.error(f"--steps and --eval-episodes must be >= 1 and --eval-every a multiple of {sorted(n_steps)}")
    for env_id in args.envs:
        wrong = config_mismatches(env_id)
        if wrong:
            p.error(f"{CONFIGS[env_id]} differs from the zoo's numbers: {'; '.join(wrong)}")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    args.out = args.out.resolve()
    torch.set_num_threads(1)
    cmd = command(__file__, argv, env=("OMP_NUM_THREADS",))
    impls = IMPLS if args.impl == "both" else (args.impl,)
    if not args.summarize_only:
        for env_id in args.envs:
            for seed in args.seeds:
                for impl in impls:  # interleaved, so that both sides see the same machine load over time
                    run_one(impl, env_id, seed, args, cmd)
                    write_report(args.out, summarize(args, argv), echo=False)  # partial results survive
    write_report(args.out, summarize(args, argv))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
