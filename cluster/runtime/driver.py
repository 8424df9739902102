"""The training driver: ``train(cfg, run_dir)``, Ray actors in, TensorBoard curves and checkpoints out.

``train`` connects to Ray (or starts an embedded single-node Ray: local single-node mode), prepares
the run with no actor started (``cluster.runtime.prepare.prepare``: resumed checkpoint, env spaces, transfer
source, actor specs), starts one ``Learner`` and ``workers.num_workers`` ``RolloutWorker`` actors
(``cluster.runtime.run.Run``, through ``cluster.runtime.startup``) and steps the algorithm's driver loop
(``cluster.config.registry`` names it; ``cluster.runtime.loops`` describes both) until ``train.total_steps``.

Faults: worker actors are created with ``max_restarts=workers.max_restarts`` and
``max_task_retries=0`` (a silent retry would run on the fresh actor before it has weights); the pool
re-synchronises a restarted worker (``cluster.runtime.pool``). The learner is not restartable: when it dies
the driver raises :class:`LearnerDiedError` whose message names the last checkpoint and the command
that resumes from it. Ctrl-C (and SIGTERM, which ``ray job stop`` sends) writes a checkpoint and returns
normally; losing more workers than allowed writes one and raises :class:`WorkersLostError`, and an env
that refuses a curriculum level writes one and raises ``LevelRejectedError`` (exit code 2 in the CLI).

Several nodes (``cluster.runtime.startup``): the workers are spread over the nodes, the learner goes where its
resources are (a CPU learner: the driver's node), and ``workers.json`` names the node of every actor. A
lost worker node is a worker fault like any other (its workers come back on the nodes that have room, or
the run goes on without them until they do); a lost learner node is a learner death. What Ray prints about
a lost node is one line each on the terminal, whole in ``ray_messages.log`` of the run folder. The
batches of workers on other nodes are copied onto the learner's node as they arrive, so a node lost after
that takes none of them with it (one lost before its copy ends the run with a checkpoint).

Transfer (``transfer:`` in the config, thesis 4.9): a fresh run validates the source checkpoint before
any actor starts, sends its algorithm state to the learner (``Learner.load_pretrained``: load, optional
residual head, freeze) and builds the workers' policy copies with the same structure. A resumed run
restores all of that from its own checkpoint.
"""

from __future__ import annotations

import logging
import math
import os
import signal
import threading
from collections.abc import Callable
from pathlib import Path

import ray

from cluster.config import registry
from cluster.config.sections import ExperimentConfig
from cluster.errors import LearnerDiedError, LevelRejectedError, WorkersLostError
from cluster.runtime.backend import RayBackend
from cluster.runtime.prepare import RunSetup, prepare, set_aside_abandoned
from cluster.runtime.ray_messages import keep_ray_messages
from cluster.runtime.run import Run

__all__ = ["RAY_MESSAGES_FILE", "LearnerDiedError", "WorkersLostError", "init_ray", "run_loop", "train",
           "train_prepared"]

#: the run folder's file of Ray's messages about its processes (``cluster.runtime.ray_messages``): on the
#: terminal each is one line
RAY_MESSAGES_FILE = "ray_messages.log"

log = logging.getLogger(__name__)


def run_loop(run: Run, on_iteration: Callable[[Run], None] | None = None) -> bool:
    """Step the algorithm's driver loop until the run's total; returns whether Ctrl-C stopped it.

    ``on_iteration(run)`` is called after every iteration (a sweep trial reports to Ray Tune there).
    Every stop writes a checkpoint of the iteration reached (unless the last one already holds it).
    """
    loop = registry.entry(run.cfg.algo.name).loop_class(run)
    interrupted = False
    try:
        while not loop.done():
            loop.step()
            if on_iteration is not None:
                on_iteration(run)
        loop.finish()
    except KeyboardInterrupt:
        interrupted = True
        run.logger.end_progress()  # the message on a line of its own, not after the bar
        log.warning("interrupted: writing a checkpoint before exiting")
    except (WorkersLostError, LevelRejectedError):
        run.logger.end_progress()
        try:
            run.checkpoint()
        except Exception as err:  # noqa: BLE001 - e.g. the learner went with the lost node
            log.warning("the checkpoint at the stop could not be written (%s: %s); the last one written "
                        "is the one to resume from", type(err).__name__, " ".join(str(err).split())[:200])
        raise
    if run.saved_iteration != run.counters.iteration:
        run.checkpoint()
    if not interrupted:
        run.final_eval()
        run.poll_background(wait=True)  # the last evaluations and videos still belong to this run
    return interrupted


def train(cfg: ExperimentConfig, run_dir: Path, resume: Path | None = None, address: str | None = None,
          progress: bool = True, backend: RayBackend | None = None,
          on_iteration: Callable[[Run], None] | None = None) -> dict:
    """Train ``cfg`` into ``run_dir`` (TensorBoard events, checkpoints/, videos/, workers.json).

    Args:
        cfg: a validated :class:`cluster.config.sections.ExperimentConfig`.
        run_dir: the run folder (created). Resuming into the same folder continues its curves.
        resume: a checkpoint file or a run folder (its newest checkpoint) to continue from: counters,
            networks, optimizers, normalizer, curriculum and exploration state are restored.
        address: Ray cluster to join (``"auto"``, ``"ray://host:10001"``, ``"host:6379"``); None uses
            ``$RAY_ADDRESS`` or, when unset, starts an embedded single-node Ray sized to this machine.
            An already initialised Ray (e.g. a test fixture) is reused and left running.
        progress: show a tqdm progress bar (steps, steps/s, mean return, level).
        backend: how the actors start (default :class:`RayBackend`; a sweep trial passes a
            :class:`~cluster.runtime.backend.PlacementGroupBackend`).
        on_iteration: called with the :class:`Run` after every iteration.

    Returns:
        Summary dict: ``total_steps``, ``iterations``, ``episodes``, ``worker_restarts``,
        ``unstable_resets``, ``mean_return``, ``last_checkpoint``, ``interrupted``, ...

    Raises:
        LearnerDiedError: the learner actor died (message names the checkpoint to resume from).
        WorkersLostError: a worker died more often than ``workers.max_restarts``.
        cluster.outputs.checkpoint.CheckpointError: ``resume`` is missing, truncated or foreign.
        cluster.errors.ConfigError: what :func:`cluster.runtime.prepare.prepare` finds (before Ray starts).
    """
    setup = prepare(cfg, Path(run_dir), Path(resume) if resume is not None else None)
    return train_prepared(setup, address=address, progress=progress, backend=backend,
                          on_iteration=on_iteration)


def train_prepared(setup: RunSetup, address: str | None = None, progress: bool = True,
                   backend: RayBackend | None = None,
                   on_iteration: Callable[[Run], None] | None = None) -> dict:
    """:func:`train` of a run already checked by :func:`cluster.runtime.prepare.prepare` (the CLI checks
    before it writes the run folder); the arguments and the result are :func:`train`'s."""
    run_dir = setup.run_dir
    run_dir.mkdir(parents=True, exist_ok=True)
    started_ray = init_ray(setup.cfg, address)
    run = None
    restore_sigterm = _sigterm_as_interrupt()
    restore_printing = keep_ray_messages(run_dir / RAY_MESSAGES_FILE)
    try:
        backend = backend if backend is not None else RayBackend()
        if setup.resume_state is not None:
            setup = setup.fitted_to(backend.node_resources())
        set_aside_abandoned(setup)
        run = Run(setup, backend, progress)
        interrupted = run_loop(run, on_iteration)
        summary = run.summary(interrupted)
        if interrupted:
            print(f"Interrupted at env step {summary['total_steps']}; "
                  f"checkpoint {summary['last_checkpoint']}")
        return summary
    finally:
        restore_sigterm()
        restore_printing()
        if run is not None:
            run.close()
        if started_ray:
            ray.shutdown()


def init_ray(cfg: ExperimentConfig, address: str | None, num_cpus: int | None = None) -> bool:
    """Connect to / start Ray; returns True when this call did it (and must shut it down).

    ``num_cpus``: the embedded Ray's logical CPUs (:func:`check_num_cpus`); None: the machine's, and at least
    what ``cfg``'s run takes."""
    if ray.is_initialized():
        return False
    address = address or os.environ.get("RAY_ADDRESS") or None
    check_num_cpus(cfg, address, num_cpus)
    if address:
        if address == "auto":
            check_one_cluster()
        ray.init(address=address, log_to_driver=True)
    else:
        need = math.ceil(cpus_needed(cfg))
        # address="local": a new embedded instance even when another Ray runs on this machine (a `ray start`
        # head, another run); without it ray.init() would join that one
        ray.init(address="local", num_cpus=num_cpus or int(max(os.cpu_count() or 1, need)),
                 include_dashboard=False, log_to_driver=True)
    return True


def cpus_needed(cfg: ExperimentConfig) -> float:
    """The CPUs one run of ``cfg`` reserves: its workers' and the learner's one."""
    return cfg.workers.num_workers * cfg.workers.cpus_per_worker + 1


def check_num_cpus(cfg: ExperimentConfig, address: str | None, num_cpus: int | None) -> None:
    """``--num-cpus`` sizes an embedded Ray (more logical CPUs than cores lets runs that mostly wait share
    them); it must hold one run of ``cfg``, and a cluster joined at ``address`` has its nodes' CPUs."""
    if num_cpus is None:
        return
    if address:
        raise ValueError(f"--num-cpus {num_cpus} sizes the embedded Ray; the cluster at {address} has its "
                         f"nodes' CPUs (leave --num-cpus out, or --address)")
    need = math.ceil(cpus_needed(cfg))
    if num_cpus < need:
        raise ValueError(f"--num-cpus: {num_cpus} is outside [{need}, inf): one run takes {need} CPUs "
                         f"(workers.num_workers {cfg.workers.num_workers} x workers.cpus_per_worker "
                         f"{cfg.workers.cpus_per_worker:g}, and 1 for the learner)")


def check_one_cluster() -> None:
    """Raise ``ValueError`` when ``--address auto`` would have to guess: several Ray instances run on this
    machine (``ray start`` heads, and the embedded Ray of other runs), and Ray would join the newest with
    only a warning. The message lists them; ``--address HOST:PORT`` names one."""
    try:
        services = ray._private.services
        services._cached_find_gcs_addresses.cache_clear()  # what runs now, not at an earlier call
        found = sorted(services.find_gcs_addresses())
    except Exception:  # noqa: BLE001 - a private Ray helper (it greps ps): without it, Ray's own rule
        return
    if len(found) > 1:
        raise ValueError(
            f"--address auto: {len(found)} Ray instances run on this machine ({', '.join(found)}: "
            "`ray start` heads and the embedded Ray of other runs); name the cluster to join with "
            "--address HOST:PORT (or RAY_ADDRESS)"
        )


def _sigterm_as_interrupt():
    """While training, SIGTERM (``ray job stop``, a pod eviction) behaves like Ctrl-C: checkpoint, exit."""
    if threading.current_thread() is not threading.main_thread():
        return lambda: None

    def handler(signum, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, handler)
    return lambda: signal.signal(signal.SIGTERM, previous)
