"""A run's setup: everything decided before any actor starts, in one frozen :class:`RunSetup`.

:func:`prepare` is the one validation pass between a loaded config and a running run: it builds one env and
resets it at every level the curriculum can hand out, computes the env's spaces and checks the exploration
against them, checks the transfer source, loads and checks the resumed checkpoint, and makes the actor
specs. It reads and writes nothing else, needs no Ray, and everything after it trusts what it returns:
``climb train`` calls it before writing the run folder (so a bad level or transfer source leaves no folder
behind), ``cluster.runtime.driver.train`` hands the result to ``cluster.runtime.run.Run``, which starts the
actors from it (``cluster.runtime.startup``).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from algos.transfer import is_residual_state
from cluster.config import registry
from cluster.config.sections import ExperimentConfig
from cluster.outputs.checkpoint import CheckpointError, latest_checkpoint, load_checkpoint, set_aside_newer
from cluster.runtime.counters import Counters
from cluster.runtime.factory import (
    LearnerSpec,
    WorkerSpec,
    check_env,
    env_spaces,
    learner_spec,
    worker_spec,
)
from cluster.runtime.placement import workers_for_resume
from cluster.runtime.transfer import TransferSource, prepare_transfer

__all__ = ["RunSetup", "check_resumable", "prepare", "set_aside_abandoned"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class RunSetup:
    """What a run is, decided before any actor starts (see :func:`prepare`).

    Attributes:
        cfg, run_dir: the validated config and the run folder.
        resume_state: the checkpoint a resumed run continues from (None: a fresh run).
        counters: the counters the run starts from (a resume's, with ``resumes`` counted up).
        last_checkpoint: the newest checkpoint of the run so far (named when the learner dies); for a resume,
            the checkpoint file it continues from.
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

    def moved_to(self, run_dir: Path) -> RunSetup:
        """This setup for a copy of its run folder at ``run_dir`` (``climb train --resume RUN --copy-to``)."""
        last = self.last_checkpoint
        if last is not None and last.resolve().is_relative_to(self.run_dir.resolve()):
            last = run_dir / last.resolve().relative_to(self.run_dir.resolve())
        return replace(self, run_dir=run_dir, last_checkpoint=last)

    def fitted_to(self, nodes: list[dict[str, float]]) -> RunSetup:
        """A resume's setup with as many rollout workers as the cluster's ``nodes`` hold
        (:func:`cluster.runtime.placement.workers_for_resume`; itself when they all fit)."""
        cfg = workers_for_resume(self.cfg, nodes)
        if cfg is self.cfg:
            return self
        return replace(self, cfg=cfg, worker_spec=worker_spec(cfg, int(self.counters.get("resumes", 0)),
                                                              self.worker_spec.residual))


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


def _load_resume(cfg: ExperimentConfig, resume: Path) -> tuple[dict, Path]:
    """The resumed checkpoint's state and file."""
    state = load_checkpoint(resume)
    check_resumable(cfg, state, resume)
    return state, latest_checkpoint(resume) if resume.is_dir() else resume


def set_aside_abandoned(setup: RunSetup) -> None:
    """A resume of an older checkpoint of its run: move the run's newer checkpoints (the abandoned branch)
    aside, so that the newest checkpoint in the folder is again the run's. Nothing for a fresh run."""
    if setup.resume_state is None:
        return
    iteration = int(setup.resume_state["counters"].get("iteration", 0))
    moved = set_aside_newer(setup.run_dir, iteration)
    if moved is not None:
        log.warning("resuming iteration %d: the run's newer checkpoints were moved to %s", iteration, moved)


def _actor_is_residual(algo: str, algo_state: dict) -> bool:
    """Whether a checkpointed algorithm's policy carries the transfer's residual head."""
    actor = algo_state.get(registry.entry(algo).algorithm_class.policy_root)
    return isinstance(actor, dict) and is_residual_state(actor)


def prepare(cfg: ExperimentConfig, run_dir: Path, resume: Path | None = None) -> RunSetup:
    """Read and check everything a run needs before any actor starts (no Ray, no file written).

    Raises:
        CheckpointError: ``resume`` is missing, truncated or foreign.
        ConfigError: the env rejects its kwargs or a level of the curriculum, the exploration does not fit
            its action space, or the transfer source is unusable.
    """
    resume_state, last = None, latest_checkpoint(run_dir) if run_dir.is_dir() else None
    counters = Counters()
    if resume is not None:
        resume_state, last = _load_resume(cfg, resume)
        counters = Counters.from_dict(resume_state["counters"])
        counters.resumes += 1
    check_env(cfg)  # the env's kwargs, every level, the exploration against the action space
    spaces = env_spaces(cfg.env.id, dict(cfg.env.kwargs))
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
