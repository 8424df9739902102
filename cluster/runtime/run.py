"""One training run: the object that ties its parts together for the loops.

:class:`Run` starts the learner and the worker pool from a :class:`~cluster.runtime.prepare.RunSetup`
through a backend (``cluster.runtime.startup``: start-up order, placement, ``workers.json``), restores a
resumed run's state, and offers the loops (``cluster.runtime.loops``) what they share: the learner's results
(a dead learner becomes :class:`~cluster.errors.LearnerDiedError`), the counters
(``cluster.runtime.counters``), the curriculum and its per-level statistics, the run logger
(``cluster.runtime.run_logger``: TensorBoard, the progress bar), evaluations and videos in a background
thread (``cluster.runtime.background``) and the checkpoints (when: ``CheckpointSchedule`` of
``cluster.outputs.checkpoint``; what: :meth:`Run.checkpoint`).

Files in ``run_dir``: TensorBoard event files, ``checkpoints/``, ``videos/`` and ``workers.json``.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any

import numpy as np

from cluster.config.loader import config_to_dict
from cluster.errors import LearnerDiedError, WorkersLostError
from cluster.outputs.checkpoint import CheckpointSchedule
from cluster.runtime.background import BackgroundJobs
from cluster.runtime.counters import Counters
from cluster.runtime.evaluate import evaluate_levels, record_policy_video
from cluster.runtime.factory import make_run_curriculum
from cluster.runtime.prepare import RunSetup
from cluster.runtime.run_logger import RunLogger
from cluster.runtime.startup import start_actors, stop_actors
from curricula.stats import LevelStats

__all__ = ["Run"]

log = logging.getLogger(__name__)


class Run:
    """The actors of a run and the state the loops share (see the module docstring).

    Args:
        setup: from :func:`prepare`.
        backend: ``cluster.runtime.backend.RayBackend`` or ``InlineBackend``.
        progress: show a tqdm progress bar (steps, steps/s, mean return, level).
    """

    def __init__(self, setup: RunSetup, backend: Any, progress: bool = True) -> None:
        self.setup, self.backend = setup, backend
        self.cfg, self.run_dir = setup.cfg, setup.run_dir
        self.config_dict = config_to_dict(self.cfg)
        self.counters = Counters.from_dict(setup.counters)
        self._restarts_at_start = self.counters.worker_restarts
        #: the run's newest checkpoint (named when the learner dies) and the iteration of the last one written
        self.last_checkpoint, self.saved_iteration = setup.last_checkpoint, -1
        self.curriculum = make_run_curriculum(self.cfg)
        ladder = () if self.curriculum.value_bin else self.curriculum.all_levels()
        self.level_stats = LevelStats(self.cfg.curriculum.value_key, bin_width=self.curriculum.value_bin,
                                      levels=ladder)
        actors = start_actors(setup, backend, self.learner_get)
        self.learner, self.learner_info, self.pool, self.frozen = actors
        try:
            if setup.resume_state is not None:
                self._restore(setup.resume_state)
            self.pool.set_levels(self.curriculum.levels())
        except BaseException:
            stop_actors(backend, self.learner, self.pool)  # do not leave actors behind on a shared cluster
            raise
        self.logger = RunLogger(self.cfg, self.run_dir, self.counters.total_steps,
                                resumed=setup.resume_state is not None, progress=progress)
        ckpt = self.cfg.checkpoint
        # checkpoint.every_minutes counts from here: the actors are up
        self.checkpoints = CheckpointSchedule(self.run_dir, ckpt.every, ckpt.every_minutes, ckpt.keep)
        self.background = BackgroundJobs()
        self._t_start = time.perf_counter()
        self._wall0 = self.counters.wall_time

    def _restore(self, state: dict) -> None:
        """A resumed run's learner, frozen names, curriculum, per-level statistics and worker states."""
        self.learner_get(self.learner.load_state_dict.remote(state["learner"]))
        self.frozen = self.learner_get(self.learner.frozen_parameters.remote())
        try:
            self.curriculum.load_state_dict(state["curriculum"])
        except (KeyError, ValueError) as err:  # another curriculum or env count than the checkpoint's
            log.warning("the checkpoint's curriculum state does not fit this run (%s); the curriculum starts "
                        "from its first levels", err)
        if state.get("curriculum_stats"):
            self.level_stats.load_state_dict(state["curriculum_stats"])
        if state.get("workers"):
            self.pool.load_states(state["workers"])

    # -- the learner -------------------------------------------------------------------------------
    def learner_get(self, ref, timeout: float | None = None):
        """``get`` on a learner result; a dead learner becomes :class:`LearnerDiedError`, a batch lost
        with its node before the learner had it :class:`WorkersLostError` (the driver then checkpoints)."""
        try:
            return self.backend.get(ref, timeout=timeout)
        except self.backend.actor_errors as err:
            where = str(self.last_checkpoint) if self.last_checkpoint else "none (none was written yet)"
            raise LearnerDiedError(
                f"the learner actor died ({type(err).__name__}); training stopped at env step "
                f"{self.counters.total_steps}. Last checkpoint: {where}. Resume with: climb train CONFIG "
                f"--resume {self.run_dir}"
            ) from None
        except self.backend.exceptions.ObjectLostError as err:
            # only when a node died between a batch's arrival and its copy to the learner (keep_batch)
            raise WorkersLostError(
                f"a rollout batch was lost with its node before the learner received it "
                f"({type(err).__name__}); training stopped at env step {self.counters.total_steps} with a "
                f"checkpoint. Resume with: climb train CONFIG --resume {self.run_dir}"
            ) from None

    def weights(self):
        """``(version_ref, weights_ref)`` of the learner's current policy weights (one stored object)."""
        return self.learner.get_weights.options(num_returns=2).remote()

    def current_weights(self) -> dict:
        """The learner's current policy weights, fetched here (for evaluation and videos in the driver)."""
        return self.learner_get(self.weights()[1])

    # -- per-iteration bookkeeping ---------------------------------------------------------------
    def log_deferred(self, ref, step: int | None) -> tuple[float, float]:
        """Log the metrics of the learner's deferred work (``finish_update``) at ``step``; its
        ``(seconds, CPU seconds)``."""
        return self.logger.deferred(self.learner_get(ref), step)

    def account(self, metas: list[dict]) -> list[dict]:
        """Count the accepted samples' steps, episodes and unstable resets, and the workers' restarts;
        returns their episodes."""
        episodes = self.counters.count(metas)
        self.counters.worker_restarts = self._restarts_at_start + self.pool.restarts
        return episodes

    def curriculum_step(self, episodes: list[dict]) -> None:
        """Feed the finished episodes to the curriculum and the per-level statistics; send the levels."""
        self.curriculum.update(episodes, self.counters.total_steps)
        self.level_stats.record(episodes, self.counters.total_steps)
        self.pool.set_levels(self.curriculum.levels())

    def log_iteration(self, episodes: list[dict], metrics: dict[str, float], update_time: float,
                      iteration_time: float, steps: int, alive: int, metas: list[dict] = (),
                      timings: dict[str, float] | None = None, learner_cpu: float = float("nan")) -> None:
        """Write the iteration's scalars and move the progress bar (:meth:`RunLogger.iteration`)."""
        self.logger.iteration(self.counters, self.curriculum, self.level_stats, episodes, metrics,
                              update_time, iteration_time, steps, alive, metas, timings, learner_cpu)

    def show_progress(self, pending_steps: int) -> None:
        """Move the bar as batches arrive: the steps counted so far plus ``pending_steps``."""
        self.logger.show_progress(self.counters.total_steps + pending_steps)

    def after_iteration(self) -> None:
        """What every iteration ends with: a video, an evaluation, a checkpoint when they are due; the
        driver's seconds in each (and in the iteration's logging) as ``perf/`` scalars.

        Every ``logging.video_every`` iterations a deterministic rollout of the current weights is recorded,
        every ``logging.eval_every`` iterations a deterministic evaluation of them starts. Both run in the
        background thread (the driver itself mostly waits on its actors; rendering, software EGL, takes
        about 0.1-0.2 s per frame), so training goes on; each is written at the env step where it started,
        once it has finished, and every iteration writes what the thread has finished since.
        """
        t0 = time.perf_counter()
        c, every = self.counters, self.cfg.logging
        if _due(every.video_every, c.iteration):
            self.background.start("video", c.total_steps, record_policy_video, self.cfg,
                                  self.current_weights(), steps=every.video_steps, seed=self.cfg.train.seed,
                                  level=self.curriculum.level_for(0))
        self.poll_background()
        if _due(every.eval_every, c.iteration):
            self._start_evaluation()
        t1 = time.perf_counter()
        saved = self.checkpoint() if self.checkpoints.due(c.iteration) else None
        t2 = time.perf_counter()
        self.logger.driver_times(c.total_steps, eval_start=t1 - t0,
                                 checkpoint=t2 - t1 if saved is not None else 0.0)

    def _start_evaluation(self) -> None:
        """A deterministic evaluation of the current weights in the background thread, at this env step."""
        self.background.start("evaluation", self.counters.total_steps, evaluate_levels, self.cfg,
                              self.current_weights(), self.cfg.logging.eval_episodes,
                              self.curriculum.eval_levels())

    def final_eval(self) -> None:
        """An evaluation of the final weights, unless the last periodic one was of them
        (``logging.eval_every`` 0: none): what the run's last lines say it climbed."""
        if self.cfg.logging.eval_every and self.counters.iteration % self.cfg.logging.eval_every:
            self._start_evaluation()

    def poll_background(self, wait: bool = False) -> None:
        """Write the finished evaluations and videos, oldest first (``wait``: wait for all of them)."""
        for job in self.background.finished(wait):
            self.logger.background_job(*job)

    def checkpoint(self) -> Path:
        """Write a checkpoint of the run as it stands: config, counters, learner, curriculum and its
        per-level statistics, the workers' states."""
        self.counters.wall_time = self._wall0 + (time.perf_counter() - self._t_start)
        learner_state = self.learner_get(
            self.learner.state_dict.remote(include_replay=self.cfg.checkpoint.save_replay_buffer)
        )
        state = {
            "config": self.config_dict,
            "counters": self.counters.to_dict(),
            "learner": learner_state,
            "curriculum": self.curriculum.state_dict(),
            "curriculum_stats": self.level_stats.state_dict(),
            "workers": self.pool.get_states(),
        }
        self.last_checkpoint = self.checkpoints.save(self.counters.iteration, state)
        self.saved_iteration = self.counters.iteration
        self.logger.flush()
        return self.last_checkpoint

    # -- the end -----------------------------------------------------------------------------------
    def progress_metrics(self) -> dict[str, float]:
        """Where the run stands, in plain names (what a sweep trial reports to Ray Tune after every
        iteration; NaN where nothing is known yet): ``env_steps``, ``iteration``, ``episode_return`` (mean
        of the last 100 training episodes), ``level_mean`` (the curriculum's, over the envs),
        ``eval_return`` and ``eval_max_level_climbed`` (of the last finished evaluation)."""
        return self.logger.progress_metrics(self.counters, float(np.mean(self.curriculum.values())))

    def summary(self, interrupted: bool) -> dict:
        c = self.counters
        c.wall_time = self._wall0 + (time.perf_counter() - self._t_start)
        transfer = self.setup.transfer
        return {
            "run_dir": str(self.run_dir),
            "algo": self.cfg.algo.name,
            "total_steps": c.total_steps,
            "iterations": c.iteration,
            "episodes": c.episodes,
            "updates": c.updates,
            "worker_restarts": c.worker_restarts,
            "unstable_resets": c.unstable_resets,
            "resumes": c.resumes,
            "wall_time": c.wall_time,
            **self.logger.summary(),  # mean_return, episode_means, last_eval, eval_climbed
            "last_checkpoint": str(self.last_checkpoint) if self.last_checkpoint else None,
            "learner_device": self.learner_info["device"],
            "transfer_from": str(transfer.path) if transfer is not None else None,
            "frozen_parameters": list(self.frozen),
            "interrupted": interrupted,
        }

    def close(self) -> None:
        self.background.close()
        self.logger.close()
        stop_actors(self.backend, self.learner, self.pool)


def _due(every: int, iteration: int) -> bool:
    """Whether an every-``every``-iterations job is due after ``iteration`` (``every`` 0: never)."""
    return bool(every) and iteration % every == 0
