"""Which algorithms exist: one entry each, naming its config class, algorithm class and driver loop.

This is the only place in cluster/ that knows an algorithm by name. Everything else asks the entry
(``registry.entry(cfg.algo.name)``) or the algorithm itself through the protocol in
:mod:`algos.base` (worker policy, transfer layer names, sizes of a saved state, exploration rules).
Adding an algorithm: a module in algos/ whose class implements ``algos.base.Algorithm``, and one
line in :data:`ALGORITHMS` (with the loop that suits it: synchronous for on-policy algorithms,
asynchronous for off-policy ones).
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from algos.config import DDPGConfig, PPOConfig, TRPOConfig

__all__ = ["ALGORITHMS", "DEFAULT", "AlgorithmEntry", "entry", "name_of_state"]


def _load(path: str) -> type:
    """``"algos.trpo:TRPO"`` -> the class (its module imported now)."""
    module, _, name = path.partition(":")
    return getattr(importlib.import_module(module), name)


@dataclass(frozen=True)
class AlgorithmEntry:
    """One algorithm as the cluster side sees it.

    The algorithm and its loop are named by ``"module:Class"`` and imported when first asked for, so that
    reading and checking a config (which needs only the config class) loads neither torch nor Ray: a typo in
    a key is reported in a fraction of a second.

    Attributes:
        config_class: its config dataclass (the ``algo`` section's fields besides ``name``).
        algorithm: ``"module:Class"`` of the learner-side class (``algos.base.Algorithm``).
        loop: ``"module:Class"`` of the driver loop that runs it (``cluster.runtime.loops``).
    """

    config_class: type
    algorithm: str
    loop: str

    @property
    def algorithm_class(self) -> type:
        """The learner-side class; its class attributes name the transfer roots and its class methods build
        the worker policy."""
        return _load(self.algorithm)

    @property
    def loop_class(self) -> type:
        """The driver loop class."""
        return _load(self.loop)

    def check(self) -> None:
        """Raise ``TypeError`` when the loop does not suit the algorithm (on-policy or not)."""
        algo, loop = self.algorithm_class, self.loop_class
        if algo.on_policy != loop.on_policy:
            raise TypeError(f"{loop.__name__} does not suit {algo.__name__} "
                            f"(on_policy {loop.on_policy} vs {algo.on_policy})")

    @property
    def roots(self) -> tuple[str, str]:
        """``(policy_root, value_root)``: the first part of every transfer layer name."""
        return self.algorithm_class.policy_root, self.algorithm_class.value_root


ALGORITHMS: dict[str, AlgorithmEntry] = {
    "trpo": AlgorithmEntry(TRPOConfig, "algos.trpo:TRPO", "cluster.runtime.loops:SyncLoop"),
    "ddpg": AlgorithmEntry(DDPGConfig, "algos.ddpg:DDPG", "cluster.runtime.loops:AsyncLoop"),
    "ppo": AlgorithmEntry(PPOConfig, "algos.ppo:PPO", "cluster.runtime.loops:SyncLoop"),
}
"""Algorithm name (``algo.name`` in a config) -> its entry."""

DEFAULT = "trpo"
"""``algo.name`` when a config leaves it out."""


def entry(name: str) -> AlgorithmEntry:
    """The entry of ``name``; ``ValueError("algo.name: ...")`` naming the known ones otherwise."""
    try:
        return ALGORITHMS[name]
    except (KeyError, TypeError):
        raise ValueError(f"algo.name: {name!r} is not one of {', '.join(map(repr, ALGORITHMS))}") from None


def name_of_state(algo_state: Mapping[str, Any]) -> str | None:
    """Which algorithm a saved ``state_dict()`` belongs to, by its two network roots (None: unknown)."""
    for name, e in ALGORITHMS.items():
        if all(root in algo_state for root in e.roots):
            return name
    return None
