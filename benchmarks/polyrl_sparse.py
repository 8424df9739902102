"""Learning benchmark: PolyRL against Gaussian and Ornstein-Uhlenbeck action noise, all on our DDPG, on
sparse-reward MuJoCo locomotion (the claim of Amin et al., ICML 2021, "Locally Persistent Exploration in
Continuous Control Tasks with Sparse Rewards", and of the PolyRL slides, seeds 000).

Sparse tasks (:data:`TASKS`): a v5 env's dynamics and termination, but the reward is 1 at every step at which
the torso's x-displacement from its start exceeds the task's threshold and 0 otherwise
(:class:`SparseXReward`). The paper's own thresholds could not be retrieved here (the search corpus holds
its abstract and figures, not its appendix); ours are stated per task and in the report. Uniformly random
actions rarely get there (a hopper falls within ~25 steps), so the reward is found only by exploring.

Arms (same seeds, same env-step budget, same DDPG settings and uniform warm-up):

- ``gaussian``: Gaussian noise sigma 0.1 (normalized action units), one shared replay buffer;
- ``ou``: Ornstein-Uhlenbeck noise, Lillicrap et al.'s theta 0.15, sigma 0.2, dt 0.01 (SB3's and OpenAI
  baselines' defaults), reset at each episode start, one shared replay buffer;
- ``polyrl``: :class:`algos.polyrl.PolyRLExploration` (chains of persistent actions, radius-of-gyration
  check, hand-over to the policy when the chain leaves the box, decaying restart probability); its
  exploratory transitions go to their own buffer B^e, which trains only the critic (the slides' Alg. 1).

The aggregate follows Agarwal et al. 2021 through ``rliable`` (:mod:`rl_stats`): per run, the *score* is
the sparse evaluation return over the last three evaluations divided by the episode limit (the fraction of
an evaluation episode spent past the threshold, in [0, 1]); reported are its IQM and mean with 95%
stratified-bootstrap intervals, the probability that a PolyRL run beats a run of each other arm, a
performance profile, and the IQM curves with bands (PNGs next to the report). Also reported: the
exploration statistics of the training episodes (fraction that reached the threshold, mean of the maximal
x-displacement). Every run writes its curve to ``benchmarks/results/raw/polyrl_sparse_<task>_<arm>_seed<N>
.json`` at each evaluation, and ``--summarize-only`` rebuilds the report from those files.

    OMP_NUM_THREADS=1 python -m benchmarks.polyrl_sparse --task hopper --steps 50000 \\
        --seeds 0 1 2 3 4 --eval-every 5000
"""

from __future__ import annotations

import functools
import json
import os
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from benchmarks.ddpg_hopper import base_parser, curves_table, run_arms, spec_from_args
from benchmarks.machine import machine
from benchmarks.report import RESULTS, header, utc_now, write_report
from benchmarks.rl_stats import REPS, interval_table, plot_curves, plot_profiles, probability_of_improvement


class SparseXReward(gym.Wrapper):
    """Reward 1 while the x-displacement of the body from its reset position exceeds ``threshold``, else 0.

    ``info`` gains ``x_displacement`` (current), ``max_x_displacement`` (episode maximum) and ``success``
    (threshold reached at least once this episode). The wrapped env's own reward is discarded.
    """

    def __init__(self, env: gym.Env, threshold: float = 0.5, z_index: int = 1):
        super().__init__(env)
        if not threshold > 0:
            raise ValueError(f"threshold must be > 0, got {threshold}")
        self.threshold = float(threshold)
        self.z_index = int(z_index)
        self._x0 = 0.0
        self._max = 0.0

    def _x(self) -> float:
        return float(self.env.unwrapped.data.qpos[0])

    def torso_xz(self) -> tuple[float, float]:
        """The torso's x-displacement from its reset position and its height (z)."""
        qpos = self.env.unwrapped.data.qpos
        return float(qpos[0]) - self._x0, float(qpos[self.z_index])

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


@dataclass(frozen=True)
class SparseTask:
    env_id: str
    threshold: float
    #: index of the torso's height in qpos (planar walkers: rootx, rootz, ...; free joints: x, y, z, ...)
    z_index: int
    #: episode limit of the env (the most a sparse evaluation return can be)
    max_steps: int = 1000


#: the sparse tasks; Hopper's 0.5 m was this benchmark's earlier choice, HalfCheetah's 5 m follows the
#: common SparseHalfCheetah convention (reward only past 5 units), Walker2d's 1 m and Ant's 2 m are ours (Ant:
#: uniformly random actions pass 1 m in 28% of episodes, 2 m in 7%, 3 m in none; 60 episodes, seeds 0-59)
TASKS = {
    "hopper": SparseTask("Hopper-v5", 0.5, 1),
    "halfcheetah": SparseTask("HalfCheetah-v5", 5.0, 1),
    "walker2d": SparseTask("Walker2d-v5", 1.0, 1),
    "ant": SparseTask("Ant-v5", 2.0, 2),
}

#: exploration of each arm, in the shape run_ours takes ({"kind": ..., "<kind>": {field: value}})
ARMS = {
    "gaussian": {"kind": "gaussian", "gaussian": {"sigma": 0.1}},
    "ou": {"kind": "ou", "ou": {"theta": 0.15, "sigma": 0.2, "dt": 0.01}},
    "polyrl": {"kind": "polyrl", "polyrl": {
        "bond_length": 0.2, "persistence_length": 2.0, "sigma": 0.1, "epsilon": 0.9, "on_exit": "policy",
        "start": "policy", "restart_prob": 0.05, "restart_decay": 0.999, "restart_min": 0.01,
    }},
}

#: evaluations averaged into a run's score
SCORE_LAST = 3


def make_sparse(task: str, threshold: float | None = None) -> gym.Env:
    t = TASKS[task]
    return SparseXReward(gym.make(t.env_id), t.threshold if threshold is None else threshold, t.z_index)


def run_score(run: dict, max_steps: int) -> float:
    """Mean sparse evaluation return of the run's last SCORE_LAST evaluations / the episode limit."""
    pts = [pt["return"] for pt in run["curve"][-SCORE_LAST:]]
    return float(np.mean(pts)) / max_steps


def train_success(run: dict) -> float:
    eps = run["train_episode_stats"]
    return float(np.mean([e.get("success", 0.0) for e in eps])) if eps else 0.0


def load_runs(task: str, arms: list[str], seeds: list[int]) -> list[dict]:
    out = []
    for arm in arms:
        for seed in seeds:
            f = RESULTS / "raw" / f"polyrl_sparse_{task}_{arm}_seed{seed}.json"
            if f.exists():
                out.append(json.loads(f.read_text()))
    return out


def _settings(args, task: SparseTask, threshold: float) -> list[str]:
    return [
        f"- task `{args.task}`: {task.env_id} dynamics and termination, reward 1 per step while the torso's "
        f"x-displacement from its start exceeds {threshold} m, else 0 (episode limit {task.max_steps})",
        f"- DDPG (every arm): net {tuple(args.net)} relu, batch {args.batch_size}, UTD {args.utd}, "
        f"learning_starts = uniform warm-up {args.learning_starts}, update every {args.chunk} env steps, "
        "gamma 0.99, tau 0.005, Adam 1e-3",
        "- arms: " + "; ".join(
            f"{a}: " + ", ".join(f"{k}={v}" for k, v in ARMS[a][ARMS[a]["kind"]].items()) for a in args.arms)
        + ("; polyrl's exploratory transitions in their own buffer B^e (critic only), exploration batch "
           "fraction 0.5" if "polyrl" in args.arms else ""),
        f"- budget per run: {args.steps} env steps or {args.time_limit:.0f} s; seeds {args.seeds}; "
        f"evaluation every {args.eval_every} steps, {args.eval_episodes} deterministic episodes",
    ]


def report_name(args) -> str:
    """The report's name in benchmarks/results/ (and its pictures')."""
    return f"polyrl_sparse_{args.task}" if args.task != "hopper" else "polyrl_sparse"


def aggregate_lines(results: list[dict], arms: list[str], by: dict[str, list[dict]], task: SparseTask,
                    name: str) -> list[str]:
    """rliable's intervals of the run scores and of the training episodes' successes, the probability of
    improvement of PolyRL, and the pictures (``benchmarks/results/<name>.png``, ``<name>_profile.png``)."""
    scores = {a: [run_score(r, task.max_steps) for r in by[a]] for a in arms}
    lines = [
        f"## Aggregate over seeds (rliable; {REPS} bootstrap repetitions)",
        "",
        f"Score of a run: sparse evaluation return over its last {SCORE_LAST} evaluations / {task.max_steps} "
        "(the fraction of a deterministic evaluation episode spent past the threshold).",
        "",
        *interval_table(scores),
        "",
    ]
    if "polyrl" in arms:
        for other in [a for a in arms if a != "polyrl"]:
            p, lo, hi = probability_of_improvement(scores["polyrl"], scores[other])
            lines.append(f"- P(a polyrl run scores higher than a {other} run) = {p:.2f} [95% CI {lo:.2f}, "
                         f"{hi:.2f}] (0.5: no difference)")
    tsucc = {a: [train_success(r) for r in by[a]] for a in arms}
    lines += [
        "",
        "Training episodes that reached the threshold (exploration plus the learning policy), fraction per "
        "run:",
        "",
        *interval_table(tsucc),
        "",
    ]
    steps = sorted(set.intersection(*[{pt["step"] for pt in r["curve"]} for r in results])) if results else []
    if steps and arms:
        mats = {a: np.array([[next(pt["return"] for pt in r["curve"] if pt["step"] == s) / task.max_steps
                              for s in steps] for r in by[a]]) for a in arms}
        curves_png = plot_curves(RESULTS / f"{name}.png", steps, mats,
                                 f"sparse {task.env_id}: DDPG, IQM over seeds, 95% bootstrap band",
                                 "eval sparse return / episode limit")
        steps_png = plot_profiles(RESULTS / f"{name}_profile.png", scores, np.linspace(0, 1, 41),
                                  f"sparse {task.env_id}: performance profile of the run scores",
                                  "score (tau)")
        lines += [f"![curves]({curves_png.name})", "", f"![profile]({steps_png.name})", ""]
    return lines


def report(results: list[dict], args, before: dict, started: str) -> list[str]:
    task = TASKS[args.task]
    threshold = task.threshold if args.threshold is None else args.threshold
    arms = [a for a in args.arms if any(r["arm"] == a for r in results)]
    by = {a: [r for r in results if r["arm"] == a] for a in arms}
    lines = header(f"PolyRL vs Gaussian and OU noise on DDPG, sparse {task.env_id.split('-')[0]}", __file__,
                   env=("OMP_NUM_THREADS",), packages=("gymnasium", "rliable"), before=before,
                   after=machine(), started=started)
    lines += [
        "Written by `python -m benchmarks.polyrl_sparse` (do not edit by hand)"
        + (", rebuilt from the raw runs" if args.summarize_only else "")
        + ". Shared machine: the runs went side by side, one torch thread each, next to other benchmarks.",
        "",
        *_settings(args, task, threshold),
        "",
    ]
    complete = all(r["stopped"] == "steps" for r in results) and results
    if not complete:
        lines += ["**Not every run reached its budget** (see the `stopped by` column); the aggregate uses "
                  "the evaluations each run has.", ""]
    lines += aggregate_lines(results, arms, by, task, report_name(args))
    lines += [
        "## Evaluation: sparse return (mean ± std over seeds)",
        "",
        *curves_table(results, arms, "return"),
        "",
        "## Evaluation: success rate (threshold reached in an evaluation episode)",
        "",
        *curves_table(results, arms, "success", ".2f"),
        "",
        "## Every run: training episodes (exploration statistics) and speed",
        "",
        "| arm | seed | env steps | stopped by | episodes | reached threshold | mean max x-disp | "
        "mean length | env steps/s | score |",
        "|---|---:|---:|---|---:|---:|---:|---:|---:|---:|",
    ]
    for r in results:
        eps = r["train_episode_stats"]
        mx = np.mean([e.get("max_x_displacement", 0.0) for e in eps]) if eps else float("nan")
        ln = np.mean([e["length"] for e in eps]) if eps else float("nan")
        lines.append(
            f"| {r['arm']} | {r['seed']} | {r['steps']} | {r['stopped']} | {len(eps)} | "
            f"{train_success(r):.4f} | {mx:.3f} | {ln:.1f} | {r['steps_per_s']:.1f} | "
            f"{run_score(r, task.max_steps):.3f} |"
        )
    lines += [
        "",
        "Reading guide: a score of 0 means the deterministic policy never got past the threshold in its "
        "last evaluations. MuJoCo benchmarks usually run 1M steps; this budget is far shorter, so the "
        "comparison is of early learning. An interval that includes the other arm's point, or a probability "
        "of improvement whose interval includes 0.5, is no difference at this budget.",
    ]
    return lines


def main() -> None:
    p = base_parser(__doc__)
    p.add_argument("--task", choices=sorted(TASKS), default="hopper")
    p.add_argument("--threshold", type=float, default=None,
                   help="x-displacement for reward 1 (default: the task's)")
    p.add_argument("--arms", nargs="+", choices=sorted(ARMS), default=["gaussian", "ou", "polyrl"])
    p.add_argument("--procs", type=int, default=None, help="runs at a time (default: all at once)")
    p.add_argument("--summarize-only", action="store_true", help="rebuild the report from the raw JSON files")
    args = p.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    before = machine()
    started = utc_now()
    if args.summarize_only:
        results = load_runs(args.task, args.arms, args.seeds)
    else:
        make_env = functools.partial(make_sparse, args.task, args.threshold)
        specs = []
        for seed in args.seeds:
            for arm in args.arms:
                s = spec_from_args(args, f"polyrl_sparse_{args.task}", arm, "ours", seed, make_env, ARMS[arm])
                if arm == "polyrl":
                    s["exploration_buffer"] = "separate"
                specs.append(s)
        results = run_arms(specs, args.procs)
    out = RESULTS / f"{report_name(args)}.md"
    print(write_report(out, report(results, args, before, started), echo=False))


if __name__ == "__main__":
    main()
