"""Starting a run's actors: :func:`start_actors` makes the learner and the worker pool of a
:class:`~cluster.runtime.prepare.RunSetup` through a backend (``cluster.runtime.backend``) and returns them.

Start-up: on one node (local single-node mode, or a one-node cluster) the learner and the workers are
created together and build side by side (processes, imports, algorithm, envs); on several nodes the learner
is placed first and the workers after it. A fresh run with a transfer source hands it to the learner once
the learner is up. Either way ``workers.json`` is written once everything is up; a start-up that fails
stops what it had started.

Placement: the workers go where ``workers.placement`` says (Ray's ``SPREAD`` by default: over the nodes
in turn), each with ``workers.cpus_per_worker`` CPUs and ``workers.resources``; the learner goes where its
resources are (Ray's default strategy, with a GPU when ``train.device`` is ``cuda`` and the cluster has
one; a CPU learner goes to the driver's node). The run is refused before any actor starts when the nodes
cannot hold the workers (a worker that fits no node would wait forever).

``workers.json`` in the run folder: pid, host and Ray node of the learner and of every worker incarnation
(what an operator, or the fault tests, kill); the pool has it rewritten whenever a worker comes back.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

from cluster.config.sections import ExperimentConfig
from cluster.runtime.actors import Learner
from cluster.runtime.placement import check_nodes_hold_workers
from cluster.runtime.pool import WorkerPool
from cluster.runtime.prepare import RunSetup
from cluster.runtime.transfer import TransferSource

__all__ = ["Actors", "learner_resources", "start_actors", "stop_actors", "write_workers_file"]

log = logging.getLogger(__name__)


class Actors(NamedTuple):
    """What :func:`start_actors` started."""

    learner: Any
    #: the learner's ``info()``: pid, device, hostname, node_id
    learner_info: dict
    pool: WorkerPool
    #: names of the parameter tensors the transfer froze (empty without a transfer)
    frozen: list[str]


def start_actors(setup: RunSetup, backend: Any, get: Callable[[Any], Any]) -> Actors:
    """The learner and the workers, ready; ``get`` fetches a learner result (the run's ``learner_get``).

    On one node the workers start while the learner builds: every actor's process start-up (Python, torch,
    the envs' imports) takes seconds, and one node holds the learner and all the workers at once
    (:func:`learner_resources` gives the learner only what is left after the workers), so none can wait for
    another. On several nodes the learner is placed first, so that a worker cannot take the room on the one
    node that suits the learner.
    """
    cfg, w = setup.cfg, setup.cfg.workers
    learner_cpus, learner_gpus = learner_resources(cfg, backend)
    together = len(backend.node_resources()) == 1
    learner, pool, info = None, None, {}

    def keep_batch(batch_ref, node_id: str | None) -> None:
        """An accepted batch of a worker on another node goes to the learner's node at once
        (``Learner.prefetch``): it is there when the update asks, and outlives its worker's node."""
        if node_id is not None and node_id != info.get("node_id"):
            learner.prefetch.remote(batch_ref)

    def start_pool(wait: bool) -> WorkerPool:
        return WorkerPool(setup.worker_spec, w.num_workers, w.max_restarts, w.cpus_per_worker,
                          on_change=lambda p: write_workers_file(setup.run_dir, backend, info, p),
                          backend=backend, spread=w.placement == "spread", resources=w.resources,
                          keep_batch=keep_batch, wait=wait, recovery_timeout_s=w.recovery_timeout_s)

    try:
        # a CPU learner goes to the driver's node when it has room: the run ends with that node anyway, so
        # no other node's loss can take the learner (and the weights since the last checkpoint) with it
        learner = backend.start_actor(Learner, setup.learner_spec, num_cpus=learner_cpus,
                                      num_gpus=learner_gpus,
                                      node_id=backend.node_id() if learner_gpus == 0 else None)
        if together:
            # the workers start their processes, import and build their envs while the learner builds
            pool = start_pool(wait=False)
        info.update(get(learner.info.remote()))
        frozen = _apply_transfer(learner, setup.transfer, cfg, get) if setup.transfer is not None else []
        if pool is None:
            pool = start_pool(wait=True)
        else:
            pool.wait_ready()  # workers.json is written here, with the learner's pid in it
    except BaseException:
        stop_actors(backend, learner, pool)  # do not leave actors behind on a shared cluster
        raise
    return Actors(learner, info, pool, frozen)


def _apply_transfer(learner: Any, transfer: TransferSource, cfg: ExperimentConfig, get) -> list[str]:
    """Send the transfer source's algorithm state to the learner; the names of the frozen tensors."""
    tr = cfg.transfer
    frozen = get(learner.load_pretrained.remote(transfer.algo_state, tuple(tr.freeze), tr.residual, tr.critic,
                                                tr.freeze_normalizer))
    log.info("transfer: started from %s (%s); %d frozen parameter tensors: %s",
             transfer.path, transfer.source_env, len(frozen), frozen)
    return frozen


def stop_actors(backend: Any, learner: Any, pool: WorkerPool | None) -> None:
    """Stop the workers and kill the learner (either may be None: not started)."""
    if pool is not None:
        pool.shutdown()
    if learner is not None:
        with contextlib.suppress(Exception):
            backend.kill(learner)


def learner_resources(cfg: ExperimentConfig, backend: Any) -> tuple[float, float]:
    """Learner CPU/GPU request; raise before any actor starts when the workers cannot fit."""
    res = backend.cluster_resources()
    cpus, gpus = float(res.get("CPU", 0.0)), float(res.get("GPU", 0.0))
    w = cfg.workers
    need = w.num_workers * w.cpus_per_worker
    if need > cpus + 1e-9:
        raise ValueError(
            f"workers.num_workers * workers.cpus_per_worker = {need:g} CPUs, but the Ray cluster has "
            f"{cpus:g}; lower workers.num_workers or workers.cpus_per_worker (fractions are allowed)"
        )
    check_nodes_hold_workers(backend.node_resources(), w.num_workers,
                             {"CPU": w.cpus_per_worker, **w.resources})
    # The learner gets a core of its own when there is one left; otherwise it shares (0 CPU request)
    # rather than leaving the run pending forever.
    learner_cpus = 1.0 if cpus - need >= 1.0 else 0.0
    learner_gpus = 0.0
    if cfg.train.device == "cuda":
        if gpus >= 1.0:
            learner_gpus = 1.0
        else:
            log.warning("train.device='cuda' but the Ray cluster has no GPU; the learner runs on CPU")
    return learner_cpus, learner_gpus


def write_workers_file(run_dir: Path, backend: Any, learner_info: dict, pool: WorkerPool) -> None:
    """``run_dir/workers.json``, replaced atomically: the learner's info (empty before it is in), the driver's
    node, the pool's restarts and workers."""
    learner = dict(learner_info)
    data = {"learner_pid": learner.get("pid"), "learner": learner, "driver_node_id": backend.node_id(),
            "restarts": pool.restarts, "workers": pool.describe()}
    tmp = run_dir / ".workers.json.tmp"
    tmp.write_text(json.dumps(data, indent=2))
    os.replace(tmp, run_dir / "workers.json")
