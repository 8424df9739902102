"""The one interface every learning algorithm implements, so that nothing outside it asks which it is.

The cluster code (learner actor, driver, transfer, evaluation) only ever talks to an algorithm
through :class:`Algorithm`; which algorithm a run uses is named once, in ``cluster.config.registry``.
A new algorithm is one module in ``algos/`` with a class that satisfies this protocol, plus one
registry line. Its class usually subclasses :class:`algos.learner.ActorCriticLearner` (as DDPG does, and
TRPO and PPO through ``algos.actor_critic.GaussianActorCritic``), which holds what every algorithm here
shares (constructor checks, observation normalizer, ``modules``, frozen layers, the skeleton of
``load_pretrained``, ``state_io_sizes``), so that its module holds only its own maths and state.

Order of calls made by the learner::

    algo = Cls(obs_dim, act_dim, action_low, action_high, config, device=..., seed=...)
    algo.load_pretrained(...)                  optional, before the first update (transfer)
    repeat:
        metrics = algo.update(batch, defer=True)   the policy part; deferrable work is kept back
        weights = algo.policy_weights()            broadcast to the rollout workers
        metrics = algo.finish_update()             the kept-back part ({} when there was none)
    algo.state_dict(include_replay=...) / algo.load_state_dict(state)   checkpoints

Worker side: ``Cls.worker_policy(...)`` builds the light policy copy a rollout worker acts with
(no value net, optimizers or replay); ``policy.load_weights(algo.policy_weights())`` fills it.

An algorithm never logs: ``update`` / ``finish_update`` return a flat ``{name: float}`` dict that the
driver writes under ``losses/`` (and counters such as the buffer size under ``learner/``).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class WorkerPolicy(Protocol):
    """What a rollout worker acts with (``algos.policy``): actions from observations, weights in."""

    def sample(self, obs: np.ndarray, deterministic: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """(N, D) raw observations -> (executed actions (N, A) in the box, raw actions (N, A))."""

    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        """(N, D) raw observations -> (N, A) actions in the box."""

    def load_weights(self, weights: dict[str, np.ndarray]) -> None:
        """Load what :meth:`Algorithm.policy_weights` returned (strict: shapes must match)."""

    def seed(self, seed: int | np.random.SeedSequence) -> None:
        """Reseed the policy's own noise generator."""


@runtime_checkable
class Algorithm(Protocol):
    """A learner-side algorithm (TRPO, DDPG, ...).

    Class attributes:
        policy_root: name of the policy network in :attr:`modules` (``"pi"``, ``"actor"``): the
            first part of every transfer layer name of the policy (``pi.net.trunk``).
        value_root: name of the value function / critic in :attr:`modules` (``"vf"``, ``"critic"``).
        net_fields: the config fields that shape those two networks (``("policy_net", "value_net")``),
            named in transfer errors when a checkpoint's hidden sizes differ.
        on_policy: True when every sample must come from the current weights: the driver then runs
            the synchronous loop, splits each batch evenly over the envs and refuses exploration
            strategies (:meth:`check_exploration`).
    """

    policy_root: ClassVar[str]
    value_root: ClassVar[str]
    net_fields: ClassVar[tuple[str, str]]
    on_policy: ClassVar[bool]

    # -- the run's data ------------------------------------------------------------------------
    def update(self, batch: Any, defer: bool = False) -> dict[str, float]:
        """Learn from one batch (``algos.storage.TransitionBatch``, arrays (T, N, ...)).

        ``defer``: work that the next policy weights do not depend on (TRPO's value fit) may be
        kept for :meth:`finish_update`, so that it runs while the workers collect.
        """

    def finish_update(self) -> dict[str, float]:
        """Run what :meth:`update` deferred; ``{}`` when nothing is pending (algorithms without
        deferrable work return ``{}`` always)."""

    def policy_weights(self) -> dict[str, np.ndarray]:
        """Actor parameters and observation statistics, as NumPy arrays (see ``algos.policy``)."""

    # -- checkpoints ---------------------------------------------------------------------------
    def state_dict(self, include_replay: bool = True) -> dict[str, Any]:
        """Everything needed to resume exactly; ``include_replay=False`` leaves out replay data
        (algorithms without a replay buffer ignore it)."""

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore :meth:`state_dict` (a transfer's residual head and frozen names included)."""

    # -- transfer (thesis 4.9) -----------------------------------------------------------------
    def load_pretrained(self, source: Any, freeze: Iterable[str] = (), residual: bool = False,
                        load_critic: bool = True, freeze_normalizer: bool | None = None) -> list[str]:
        """Start from another run's state (a path or a loaded state), freeze the named layers;
        returns the frozen parameter names. ``load_critic``: the value function / critic too."""

    def frozen_parameters(self) -> list[str]:
        """Names (``policy_root.…`` / ``value_root.…``) of the parameters no update changes."""

    @staticmethod
    def state_io_sizes(algo_state: Mapping[str, Any]) -> tuple[int, int]:
        """``(obs_dim, act_dim)`` a saved :meth:`state_dict` was built for (read from its shapes)."""

    # -- construction helpers used outside the learner -----------------------------------------
    @classmethod
    def worker_policy(cls, obs_dim: int, act_dim: int, action_low: np.ndarray, action_high: np.ndarray,
                      config: Any, residual: bool = False, seed: int = 0) -> WorkerPolicy:
        """The rollout worker's policy copy, built from the config alone; ``residual``: with the
        transfer's residual head, as the learner's policy has after ``transfer.residual``."""

    @staticmethod
    def check_exploration(config: Any, exploration: Any) -> None:
        """Raise ``ValueError("field: ...")`` when ``exploration`` (``algos.config``'s exploration
        config) cannot work with this algorithm's ``config``; the field is dotted from the top of the
        experiment (``exploration.kind``, ``algo.exploration_buffer``)."""
