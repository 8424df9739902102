"""How the driver reaches its actors: through Ray, or in this process (for tests and debugging).

The driver loops, the worker pool and the run talk to actors only through a backend, so the same
loop code runs

* on Ray (:class:`RayBackend`): ``start_actor`` is ``ray.remote(cls).options(...).remote(...)``,
  ``get`` / ``wait`` / ``put`` are Ray's; or
* in-process (:class:`InlineBackend`): the plain classes run in the calling thread and every call
  finishes before ``.remote()`` returns. Nothing runs in parallel, so it is slow, but a test can drive
  a loop's ``step()`` with real workers, envs and learner and without a Ray cluster.

An actor handle offers what Ray's does: ``handle.method.remote(*args)`` and
``handle.method.options(num_returns=n).remote(*args)``; references given as top-level arguments are
resolved before the call (as Ray does).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import ray
from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy, PlacementGroupSchedulingStrategy

__all__ = ["InlineBackend", "PlacementGroupBackend", "RayBackend"]


class RayBackend:
    """The Ray of this process (``ray.init`` already called)."""

    def __init__(self) -> None:
        self.ray = ray
        self.exceptions = ray.exceptions
        self.actor_errors: tuple[type[BaseException], ...] = (ray.exceptions.RayActorError,)

    def start_actor(self, cls: type, *args: Any, max_restarts: int = 0, num_cpus: float = 1.0,
                    num_gpus: float = 0.0, resources: dict[str, float] | None = None,
                    spread: bool = False, node_id: str | None = None) -> Any:
        """``cls(*args)`` as an actor. ``max_task_retries=0``: a silent retry would run on a restarted,
        weightless actor (the pool re-synchronises it and resubmits instead).

        ``resources``: custom Ray resources it needs besides CPUs and GPUs. ``spread``: Ray's ``SPREAD``
        scheduling strategy (the actors started so go to the nodes in turn, as far as they have room; a
        restart after its node is lost goes to any node with room), else Ray's default strategy.
        ``node_id``: the node it should go to when that node has room (a soft node affinity: elsewhere
        when it has none); Ray's default would put an actor that asks for no CPU on any node.
        """
        options: dict[str, Any] = {"max_restarts": max_restarts, "max_task_retries": 0, "num_cpus": num_cpus,
                                   "num_gpus": num_gpus,
                                   "scheduling_strategy": self._strategy(spread, node_id)}
        if resources:
            options["resources"] = dict(resources)
        return self.ray.remote(cls).options(**options).remote(*args)

    def _strategy(self, spread: bool, node_id: str | None = None) -> Any:
        if node_id is not None:
            return NodeAffinitySchedulingStrategy(node_id, soft=True)
        return "SPREAD" if spread else "DEFAULT"

    def get(self, ref: Any, timeout: float | None = None) -> Any:
        return self.ray.get(ref, timeout=timeout)

    def wait(self, refs: Sequence[Any], num_returns: int = 1,
             timeout: float | None = None) -> tuple[list, list]:
        return self.ray.wait(list(refs), num_returns=num_returns, timeout=timeout)

    def put(self, value: Any) -> Any:
        return self.ray.put(value)

    def kill(self, actor: Any) -> None:
        self.ray.kill(actor, no_restart=True)

    def cluster_resources(self) -> dict[str, float]:
        return dict(self.ray.cluster_resources())

    def node_resources(self) -> list[dict[str, float]]:
        """The total resources of every live node (``CPU``, ``GPU``, custom ones)."""
        return [dict(node["Resources"]) for node in self.ray.nodes() if node.get("Alive")]

    def node_id(self) -> str | None:
        """The id of the node this process (the driver) runs on."""
        return self.ray.get_runtime_context().get_node_id()


class PlacementGroupBackend(RayBackend):
    """Ray, with every actor of the run in one placement group: what a run does as a Ray Tune trial
    (``cluster.runtime.sweep``), whose resources Tune reserved as that group before the trial started.

    ``bundles``: the group's bundles as the trial asked for them (``sweep.trial_bundles``: the learner's,
    then one per worker). The i-th actor started gets bundle i: the run starts the learner first and then
    the workers in order, and a restarted worker comes back in its own bundle. The run sees the bundles
    as its whole cluster (one node), so its resource checks and the learner's CPU request hold inside it;
    ``workers.placement`` became the group's strategy (``SPREAD`` or ``PACK``).
    """

    def __init__(self, placement_group: Any, bundles: Sequence[dict[str, float]]) -> None:
        super().__init__()
        self.placement_group, self.bundles = placement_group, [dict(b) for b in bundles]
        self._started = 0

    def _strategy(self, spread: bool, node_id: str | None = None) -> Any:
        index = self._started if self._started < len(self.bundles) else -1
        self._started += 1
        return PlacementGroupSchedulingStrategy(self.placement_group, placement_group_bundle_index=index,
                                                placement_group_capture_child_tasks=True)

    def cluster_resources(self) -> dict[str, float]:
        total: dict[str, float] = {}
        for bundle in self.bundles:
            for name, amount in bundle.items():
                total[name] = total.get(name, 0.0) + float(amount)
        return total

    def node_resources(self) -> list[dict[str, float]]:
        return [self.cluster_resources()]


# -- in-process --------------------------------------------------------------------------------------


class _Never(Exception):
    """Stands for Ray's actor errors, which an in-process actor never raises."""


class _Exceptions:
    RayActorError = ActorUnavailableError = GetTimeoutError = ObjectLostError = _Never


class _Ref:
    """A finished call: its value, or the exception it raised (re-raised by ``get``)."""

    __slots__ = ("error", "value")

    def __init__(self, value: Any = None, error: BaseException | None = None) -> None:
        self.value, self.error = value, error


def _resolve(arg: Any) -> Any:
    if isinstance(arg, _Ref):
        if arg.error is not None:
            raise arg.error
        return arg.value
    return arg


class _Method:
    def __init__(self, bound: Any, num_returns: int = 1) -> None:
        self._bound, self._num_returns = bound, num_returns

    def options(self, num_returns: int = 1) -> _Method:
        return _Method(self._bound, num_returns)

    def remote(self, *args: Any, **kwargs: Any) -> _Ref | list[_Ref]:
        try:
            value = self._bound(*map(_resolve, args), **{k: _resolve(v) for k, v in kwargs.items()})
        except Exception as err:  # noqa: BLE001 - delivered by get(), as Ray delivers a task's error
            return _Ref(error=err) if self._num_returns == 1 else [_Ref(error=err)] * self._num_returns
        if self._num_returns == 1:
            return _Ref(value)
        return [_Ref(v) for v in value]


class _Handle:
    def __init__(self, instance: Any) -> None:
        self._instance = instance

    def __getattr__(self, name: str) -> _Method:
        return _Method(getattr(self._instance, name))


class InlineBackend:
    """Actors as plain objects in this process; every call has finished when ``.remote()`` returns.

    ``cpus``: what :meth:`cluster_resources` reports (the run checks that the workers fit).
    """

    exceptions = _Exceptions
    actor_errors: tuple[type[BaseException], ...] = ()

    def __init__(self, cpus: float = 64.0) -> None:
        self.cpus = float(cpus)

    def start_actor(self, cls: type, *args: Any, max_restarts: int = 0, num_cpus: float = 1.0,
                    num_gpus: float = 0.0, resources: dict[str, float] | None = None,
                    spread: bool = False, node_id: str | None = None) -> _Handle:
        return _Handle(cls(*args))

    def get(self, ref: Any, timeout: float | None = None) -> Any:
        if isinstance(ref, list):
            return [_resolve(r) for r in ref]
        return _resolve(ref)

    def wait(self, refs: Sequence[Any], num_returns: int = 1,
             timeout: float | None = None) -> tuple[list, list]:
        refs = list(refs)
        return refs[:num_returns], refs[num_returns:]

    def put(self, value: Any) -> _Ref:
        return _Ref(value)

    def kill(self, actor: Any) -> None:
        close = getattr(actor._instance, "close", None)
        if callable(close):
            close()

    def cluster_resources(self) -> dict[str, float]:
        return {"CPU": self.cpus}

    def node_resources(self) -> list[dict[str, float]]:
        """One node: this process."""
        return [self.cluster_resources()]

    def node_id(self) -> str | None:
        return None
