"""The one small abstract base of the curriculum concept.

A curriculum turns episode statistics into difficulty levels. A *level* is exactly an env
reset-options dict (``{"slope_deg": 18.0}``, ``{"course": "multi_slope"}``): the rollout worker
passes it to ``env.reset(options=level)`` at the next episode start, so changing difficulty never
rebuilds an environment process. Curricula are pure Python (no torch, no Ray) so they can be tested
in milliseconds and checkpointed as plain containers.

The curriculum-learning idea follows Bengio et al., "Curriculum Learning" (ICML 2009); the thesis
(section 4.8) builds the schedule into one course of increasingly steep slopes instead.
"""

from __future__ import annotations

import abc
from typing import Any


class Curriculum(abc.ABC):
    """Episode statistics in, per-env reset-options dicts out.

    The driver calls, once per iteration::

        curriculum.update(episode_stats)          # list of dicts, one per finished episode
        levels = curriculum.levels(num_envs)      # list of reset-options dicts, one per env
        tb.scalar(tags.CURRICULUM_LEVEL, curriculum.level_value, step)

    Subclasses implement :meth:`update`, :meth:`level_for`, :attr:`level_value`,
    :meth:`state_dict` and :meth:`load_state_dict`; :meth:`levels` comes for free.
    ``state_dict()`` must return only plain containers (dict, list, str, int, float, bool, None) so
    that checkpoints load with ``torch.load(weights_only=True)``.
    """

    @abc.abstractmethod
    def update(self, episode_stats: list[dict[str, Any]]) -> None:
        """Feed finished episodes: dicts with at least ``return``, ``length``, ``success``,
        ``max_height``, ``max_distance`` (see algos.collector)."""

    @abc.abstractmethod
    def level_for(self, env_index: int) -> dict[str, Any]:
        """Reset-options dict for environment ``env_index`` (0 <= env_index); a fresh dict each call."""

    def levels(self, num_envs: int) -> list[dict[str, Any]]:
        """``[level_for(i) for i in range(num_envs)]``."""
        if not isinstance(num_envs, int) or isinstance(num_envs, bool) or num_envs < 1:
            raise ValueError(f"num_envs: {num_envs!r} is outside [1, inf)")
        return [self.level_for(i) for i in range(num_envs)]

    @property
    @abc.abstractmethod
    def level_value(self) -> float:
        """One scalar that summarises the current difficulty (logged as ``curriculum/level``)."""

    @abc.abstractmethod
    def state_dict(self) -> dict[str, Any]:
        """Plain-container state for checkpoints."""

    @abc.abstractmethod
    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` returned."""


def check_env_index(env_index: Any) -> int:
    """Validate an env index for :meth:`Curriculum.level_for` (shared by implementations)."""
    if not isinstance(env_index, int) or isinstance(env_index, bool) or env_index < 0:
        raise ValueError(f"env_index: {env_index!r} is outside [0, inf)")
    return env_index
