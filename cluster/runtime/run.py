"""One training run: the actors and the state the loops share.

:class:`Run` starts the learner and the worker pool from a :class:`~cluster.runtime.prepare.RunSetup`
through a backend (``cluster.runtime.backend``), restores a resumed run's state or applies the transfer, and
offers the loops (``cluster.runtime.loops``) what they share: counters, curriculum and its per-level
statistics, TensorBoard, evaluations and videos in a background thread, checkpoints, and the progress bar.

Files in ``run_dir``: TensorBoard event files, ``checkpoints/``, ``videos/`` and ``workers.json``
(pid, host and Ray node of the learner and of every worker incarnation: what an operator, or the fault
tests, kill; rewritten whenever a worker comes back).

Start-up: on one node (local single-node mode, or a one-node cluster) the learner and the workers are
created together and build side by side (processes, imports, algorithm, envs); on several nodes the learner
is placed first and the workers after it. Either way ``workers.json`` is written once everything is up.

Placement: the workers go where ``workers.placement`` says (Ray's ``SPREAD`` by default: over the nodes
in turn), each with ``workers.cpus_per_worker`` CPUs and ``workers.resources``; the learner goes where its
resources are (Ray's default strategy, with a GPU when ``train.device`` is ``cuda`` and the cluster has
one). The run is refused before any actor starts when the nodes cannot hold the workers (a worker that
fits no node would wait forever).
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import json
import logging
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from cluster.config.loader import config_differences, config_to_dict
from cluster.errors import LearnerDiedError, WorkersLostError
from cluster.outputs import tags
from cluster.outputs.checkpoint import save_checkpoint
from cluster.outputs.tb import TBLogger
from cluster.runtime.actors import Learner
from cluster.runtime.background import BackgroundJobs
from cluster.runtime.evaluate import climbed_levels, eval_scalars, evaluate_levels, record_policy_video
from cluster.runtime.factory import make_run_curriculum
from cluster.runtime.perf import PerfRecorder
from cluster.runtime.placement import check_nodes_hold_workers
from cluster.runtime.pool import WorkerPool
from cluster.runtime.prepare import Counters, RunSetup
from curricula.stats import LevelStats

__all__ = ["Run"]

log = logging.getLogger(__name__)


# -- the run -----------------------------------------------------------------------------------------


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
        self.last_checkpoint = setup.last_checkpoint
        self.curriculum = make_run_curriculum(self.cfg)
        ladder = () if self.curriculum.value_bin else self.curriculum.all_levels()
        self.level_stats = LevelStats(self.cfg.curriculum.value_key, bin_width=self.curriculum.value_bin,
                                      levels=ladder)
        self.transfer = setup.transfer
        self.frozen: list[str] = []
        self.learner, self.pool = None, None
        try:
            self._start_actors()
        except BaseException:
            self._stop_actors()  # do not leave actors behind on a shared cluster when the run cannot start
            raise
        # purge_step hides events with step >= purge_step: those a crashed run wrote after the checkpoint
        # (the checkpoint's own step was logged before it was written, so it stays).
        resumed = setup.resume_state is not None
        self.tb = TBLogger(self.run_dir, purge_step=self.counters.total_steps + 1 if resumed else None)
        # the config at every start, at the step it starts from: a resume's new settings show in the Text tab
        self.tb.config(self.config_dict, self.counters.total_steps)
        self.tb.hparams(config_differences(self.cfg), tags.HPARAMS_METRICS)
        self.pbar = tqdm(total=self.cfg.train.total_steps, initial=min(self.counters.total_steps,
                         self.cfg.train.total_steps), unit="step", dynamic_ncols=True,
                         smoothing=0.1) if progress else None
        self.saved_iteration = -1
        self._saved_at = time.monotonic()  # checkpoint.every_minutes counts from the start
        self.last_episode_means: dict[str, float] = {}
        self.last_eval: dict[str, float] = {}
        self.last_eval_max_level = float("nan")
        #: (env step, names of the levels where the last evaluation reached the top in >= half the episodes)
        self.last_climbed: tuple[int, list[str]] | None = None
        self.background = BackgroundJobs()
        self.recent_returns: collections.deque = collections.deque(maxlen=100)
        self._t_start = time.perf_counter()
        self._wall0 = self.counters.wall_time
        self.perf = PerfRecorder()
        self._logging_sec = 0.0

    # -- actors ------------------------------------------------------------------------------------
    def _start_actors(self) -> None:
        """The learner and the workers; on one node they start together (see :meth:`_start_together`)."""
        cfg, setup = self.cfg, self.setup
        learner_cpus, learner_gpus = self._check_resources()
        together = self._start_together()
        # a CPU learner goes to the driver's node when it has room: the run ends with that node anyway, so
        # no other node's loss can take the learner (and the weights since the last checkpoint) with it
        self.learner = self.backend.start_actor(Learner, setup.learner_spec, num_cpus=learner_cpus,
                                                num_gpus=learner_gpus,
                                                node_id=self.backend.node_id() if learner_gpus == 0 else None)
        w = cfg.workers

        def start_pool(wait: bool) -> WorkerPool:
            return WorkerPool(setup.worker_spec, w.num_workers, w.max_restarts, w.cpus_per_worker,
                              on_change=self._write_workers_file, backend=self.backend,
                              spread=w.placement == "spread", resources=w.resources,
                              keep_batch=self._keep_batch, wait=wait,
                              recovery_timeout_s=w.recovery_timeout_s)

        if together:
            # the workers start their processes, import and build their envs while the learner builds
            self.pool = start_pool(wait=False)
        self.learner_info = self.learner_get(self.learner.info.remote())
        self.learner_pid, self.learner_device = self.learner_info["pid"], self.learner_info["device"]
        if self.transfer is not None:
            self._apply_transfer()
        if self.pool is None:
            self.pool = start_pool(wait=True)
        else:
            self.pool.wait_ready()  # workers.json is written here, with the learner's pid in it
        if setup.resume_state is not None:
            self._restore(setup.resume_state)
        self.pool.set_levels(self.curriculum.levels())

    def _apply_transfer(self) -> None:
        tr = self.cfg.transfer
        self.frozen = self.learner_get(self.learner.load_pretrained.remote(
            self.transfer.algo_state, tuple(tr.freeze), tr.residual, tr.critic, tr.freeze_normalizer))
        log.info("transfer: started from %s (%s); %d frozen parameter tensors: %s",
                 self.transfer.path, self.transfer.source_env, len(self.frozen), self.frozen)
        self.transfer = dataclasses.replace(self.transfer, algo_state={})  # the learner holds it now

    def _restore(self, state: dict) -> None:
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

    def _stop_actors(self) -> None:
        if self.pool is not None:
            self.pool.shutdown()
        if self.learner is not None:
            with contextlib.suppress(Exception):
                self.backend.kill(self.learner)

    def _start_together(self) -> bool:
        """Whether the workers start while the learner builds, rather than after it: on one node.

        Every actor's process start-up (Python, torch, the envs' imports) takes seconds; one node holds the
        learner and all the workers at once (:meth:`_check_resources` gives the learner only what is left
        after the workers), so none can wait for another. On several nodes the learner is placed first,
        as it always was, so that a worker cannot take the room on the one node that suits the learner.
        """
        return len(self.backend.node_resources()) == 1

    def _check_resources(self) -> tuple[float, float]:
        """Learner CPU/GPU request; raise before any actor starts when the workers cannot fit."""
        res = self.backend.cluster_resources()
        cpus, gpus = float(res.get("CPU", 0.0)), float(res.get("GPU", 0.0))
        w = self.cfg.workers
        need = w.num_workers * w.cpus_per_worker
        if need > cpus + 1e-9:
            raise ValueError(
                f"workers.num_workers * workers.cpus_per_worker = {need:g} CPUs, but the Ray cluster has "
                f"{cpus:g}; lower workers.num_workers or workers.cpus_per_worker (fractions are allowed)"
            )
        check_nodes_hold_workers(self.backend.node_resources(), w.num_workers,
                                 {"CPU": w.cpus_per_worker, **w.resources})
        # The learner gets a core of its own when there is one left; otherwise it shares (0 CPU request)
        # rather than leaving the run pending forever.
        learner_cpus = 1.0 if cpus - need >= 1.0 else 0.0
        learner_gpus = 0.0
        if self.cfg.train.device == "cuda":
            if gpus >= 1.0:
                learner_gpus = 1.0
            else:
                log.warning("train.device='cuda' but the Ray cluster has no GPU; the learner runs on CPU")
        return learner_cpus, learner_gpus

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
            # only when a node died between a batch's arrival and its copy to the learner (_keep_batch)
            raise WorkersLostError(
                f"a rollout batch was lost with its node before the learner received it "
                f"({type(err).__name__}); training stopped at env step {self.counters.total_steps} with a "
                f"checkpoint. Resume with: climb train CONFIG --resume {self.run_dir}"
            ) from None

    def _keep_batch(self, batch_ref, node_id: str | None) -> None:
        """An accepted batch of a worker on another node goes to the learner's node at once
        (``Learner.prefetch``): it is there when the update asks, and outlives its worker's node."""
        if node_id is not None and node_id != self.learner_info.get("node_id"):
            self.learner.prefetch.remote(batch_ref)

    def _write_workers_file(self, pool: WorkerPool) -> None:
        learner = dict(getattr(self, "learner_info", {}))
        data = {"learner_pid": learner.get("pid"), "learner": learner,
                "driver_node_id": self.backend.node_id(),
                "restarts": pool.restarts, "workers": pool.describe()}
        tmp = self.run_dir / ".workers.json.tmp"
        tmp.write_text(json.dumps(data, indent=2))
        os.replace(tmp, self.run_dir / "workers.json")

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
        finished = self.learner_get(ref)
        seconds = finished.pop(tags.UPDATE_TIME, 0.0)
        cpu = finished.pop(tags.UPDATE_CPU, 0.0)
        if finished and step is not None:
            self.tb.metrics(finished, step)
        return seconds, cpu

    def account(self, metas: list[dict]) -> list[dict]:
        """Count the accepted samples' steps, episodes and unstable resets; returns their episodes."""
        episodes = [ep for m in metas for ep in m["episodes"]]
        self.counters.total_steps += sum(int(m["steps"]) for m in metas)
        self.counters.episodes += len(episodes)
        self.counters.unstable_resets += sum(int(m["unstable_resets"]) for m in metas)
        self.counters.worker_restarts = self._restarts_at_start + self.pool.restarts
        return episodes

    def curriculum_step(self, episodes: list[dict]) -> None:
        """Feed the finished episodes to the curriculum and the per-level statistics; send the levels."""
        self.curriculum.update(episodes, self.counters.total_steps)
        self.level_stats.record(episodes, self.counters.total_steps)
        self.pool.set_levels(self.curriculum.levels())

    def _curriculum_scalars(self) -> dict[str, float]:
        values = self.curriculum.values()
        out = {tags.CURRICULUM_LEVEL_MEAN: float(np.mean(values)), tags.CURRICULUM_LEVEL_MIN: min(values),
               tags.CURRICULUM_LEVEL_MAX: max(values),
               tags.CURRICULUM_HIGHEST_PASSED: self.level_stats.highest_passed}
        rates = self.level_stats.success_rates()
        out.update({tags.curriculum_success_tag(v): rate for v, rate in rates.items()})
        out.update({tags.curriculum_metric_tag(k): v for k, v in self.curriculum.metrics().items()})
        return out

    def log_iteration(self, episodes: list[dict], metrics: dict[str, float], update_time: float,
                      iteration_time: float, steps: int, alive: int, metas: list[dict] = (),
                      timings: dict[str, float] | None = None, learner_cpu: float = float("nan")) -> None:
        """Write the iteration's scalars: episodes, curriculum, speed (``timings``: the loop's split of the
        iteration, ``perf/`` tags), the learner's ``metrics``; move the progress bar."""
        t_log = time.perf_counter()
        learner_rss = metrics.pop(tags.LEARNER_RSS, None)
        c = self.counters
        step = c.total_steps
        means = self.tb.episodes(episodes, step)
        if means:
            self.last_episode_means = means
        self.recent_returns.extend(float(ep["return"]) for ep in episodes if "return" in ep)
        sps = steps / iteration_time if iteration_time > 0 else float("nan")
        curriculum = self._curriculum_scalars()
        for value, passed_at in self.level_stats.newly_passed():
            self.tb.scalar(tags.curriculum_first_passed_tag(value), passed_at, passed_at)
        self.tb.scalars({
            **curriculum,
            tags.EPISODES: c.episodes,
            tags.ENV_STEPS_PER_SEC: sps,
            tags.LEARNER_UPDATE_SEC: update_time,
            tags.ITERATION_SEC: iteration_time,
            tags.WORKERS_ALIVE: alive,
            tags.WORKERS_RESTARTS: c.worker_restarts,
            tags.ENV_UNSTABLE_RESETS: c.unstable_resets,
            **self.perf.iteration(list(metas), learner_rss, learner_cpu, timings),
        }, step)
        self.tb.metrics(metrics, step)
        if self.pbar is not None:
            ret = float(np.mean(self.recent_returns)) if self.recent_returns else float("nan")
            self.pbar.n = min(step, self.pbar.total)
            self.pbar.set_postfix({"steps/s": f"{sps:.0f}", "return": f"{ret:.1f}",
                                   "level": f"{curriculum[tags.CURRICULUM_LEVEL_MEAN]:.3g}"}, refresh=True)
        self._logging_sec = time.perf_counter() - t_log

    def end_progress(self) -> None:
        """Close the progress bar (its line ends), so that a message printed next stands on its own line."""
        if self.pbar is not None:
            self.pbar.close()
            self.pbar = None

    def show_progress(self, pending_steps: int) -> None:
        """Move the bar as batches arrive (a TRPO iteration of the default config takes many seconds)."""
        if self.pbar is not None:
            self.pbar.n = min(self.counters.total_steps + pending_steps, self.pbar.total)
            self.pbar.refresh()

    def after_iteration(self) -> None:
        """What every iteration ends with: a video, an evaluation, a checkpoint when they are due; the
        driver's seconds in each (and in the iteration's logging) as ``perf/`` scalars."""
        t0 = time.perf_counter()
        self.maybe_video()
        self.maybe_eval()
        t1 = time.perf_counter()
        saved = self.maybe_checkpoint()
        t2 = time.perf_counter()
        self.tb.scalars({tags.LOGGING_SEC: self._logging_sec, tags.EVAL_START_SEC: t1 - t0,
                         tags.CHECKPOINT_SEC: t2 - t1 if saved is not None else 0.0},
                        self.counters.total_steps)

    def _due(self, every: int) -> bool:
        return bool(every) and self.counters.iteration % every == 0

    def maybe_video(self) -> None:
        """Every ``logging.video_every`` iterations record a deterministic rollout of the current weights.

        Rendering (software EGL: about 0.1-0.2 s per frame) runs in the background thread like the
        evaluations; the mp4 and its TensorBoard frame are written at the env step where it started.
        """
        if self._due(self.cfg.logging.video_every):
            self.background.start("video", self.counters.total_steps, record_policy_video, self.cfg,
                                  self.current_weights(), steps=self.cfg.logging.video_steps,
                                  seed=self.cfg.train.seed, level=self.curriculum.level_for(0))

    def maybe_eval(self) -> None:
        """Every ``logging.eval_every`` iterations start a deterministic evaluation of the current weights.

        It runs in the background thread (the driver itself mostly waits on its actors), so training goes
        on; its ``eval/*`` scalars are written at the env step where it started, once it has finished.
        Called every iteration, it also writes whatever the background thread has finished since.
        """
        self.poll_background()
        if self._due(self.cfg.logging.eval_every):
            self.background.start("evaluation", self.counters.total_steps, evaluate_levels, self.cfg,
                                  self.current_weights(), self.cfg.logging.eval_episodes,
                                  self.curriculum.eval_levels())

    def final_eval(self) -> None:
        """An evaluation of the final weights, unless the last periodic one was of them
        (``logging.eval_every`` 0: none): what the run's last lines say it climbed."""
        if self.cfg.logging.eval_every and self.counters.iteration % self.cfg.logging.eval_every:
            self.background.start("evaluation", self.counters.total_steps, evaluate_levels, self.cfg,
                                  self.current_weights(), self.cfg.logging.eval_episodes,
                                  self.curriculum.eval_levels())

    def poll_background(self, wait: bool = False) -> None:
        """Write the finished evaluations and videos, oldest first (``wait``: wait for all of them)."""
        for kind, step, result, wall, cpu in self.background.finished(wait):
            share = self.perf.cpu.add_evaluation(cpu)
            if kind == "video":
                if result is not None:
                    self.tb.video(result, step)
            else:
                scalars = eval_scalars(result, self.cfg.curriculum.value_key)
                self.tb.scalars({**scalars, tags.EVAL_SEC: wall, tags.EVAL_CPU_SEC: cpu,
                                 tags.EVAL_CPU_SHARE: share}, step)
                self.last_eval = dict(result["mean"], step=step)
                self.last_eval_max_level = scalars.get(tags.EVAL_MAX_LEVEL_CLIMBED, float("nan"))
                self.last_climbed = (step, climbed_levels(result, self.cfg.curriculum.value_key))

    def maybe_checkpoint(self, force: bool = False) -> Path | None:
        """A checkpoint when ``checkpoint.every`` iterations or ``checkpoint.every_minutes`` have passed."""
        minutes = self.cfg.checkpoint.every_minutes
        overdue = bool(minutes) and time.monotonic() - self._saved_at >= 60.0 * minutes
        if force or overdue or self._due(self.cfg.checkpoint.every):
            return self.checkpoint()
        return None

    def checkpoint(self) -> Path:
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
        self.last_checkpoint = save_checkpoint(self.run_dir, self.counters.iteration, state,
                                               keep=self.cfg.checkpoint.keep)
        self.saved_iteration, self._saved_at = self.counters.iteration, time.monotonic()
        self.tb.flush()
        return self.last_checkpoint

    def progress_metrics(self) -> dict[str, float]:
        """Where the run stands, in plain names (what a sweep trial reports to Ray Tune after every
        iteration; NaN where nothing is known yet): ``env_steps``, ``iteration``, ``episode_return`` (mean
        of the last 100 training episodes), ``level_mean`` (the curriculum's, over the envs),
        ``eval_return`` and ``eval_max_level_climbed`` (of the last finished evaluation)."""
        c, nan = self.counters, float("nan")
        return {"env_steps": int(c.total_steps), "iteration": int(c.iteration),
                "episode_return": float(np.mean(self.recent_returns)) if self.recent_returns else nan,
                "level_mean": float(np.mean(self.curriculum.values())),
                "eval_return": float(self.last_eval.get("return", nan)),
                "eval_max_level_climbed": float(self.last_eval_max_level)}

    def summary(self, interrupted: bool) -> dict:
        c = self.counters
        c.wall_time = self._wall0 + (time.perf_counter() - self._t_start)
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
            "mean_return": self.last_episode_means.get(tags.EPISODIC_RETURN, float("nan")),
            "episode_means": dict(self.last_episode_means),
            "last_eval": dict(self.last_eval),
            "eval_climbed": _climbed_text(self.last_climbed),
            "last_checkpoint": str(self.last_checkpoint) if self.last_checkpoint else None,
            "learner_device": self.learner_device,
            "transfer_from": str(self.transfer.path) if self.transfer is not None else None,
            "frozen_parameters": list(self.frozen),
            "interrupted": interrupted,
        }

    def close(self) -> None:
        self.background.close()
        if self.pbar is not None:
            self.pbar.close()
        with contextlib.suppress(Exception):
            self.tb.close()
        self._stop_actors()


def _climbed_text(climbed: tuple[int, list[str]] | None) -> str:
    """``"0, 10, 20 (evaluation at env step N: the top in >= half the episodes)"``, or why there is
    none."""
    if climbed is None:
        return "no evaluation (logging.eval_every 0)"
    step, names = climbed
    levels = ", ".join(names) or "no level"
    return f"{levels} (evaluation at env step {step}: the top in >= half of its episodes)"
