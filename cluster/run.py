"""One training run: its setup (decided before any actor starts) and the state the loops share.

:func:`prepare` reads what a run needs and checks it, with no actor started: the resumed checkpoint
(if any), the env's spaces, the transfer source, the actor specs. It returns a frozen :class:`RunSetup`.
:class:`Run` then starts the learner and the worker pool through a backend (``cluster.backend``),
restores a resumed run's state or applies the transfer, and offers the loops (``cluster.loops``) what
they share: counters, curriculum, TensorBoard, evaluations and videos in a background thread,
checkpoints, and the progress bar.

Files in ``run_dir``: TensorBoard event files, ``checkpoints/``, ``videos/`` and ``workers.json``
(pids of the learner and of every worker incarnation: what an operator, or the fault tests, kill).
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import json
import logging
import os
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from algos.transfer import is_residual_state
from cluster import registry, tags
from cluster.actors import Learner
from cluster.build import LearnerSpec, WorkerSpec, check_spaces, env_spaces, learner_spec, worker_spec
from cluster.checkpoint import (
    CheckpointError,
    latest_checkpoint,
    load_checkpoint,
    save_checkpoint,
    set_aside_newer,
)
from cluster.config import config_to_dict
from cluster.errors import LearnerDiedError
from cluster.evaluate import evaluate_weights, record_policy_video
from cluster.pool import WorkerPool
from cluster.sections import ExperimentConfig
from cluster.tb import TBLogger
from cluster.transfer import TransferSource, prepare_transfer
from curricula.factory import make_curriculum

__all__ = ["Counters", "Run", "RunSetup", "prepare"]

log = logging.getLogger(__name__)


@dataclass
class Counters:
    """Everything the driver counts; checkpointed and continued on resume."""

    iteration: int = 0
    total_steps: int = 0
    episodes: int = 0
    updates: int = 0
    worker_restarts: int = 0
    unstable_resets: int = 0
    resumes: int = 0
    wall_time: float = 0.0

    def to_dict(self) -> dict[str, float]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> Counters:
        known = {k: d[k] for k in asdict(cls()) if k in d}
        c = cls(**known)
        c.wall_time = float(c.wall_time)
        for k in asdict(c):
            if k != "wall_time":
                setattr(c, k, int(getattr(c, k)))
        return c


# -- setup -------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RunSetup:
    """What a run is, decided before any actor starts (see :func:`prepare`).

    Attributes:
        cfg, run_dir: the validated config and the run folder.
        resume_state: the checkpoint a resumed run continues from (None: a fresh run).
        counters: the counters the run starts from (a resume's, with ``resumes`` counted up).
        last_checkpoint: the newest checkpoint of the run so far (named when the learner dies).
        spaces: ``(obs_dim, act_dim, action_low, action_high)`` of the env.
        transfer: the validated transfer source of a fresh run with ``transfer.checkpoint`` (else None).
        worker_spec, learner_spec: what the actors are built from.
    """

    cfg: ExperimentConfig
    run_dir: Path
    resume_state: dict | None
    counters: dict[str, float]
    last_checkpoint: Path | None
    spaces: tuple[int, int, np.ndarray, np.ndarray]
    transfer: TransferSource | None
    worker_spec: WorkerSpec
    learner_spec: LearnerSpec


def check_resumable(cfg: ExperimentConfig, state: dict, path: Path) -> None:
    """A checkpoint of this driver, of the same algorithm as ``cfg``."""
    for key in ("counters", "learner", "curriculum", "config"):
        if key not in state:
            raise CheckpointError(f"{path}: not a training checkpoint of this driver (no {key!r} entry)")
    saved_algo = state["config"].get("algo", {}).get("name")
    if saved_algo != cfg.algo.name:
        raise ValueError(
            f"algo.name: {cfg.algo.name!r} does not match the checkpoint's {saved_algo!r} ({path}); "
            "resume with the config the run was started with"
        )


def _load_resume(cfg: ExperimentConfig, run_dir: Path, resume: Path) -> tuple[dict, Path | None]:
    """The resumed checkpoint's state and path; the run's newer checkpoints are set aside."""
    state = load_checkpoint(resume)
    check_resumable(cfg, state, resume)
    # resuming an older checkpoint of this run: its newer ones belong to the abandoned branch
    moved = set_aside_newer(run_dir, int(state["counters"].get("iteration", 0)))
    if moved is not None:
        log.warning("resuming iteration %d: the run's newer checkpoints were moved to %s",
                    state["counters"].get("iteration", 0), moved)
    return state, latest_checkpoint(resume) if resume.is_dir() else resume


def _actor_is_residual(algo: str, algo_state: dict) -> bool:
    """Whether a checkpointed algorithm's policy carries the transfer's residual head."""
    actor = algo_state.get(registry.entry(algo).algorithm_class.policy_root)
    return isinstance(actor, dict) and is_residual_state(actor)


def prepare(cfg: ExperimentConfig, run_dir: Path, resume: Path | None = None) -> RunSetup:
    """Read and check everything a run needs before any actor starts.

    Raises:
        CheckpointError: ``resume`` is missing, truncated or foreign.
        ConfigError: the exploration does not fit the env's action space, or the transfer source is unusable.
    """
    resume_state, last = None, latest_checkpoint(run_dir) if run_dir.is_dir() else None
    counters = Counters()
    if resume is not None:
        resume_state, last = _load_resume(cfg, run_dir, resume)
        counters = Counters.from_dict(resume_state["counters"])
        counters.resumes += 1
    spaces = env_spaces(cfg.env.id, dict(cfg.env.kwargs))
    check_spaces(cfg, spaces)
    # Transfer (thesis 4.9) only for a fresh run: a resumed one restores the transferred structure
    # (residual head, frozen names) from its own checkpoint.
    transfer = prepare_transfer(cfg, spaces=spaces) if resume_state is None else None
    if resume_state is None:
        residual = transfer is not None and transfer.residual
    else:
        residual = _actor_is_residual(cfg.algo.name, resume_state["learner"].get("algo", {}))
    return RunSetup(cfg=cfg, run_dir=run_dir, resume_state=resume_state, counters=counters.to_dict(),
                    last_checkpoint=last, spaces=spaces, transfer=transfer,
                    worker_spec=worker_spec(cfg, counters.resumes, residual),
                    learner_spec=learner_spec(cfg, spaces))


# -- the run -----------------------------------------------------------------------------------------


class BackgroundJobs:
    """Evaluations and videos in one background thread of the driver, written in the order started."""

    def __init__(self) -> None:
        self._pool: ThreadPoolExecutor | None = None
        #: (kind, env step, future) of the jobs started and not yet written
        self._jobs: collections.deque = collections.deque()

    def start(self, kind: str, step: int, fn, *args, **kwargs) -> None:
        if self._pool is None:
            self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="climb-eval")
        self._jobs.append((kind, step, self._pool.submit(fn, *args, **kwargs)))

    def finished(self, wait: bool = False):
        """Yield ``(kind, step, result)`` of the finished jobs, oldest first (``wait``: all of them).
        A job that raised is logged and skipped: an evaluation or a video must not end the run."""
        while self._jobs:
            kind, step, future = self._jobs[0]
            if not wait and not future.done():
                return
            self._jobs.popleft()
            try:
                result = future.result()
            except Exception as err:  # noqa: BLE001
                log.warning("%s at env step %d failed: %s", kind, step, err)
                continue
            yield kind, step, result

    def close(self) -> None:
        """Drop the jobs that have not started (an interrupted run)."""
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)


class Run:
    """The actors of a run and the state the loops share (see the module docstring).

    Args:
        setup: from :func:`prepare`.
        backend: ``cluster.backend.RayBackend`` or ``InlineBackend``.
        progress: show a tqdm progress bar (steps, steps/s, mean return, level).
    """

    def __init__(self, setup: RunSetup, backend: Any, progress: bool = True) -> None:
        self.setup, self.backend = setup, backend
        self.cfg, self.run_dir = setup.cfg, setup.run_dir
        self.config_dict = config_to_dict(self.cfg)
        self.counters = Counters.from_dict(setup.counters)
        self._restarts_at_start = self.counters.worker_restarts
        self.last_checkpoint = setup.last_checkpoint
        self.curriculum = make_curriculum(self.cfg.curriculum.kind, self.cfg.curriculum.options,
                                          self.cfg.curriculum.params)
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
        if not resumed:
            self.tb.config(self.config_dict, 0)
        self.pbar = tqdm(total=self.cfg.train.total_steps, initial=min(self.counters.total_steps,
                         self.cfg.train.total_steps), unit="step", dynamic_ncols=True,
                         smoothing=0.1) if progress else None
        self.saved_iteration = -1
        self.last_episode_means: dict[str, float] = {}
        self.last_eval: dict[str, float] = {}
        self.background = BackgroundJobs()
        self.recent_returns: collections.deque = collections.deque(maxlen=100)
        self._t_start = time.perf_counter()
        self._wall0 = self.counters.wall_time

    # -- actors ------------------------------------------------------------------------------------
    def _start_actors(self) -> None:
        cfg, setup = self.cfg, self.setup
        learner_cpus, learner_gpus = self._check_resources()
        self.learner = self.backend.start_actor(Learner, setup.learner_spec, num_cpus=learner_cpus,
                                                num_gpus=learner_gpus)
        self.learner_pid = self.learner_get(self.learner.get_pid.remote())
        self.learner_device = self.learner_get(self.learner.get_device.remote())
        if self.transfer is not None:
            self._apply_transfer()
        self.pool = WorkerPool(setup.worker_spec, cfg.workers.num_workers, cfg.workers.max_restarts,
                               cfg.workers.cpus_per_worker, on_change=self._write_workers_file,
                               backend=self.backend)
        if setup.resume_state is not None:
            self._restore(setup.resume_state)
        self.pool.set_levels(self.curriculum.levels(cfg.workers.num_envs))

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
        self.curriculum.load_state_dict(state["curriculum"])
        if state.get("workers"):
            self.pool.load_states(state["workers"])

    def _stop_actors(self) -> None:
        if self.pool is not None:
            self.pool.shutdown()
        if self.learner is not None:
            with contextlib.suppress(Exception):
                self.backend.kill(self.learner)

    def _check_resources(self) -> tuple[float, float]:
        """Learner CPU/GPU request; raise before any actor starts when the workers cannot fit."""
        res = self.backend.cluster_resources()
        cpus, gpus = float(res.get("CPU", 0.0)), float(res.get("GPU", 0.0))
        need = self.cfg.workers.num_workers * self.cfg.workers.cpus_per_worker
        if need > cpus + 1e-9:
            raise ValueError(
                f"workers.num_workers * workers.cpus_per_worker = {need:g} CPUs, but the Ray cluster has "
                f"{cpus:g}; lower workers.num_workers or workers.cpus_per_worker (fractions are allowed)"
            )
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
        """``get`` on a learner result; a dead learner becomes :class:`LearnerDiedError`."""
        try:
            return self.backend.get(ref, timeout=timeout)
        except self.backend.actor_errors as err:
            where = str(self.last_checkpoint) if self.last_checkpoint else "none (none was written yet)"
            raise LearnerDiedError(
                f"the learner actor died ({type(err).__name__}); training stopped at env step "
                f"{self.counters.total_steps}. Last checkpoint: {where}. Resume with: climb train CONFIG "
                f"--resume {self.run_dir}"
            ) from None

    def _write_workers_file(self, pool: WorkerPool) -> None:
        data = {"learner_pid": getattr(self, "learner_pid", None), "restarts": pool.restarts,
                "workers": pool.describe()}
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
    def log_deferred(self, ref, step: int | None) -> float:
        """Log the metrics of the learner's deferred work (``finish_update``) at ``step``; its seconds."""
        finished = self.learner_get(ref)
        seconds = finished.pop(tags.UPDATE_TIME, 0.0)
        if finished and step is not None:
            self.tb.metrics(finished, step)
        return seconds

    def account(self, metas: list[dict]) -> list[dict]:
        """Count the accepted samples' steps, episodes and unstable resets; returns their episodes."""
        episodes = [ep for m in metas for ep in m["episodes"]]
        self.counters.total_steps += sum(int(m["steps"]) for m in metas)
        self.counters.episodes += len(episodes)
        self.counters.unstable_resets += sum(int(m["unstable_resets"]) for m in metas)
        self.counters.worker_restarts = self._restarts_at_start + self.pool.restarts
        return episodes

    def curriculum_step(self, episodes: list[dict]) -> None:
        self.curriculum.update(episodes)
        self.pool.set_levels(self.curriculum.levels(self.cfg.workers.num_envs))

    def log_iteration(self, episodes: list[dict], metrics: dict[str, float], update_time: float,
                      iteration_time: float, steps: int, alive: int) -> None:
        c = self.counters
        step = c.total_steps
        means = self.tb.episodes(episodes, step)
        if means:
            self.last_episode_means = means
        self.recent_returns.extend(float(ep["return"]) for ep in episodes if "return" in ep)
        sps = steps / iteration_time if iteration_time > 0 else float("nan")
        self.tb.scalars({
            tags.EPISODES: c.episodes,
            tags.CURRICULUM_LEVEL: self.curriculum.level_value,
            tags.ENV_STEPS_PER_SEC: sps,
            tags.LEARNER_UPDATE_SEC: update_time,
            tags.ITERATION_SEC: iteration_time,
            tags.WORKERS_ALIVE: alive,
            tags.WORKERS_RESTARTS: c.worker_restarts,
            tags.ENV_UNSTABLE_RESETS: c.unstable_resets,
        }, step)
        self.tb.metrics(metrics, step)
        if self.pbar is not None:
            ret = float(np.mean(self.recent_returns)) if self.recent_returns else float("nan")
            self.pbar.n = min(step, self.pbar.total)
            self.pbar.set_postfix({"steps/s": f"{sps:.0f}", "return": f"{ret:.1f}",
                                   "level": f"{self.curriculum.level_value:g}"}, refresh=True)

    def show_progress(self, pending_steps: int) -> None:
        """Move the bar as batches arrive (a TRPO iteration of the default config takes many seconds)."""
        if self.pbar is not None:
            self.pbar.n = min(self.counters.total_steps + pending_steps, self.pbar.total)
            self.pbar.refresh()

    def after_iteration(self) -> None:
        """What every iteration ends with: a video, an evaluation, a checkpoint when they are due."""
        self.maybe_video()
        self.maybe_eval()
        self.maybe_checkpoint()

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
            self.background.start("evaluation", self.counters.total_steps, evaluate_weights, self.cfg,
                                  self.current_weights(), self.cfg.logging.eval_episodes,
                                  self.curriculum.level_for(0))

    def poll_background(self, wait: bool = False) -> None:
        """Write the finished evaluations and videos, oldest first (``wait``: wait for all of them)."""
        for kind, step, result in self.background.finished(wait):
            if kind == "video":
                if result is not None:
                    self.tb.video(result, step)
            else:
                self.tb.scalars({tags.EVAL_STAT_TAGS[k]: v for k, v in result.items()}, step)
                self.last_eval = dict(result, step=step)

    def maybe_checkpoint(self, force: bool = False) -> Path | None:
        if force or self._due(self.cfg.checkpoint.every):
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
            "workers": self.pool.get_states(),
        }
        self.last_checkpoint = save_checkpoint(self.run_dir, self.counters.iteration, state,
                                               keep=self.cfg.checkpoint.keep)
        self.saved_iteration = self.counters.iteration
        self.tb.flush()
        return self.last_checkpoint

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
