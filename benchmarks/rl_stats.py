"""Aggregate statistics over seeds the way the field now reports them (Agarwal et al., NeurIPS 2021,
"Deep Reinforcement Learning at the Edge of the Statistical Precipice"), through their ``rliable``
package: interquartile mean (IQM) and mean with stratified-bootstrap confidence intervals, probability of
improvement, performance profiles, and curves with confidence bands, for the learning benchmarks' reports
(``from benchmarks.rl_stats import ...``).

``rliable`` is a benchmark dependency, not a runtime one: ``pip install -e '.[bench]'``.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

# arch (rliable's bootstrap) warns that RandomState is deprecated on every call; rliable passes one
warnings.filterwarnings("ignore", message="random_state is deprecated", category=FutureWarning)

#: bootstrap repetitions of the interval estimates (rliable's default is 50,000; 5,000 keeps a report to
#: seconds on two cores; the reports say the number they used)
REPS = 5_000


def _rliable():
    try:
        from rliable import library as rly
        from rliable import metrics
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise SystemExit("this report needs rliable: pip install -e '.[bench]'") from exc
    return rly, metrics


def _matrix(scores: Mapping[str, Sequence[float] | np.ndarray]) -> dict[str, np.ndarray]:
    """arm -> (runs, tasks) float array; a 1-D list of run scores is one task."""
    out = {}
    for arm, s in scores.items():
        a = np.asarray(s, dtype=np.float64)
        out[arm] = a[:, None] if a.ndim == 1 else a
    return out


def interval_estimates(scores: Mapping[str, Sequence[float] | np.ndarray], reps: int = REPS,
                       seed: int = 0) -> dict[str, dict[str, tuple[float, float, float]]]:
    """arm -> {"iqm": (point, low, high), "mean": (...)} with 95% stratified-bootstrap CIs.

    ``scores[arm]`` is an array of run scores (runs,) or (runs, tasks); runs of a task are resampled within
    the task (the stratified bootstrap)."""
    rly, metrics = _rliable()
    mats = _matrix(scores)

    def agg(x):
        return np.array([metrics.aggregate_iqm(x), metrics.aggregate_mean(x)])

    point, interval = rly.get_interval_estimates(mats, agg, reps=reps,
                                                 random_state=np.random.RandomState(seed))
    out = {}
    for arm in mats:
        out[arm] = {name: (float(point[arm][i]), float(interval[arm][0, i]), float(interval[arm][1, i]))
                    for i, name in enumerate(("iqm", "mean"))}
    return out


def probability_of_improvement(x: Sequence[float] | np.ndarray, y: Sequence[float] | np.ndarray,
                               reps: int = 2_000, seed: int = 0) -> tuple[float, float, float]:
    """P(X > Y) (ties count one half) of a run of arm X against a run of arm Y, with a 95% bootstrap CI."""
    rly, metrics = _rliable()
    pair = {"x,y": (_matrix({"x": x})["x"], _matrix({"y": y})["y"])}
    point, interval = rly.get_interval_estimates(
        pair, metrics.probability_of_improvement, reps=reps, random_state=np.random.RandomState(seed))
    lo, hi = np.ravel(interval["x,y"])[:2]
    return float(np.ravel(point["x,y"])[0]), float(lo), float(hi)


def interval_table(scores: Mapping[str, Sequence[float] | np.ndarray], fmt: str = ".3f",
                   reps: int = REPS) -> list[str]:
    """Markdown rows: arm, runs, IQM [95% CI], mean [95% CI] (the median of one task's runs is not an
    aggregate rliable computes: its median is over tasks)."""
    est = interval_estimates(scores, reps=reps)
    lines = ["| arm | runs | IQM [95% CI] | mean [95% CI] |", "|---|---:|---|---|"]
    for arm, e in est.items():
        cells = [f"{p:{fmt}} [{lo:{fmt}}, {hi:{fmt}}]" for p, lo, hi in (e["iqm"], e["mean"])]
        lines.append(f"| {arm} | {len(np.asarray(scores[arm]))} | " + " | ".join(cells) + " |")
    return lines


def curve_bands(curves: Mapping[str, np.ndarray], reps: int = 1_000) -> dict[str, np.ndarray]:
    """arm -> (steps, 3) array of IQM, low, high per evaluation step; ``curves[arm]`` is (runs, steps)."""
    rly, metrics = _rliable()
    out = {}
    for arm, c in curves.items():
        c = np.asarray(c, dtype=np.float64)
        rows = []
        for j in range(c.shape[1]):
            col = {arm: c[:, j:j + 1]}
            point, interval = rly.get_interval_estimates(
                col, lambda x: np.array([metrics.aggregate_iqm(x)]), reps=reps,
                random_state=np.random.RandomState(j))
            rows.append((point[arm][0], interval[arm][0, 0], interval[arm][1, 0]))
        out[arm] = np.array(rows)
    return out


def plot_curves(path: Path, steps: Sequence[int], curves: Mapping[str, np.ndarray], title: str,
                ylabel: str, reps: int = 1_000) -> Path:
    """PNG of the IQM over runs per evaluation step with its 95% bootstrap band, one line per arm."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    bands = curve_bands(curves, reps=reps)
    fig, ax = plt.subplots(figsize=(7, 4))
    for arm, b in bands.items():
        ax.plot(steps, b[:, 0], label=f"{arm} (IQM, {np.asarray(curves[arm]).shape[0]} runs)")
        ax.fill_between(steps, b[:, 1], b[:, 2], alpha=0.2)
    ax.set_xlabel("env steps")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_profiles(path: Path, scores: Mapping[str, Sequence[float] | np.ndarray], taus: Sequence[float],
                  title: str, xlabel: str, reps: int = 1_000) -> Path:
    """PNG of the performance profiles (fraction of runs whose score exceeds tau) with 95% bootstrap bands."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from rliable import plot_utils

    rly, _ = _rliable()
    mats = _matrix(scores)
    taus = np.asarray(taus, dtype=np.float64)
    profiles, cis = rly.create_performance_profile(mats, taus, reps=reps)
    fig, ax = plt.subplots(figsize=(7, 4))
    plot_utils.plot_performance_profiles(profiles, taus, performance_profile_cis=cis, ax=ax, xlabel=xlabel,
                                         colors=dict(zip(mats, ("C0", "C1", "C2", "C3", "C4"), strict=False)))
    ax.set_title(title)
    ax.legend(list(mats), loc="upper right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
