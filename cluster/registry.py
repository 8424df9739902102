"""Which algorithms exist: one entry each, naming its config class, algorithm class and driver loop.

This is the only place in cluster/ that knows an algorithm by name. Everything else asks the entry
(``registry.entry(cfg.algo.name)``) or the algorithm itself through the protocol in
:mod:`algos.base` (worker policy, transfer layer names, sizes of a saved state, exploration rules).
Adding an algorithm: a module in algos/ whose class implements ``algos.base.Algorithm``, and one
line in :data:`ALGORITHMS` (with the loop that suits it: synchronous for on-policy algorithms,
asynchronous for off-policy ones).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from algos.config import DDPGConfig, PPOConfig, TRPOConfig
from algos.ddpg import DDPG
from algos.ppo import PPO
from algos.trpo import TRPO
from cluster.loops import AsyncLoop, SyncLoop

__all__ = ["ALGORITHMS", "DEFAULT", "AlgorithmEntry", "entry", "name_of_state"]


@dataclass(frozen=True)
class AlgorithmEntry:
    """One algorithm as the cluster side sees it.

    Attributes:
        config_class: its config dataclass (the ``algo`` section's fields besides ``name``).
        algorithm_class: the learner-side class (``algos.base.Algorithm``); its class attributes name the
            transfer roots and its class methods build the worker policy.
        loop_class: the driver loop that runs it (``cluster.loops``).
    """

    config_class: type
    algorithm_class: type
    loop_class: type

    def __post_init__(self) -> None:
        if self.algorithm_class.on_policy != self.loop_class.on_policy:
            raise TypeError(f"{self.loop_class.__name__} does not suit {self.algorithm_class.__name__} "
                            f"(on_policy {self.loop_class.on_policy} vs {self.algorithm_class.on_policy})")

    @property
    def roots(self) -> tuple[str, str]:
        """``(policy_root, value_root)``: the first part of every transfer layer name."""
        return self.algorithm_class.policy_root, self.algorithm_class.value_root


ALGORITHMS: dict[str, AlgorithmEntry] = {
    "trpo": AlgorithmEntry(TRPOConfig, TRPO, SyncLoop),
    "ddpg": AlgorithmEntry(DDPGConfig, DDPG, AsyncLoop),
    "ppo": AlgorithmEntry(PPOConfig, PPO, SyncLoop),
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
