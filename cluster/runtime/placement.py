"""Where a run's actors fit: how many workers the nodes of a Ray cluster hold, the check that refuses a run
they cannot hold (before any actor starts: Ray would leave such a worker pending forever), and the worker
count of a resume onto a smaller cluster.
"""

from __future__ import annotations

import dataclasses
import logging
from typing import Any

from cluster.config import registry

__all__ = ["check_nodes_hold_workers", "workers_for_resume", "workers_that_fit"]

log = logging.getLogger(__name__)


def workers_that_fit(nodes: list[dict[str, float]], request: dict[str, float]) -> int:
    """How many actors that each need ``request`` (``{"CPU": 1.0, "rollout": 1.0}``) the nodes hold in all,
    with ``nodes`` the total resources of each node (an actor lives on one node)."""
    fit = 0
    for node in nodes:
        fit += min(int(float(node.get(name, 0.0)) / amount + 1e-9) for name, amount in request.items())
    return fit


def workers_for_resume(cfg: Any, nodes: list[dict[str, float]]) -> Any:
    """``cfg`` with as many rollout workers as the cluster's ``nodes`` hold, for a resume onto a smaller
    cluster (a lost node, a spot instance gone): at most ``workers.num_workers``, at least one, and for the
    synchronous loop a count whose envs split ``train.steps_per_iteration`` evenly. The batch size stays
    (each env collects more steps); a line says what changed. ``cfg`` itself when everything fits."""
    w = cfg.workers
    fit = min(w.num_workers, workers_that_fit(nodes, {"CPU": w.cpus_per_worker, **w.resources}))
    if fit >= w.num_workers or fit < 1:
        return cfg  # all fit, or none: the run's own check says why
    n, batch = fit, cfg.train.steps_per_iteration
    while registry.entry(cfg.algo.name).loop_class.on_policy and batch % (n * w.envs_per_worker) and n > 1:
        n -= 1
    log.warning("resuming on a smaller cluster: it holds %d of the run's %d rollout workers; continuing with "
                "%d (%d envs; the batch stays %d steps); the curriculum's envs continue the levels of the "
                "first ones", fit, w.num_workers, n, n * w.envs_per_worker, batch)
    return dataclasses.replace(cfg, workers=dataclasses.replace(w, num_workers=n))


def check_nodes_hold_workers(nodes: list[dict[str, float]], num_workers: int,
                             request: dict[str, float]) -> None:
    """Raise ``ValueError`` unless the nodes hold ``num_workers`` actors that each need ``request``.

    Ray never places an actor that fits no node: without this check such a run would wait forever.
    """
    fit = workers_that_fit(nodes, request)
    if fit >= num_workers:
        return
    asked = ", ".join(f"{k}: {v:g}" for k, v in request.items())
    have = "; ".join(", ".join(f"{k}: {float(n.get(k, 0.0)):g}" for k in request) for n in nodes)
    raise ValueError(
        f"workers.num_workers: {num_workers} workers that each need {{{asked}}} (workers.cpus_per_worker, "
        f"workers.resources), but the Ray cluster's {len(nodes)} node(s) hold only {fit} of them (per node: "
        f"{have or 'no node'}); lower the request or add nodes"
    )
