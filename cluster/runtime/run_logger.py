"""The logging side of a run: TensorBoard, the progress bar, and what the run's last lines say.

:class:`RunLogger` is handed what there is to show, as data: the counters, an iteration's episodes, the
learner's metrics and the loop's timings, the curriculum and its per-level statistics, the evaluations and
videos the background thread has finished. It writes the scalars of every iteration (tags of
:mod:`cluster.outputs.tags`, the ``perf/`` readings of :class:`~cluster.runtime.perf.PerfRecorder`), the
config at every start and the hparams row, moves the tqdm bar, and keeps what a sweep trial reports and the
summary repeats (the mean return of the last 100 episodes, the last episode means and evaluation). It starts
and reaches no actor: a test drives it with plain dicts.
"""

from __future__ import annotations

import collections
import contextlib
import time
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from cluster.config.loader import config_differences, config_to_dict
from cluster.config.sections import ExperimentConfig
from cluster.outputs import tags
from cluster.outputs.tb import TBLogger
from cluster.runtime.counters import Counters
from cluster.runtime.evaluate import climbed_levels, eval_scalars
from cluster.runtime.perf import PerfRecorder
from curricula.base import Curriculum
from curricula.stats import LevelStats

__all__ = ["RunLogger", "curriculum_scalars"]


def curriculum_scalars(curriculum: Curriculum, level_stats: LevelStats) -> dict[str, float]:
    """The ``curriculum/`` scalars of an iteration: the envs' levels (mean, min, max), the highest level
    passed, the success rate at each level and the curriculum's own metrics."""
    values = curriculum.values()
    out = {tags.CURRICULUM_LEVEL_MEAN: float(np.mean(values)), tags.CURRICULUM_LEVEL_MIN: min(values),
           tags.CURRICULUM_LEVEL_MAX: max(values), tags.CURRICULUM_HIGHEST_PASSED: level_stats.highest_passed}
    rates = level_stats.success_rates()
    out.update({tags.curriculum_success_tag(v): rate for v, rate in rates.items()})
    out.update({tags.curriculum_metric_tag(k): v for k, v in curriculum.metrics().items()})
    return out


class RunLogger:
    """TensorBoard and the progress bar of one start of a run (see the module docstring).

    Args:
        cfg: the run's config (written to the Text tab; the bar's total; the curriculum's ``value_key``).
        run_dir: where the event files go.
        step: the env step the run starts from.
        resumed: a resumed run: TensorBoard drops the events after ``step`` that a crashed run wrote.
        progress: show a tqdm progress bar (steps, steps/s, mean return, level).
    """

    def __init__(self, cfg: ExperimentConfig, run_dir: Path, step: int, resumed: bool,
                 progress: bool = True) -> None:
        # purge_step hides events with step >= purge_step: those a crashed run wrote after the checkpoint
        # (the checkpoint's own step was logged before it was written, so it stays).
        self.tb = TBLogger(run_dir, purge_step=step + 1 if resumed else None)
        # the config at every start, at the step it starts from: a resume's new settings show in the Text tab
        self.tb.config(config_to_dict(cfg), step)
        self.tb.hparams(config_differences(cfg), tags.HPARAMS_METRICS)
        total = cfg.train.total_steps
        self.pbar = tqdm(total=total, initial=min(step, total), unit="step", dynamic_ncols=True,
                         smoothing=0.1) if progress else None
        self.value_key = cfg.curriculum.value_key
        self.eval_every = cfg.logging.eval_every
        self.perf = PerfRecorder()
        self.recent_returns: collections.deque = collections.deque(maxlen=100)
        self.last_episode_means: dict[str, float] = {}
        self.last_eval: dict[str, float] = {}
        self.last_eval_max_level = float("nan")
        #: (env step, names of the levels where the last evaluation reached the top in >= half the episodes)
        self.last_climbed: tuple[int, list[str]] | None = None
        #: seconds the last :meth:`iteration` took (logged with the driver's other times)
        self.logging_sec = 0.0

    def deferred(self, finished: dict, step: int | None) -> tuple[float, float]:
        """Log the metrics of the learner's deferred work (``finish_update``'s result) at ``step``; its
        ``(seconds, CPU seconds)``."""
        seconds = finished.pop(tags.UPDATE_TIME, 0.0)
        cpu = finished.pop(tags.UPDATE_CPU, 0.0)
        if finished and step is not None:
            self.tb.metrics(finished, step)
        return seconds, cpu

    def iteration(self, counters: Counters, curriculum: Curriculum, level_stats: LevelStats,
                  episodes: list[dict], metrics: dict[str, float], update_time: float, iteration_time: float,
                  steps: int, alive: int, metas: list[dict] = (), timings: dict[str, float] | None = None,
                  learner_cpu: float = float("nan")) -> None:
        """Write an iteration's scalars at ``counters.total_steps``: episodes, curriculum, speed (``timings``:
        the loop's split of the iteration, ``perf/`` tags), the learner's ``metrics``; move the bar."""
        t_log = time.perf_counter()
        learner_rss = metrics.pop(tags.LEARNER_RSS, None)
        step = counters.total_steps
        means = self.tb.episodes(episodes, step)
        if means:
            self.last_episode_means = means
        self.recent_returns.extend(float(ep["return"]) for ep in episodes if "return" in ep)
        sps = steps / iteration_time if iteration_time > 0 else float("nan")
        levels = curriculum_scalars(curriculum, level_stats)
        for value, passed_at in level_stats.newly_passed():
            self.tb.scalar(tags.curriculum_first_passed_tag(value), passed_at, passed_at)
        self.tb.scalars({
            **levels,
            tags.EPISODES: counters.episodes,
            tags.ENV_STEPS_PER_SEC: sps,
            tags.LEARNER_UPDATE_SEC: update_time,
            tags.ITERATION_SEC: iteration_time,
            tags.WORKERS_ALIVE: alive,
            tags.WORKERS_RESTARTS: counters.worker_restarts,
            tags.ENV_UNSTABLE_RESETS: counters.unstable_resets,
            **self.perf.iteration(list(metas), learner_rss, learner_cpu, timings),
        }, step)
        self.tb.metrics(metrics, step)
        if self.pbar is not None:
            self.pbar.n = min(step, self.pbar.total)
            self.pbar.set_postfix({"steps/s": f"{sps:.0f}", "return": f"{self._mean_return():.1f}",
                                   "level": f"{levels[tags.CURRICULUM_LEVEL_MEAN]:.3g}"}, refresh=True)
        self.logging_sec = time.perf_counter() - t_log

    def driver_times(self, step: int, eval_start: float, checkpoint: float) -> None:
        """The driver's seconds after an iteration (starting its evaluation and video, writing its
        checkpoint) and in its logging, as ``perf/`` scalars at ``step``."""
        self.tb.scalars({tags.LOGGING_SEC: self.logging_sec, tags.EVAL_START_SEC: eval_start,
                         tags.CHECKPOINT_SEC: checkpoint}, step)

    def background_job(self, kind: str, step: int, result: Any, wall: float, cpu: float) -> None:
        """Write a finished job of the background thread at the env step it started: a video (``kind``
        ``"video"``: its mp4 and frame) or an evaluation (``eval/`` scalars, its seconds and CPU share)."""
        share = self.perf.cpu.add_evaluation(cpu)
        if kind == "video":
            if result is not None:
                self.tb.video(result, step)
            return
        scalars = eval_scalars(result, self.value_key)
        self.tb.scalars({**scalars, tags.EVAL_SEC: wall, tags.EVAL_CPU_SEC: cpu, tags.EVAL_CPU_SHARE: share},
                        step)
        self.last_eval = dict(result["mean"], step=step)
        self.last_eval_max_level = scalars.get(tags.EVAL_MAX_LEVEL_CLIMBED, float("nan"))
        self.last_climbed = (step, climbed_levels(result, self.value_key))

    def show_progress(self, steps: int) -> None:
        """Move the bar to ``steps`` as batches arrive (a TRPO iteration of the default config takes many
        seconds)."""
        if self.pbar is not None:
            self.pbar.n = min(steps, self.pbar.total)
            self.pbar.refresh()

    def end_progress(self) -> None:
        """Close the progress bar (its line ends), so that a message printed next stands on its own line."""
        if self.pbar is not None:
            self.pbar.close()
            self.pbar = None

    def _mean_return(self) -> float:
        return float(np.mean(self.recent_returns)) if self.recent_returns else float("nan")

    def progress_metrics(self, counters: Counters, level_mean: float) -> dict[str, float]:
        """Where the run stands, in plain names (see ``cluster.runtime.run.Run.progress_metrics``)."""
        return {"env_steps": int(counters.total_steps), "iteration": int(counters.iteration),
                "episode_return": self._mean_return(), "level_mean": float(level_mean),
                "eval_return": float(self.last_eval.get("return", float("nan"))),
                "eval_max_level_climbed": float(self.last_eval_max_level)}

    def summary(self) -> dict:
        """The run summary's entries about episodes and evaluations."""
        return {"mean_return": self.last_episode_means.get(tags.EPISODIC_RETURN, float("nan")),
                "episode_means": dict(self.last_episode_means), "last_eval": dict(self.last_eval),
                "eval_climbed": _climbed_text(self.last_climbed, self.eval_every)}

    def flush(self) -> None:
        self.tb.flush()

    def close(self) -> None:
        self.end_progress()
        with contextlib.suppress(Exception):
            self.tb.close()


def _climbed_text(climbed: tuple[int, list[str]] | None, eval_every: int) -> str:
    """``"0, 10, 20 (evaluation at env step N: the top in >= half the episodes)"``, or why there is
    none: evaluation off, or the run stopped before its first one."""
    if climbed is None:
        if eval_every == 0:
            return "no evaluation (logging.eval_every 0)"
        return f"no evaluation yet (logging.eval_every {eval_every})"
    step, names = climbed
    levels = ", ".join(names) or "no level"
    return f"{levels} (evaluation at env step {step}: the top in >= half of its episodes)"
