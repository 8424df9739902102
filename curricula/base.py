"""The one small abstract base of the curriculum concept.

A curriculum turns episode records into difficulty levels. A *level* is exactly an env
reset-options dict (``{"slope_deg": 18.0}``, ``{"course": "multi-slope"}``): the rollout worker
passes it to ``env.reset(options=level)`` at the next episode start, so changing difficulty never
rebuilds an environment process. Curricula are pure Python (no torch, no Ray) so they can be tested
in milliseconds and checkpointed as plain containers.

The curriculum-learning idea follows Bengio et al., "Curriculum Learning" (ICML 2009); the thesis
(section 4.8) builds the schedule into one course of increasingly steep slopes instead.
"""

from __future__ import annotations

import abc
import copy
import numbers
from collections.abc import Sequence
from typing import Any

__all__ = ["VALUE_KEY", "Curriculum", "EpisodeRecord", "check_env_index", "level_names", "level_value"]

#: The level option a level is summarised by unless the config names another (``curriculum.value_key``):
#: the slope, so that the curves, the per-level statistics and the progress bar show slopes.
VALUE_KEY = "slope_deg"

#: One finished episode as the driver hands it over: a dict with at least ``env_id`` (the global env id,
#: ``worker_index * envs_per_worker + k``), ``level`` (the reset options it ran at), ``return``,
#: ``length``, ``success`` and, for the climb envs, ``progress`` (the furthest distance reached as a
#: fraction of the course, in [0, 1]), ``max_height`` and ``max_distance``.
EpisodeRecord = dict[str, Any]


def level_value(level: dict[str, Any], key: str) -> float:
    """The number a level is summarised by (``level[key]``, e.g. its slope), 0.0 when absent or not a
    number."""
    value = level.get(key, 0.0)
    if isinstance(value, numbers.Real) and not isinstance(value, bool):
        return float(value)
    return 0.0


def _option_text(value: Any) -> str:
    """An option's value as a plain tag part: ``0.2``, a range ``0.1-0.3``, a name of ``[A-Za-z0-9.-]``."""
    if isinstance(value, numbers.Real) and not isinstance(value, bool):
        return f"{value:g}"
    if isinstance(value, (list, tuple)):
        return "-".join(_option_text(v) for v in value)
    return "".join(ch if ch.isalnum() or ch in ".-" else "-" for ch in str(value))


def level_names(levels: Sequence[dict[str, Any]], key: str) -> list[str]:
    """A name per level, for tags and reports: its value (``36``, the ``key`` option as ``{:g}``), and where
    other levels of ``levels`` share that value, the options in which they differ, each as ``_KEY_VALUE``
    (``36_groove_depth_0.2`` next to ``36``; a range ``36_groove_depth_0.2-0.3``), so that two rungs of one
    slope get curves of their own under plain tag parts (no ``,`` or ``=``). Equal levels get equal names.
    Runs written before 2026-12-25 name them ``36,groove_depth=0.2``."""
    values = [level_value(level, key) for level in levels]
    missing = object()
    names = []
    for level, value in zip(levels, values, strict=True):
        group = [other for other, v in zip(levels, values, strict=True) if v == value]
        differing = sorted({k for other in group for k in other if k != key
                            and len({repr(o.get(k, missing)) for o in group}) > 1})
        suffix = "".join(f"_{k}_{_option_text(level[k])}" for k in differing if k in level)
        names.append(f"{value:g}{suffix}")
    return names


class Curriculum(abc.ABC):
    """Episode records in, one reset-options dict per env out.

    Built knowing the number of envs. The driver calls::

        curriculum.all_levels()                       # before any actor starts: every level is checked
        repeat:                                       #   against the env
            curriculum.update(episodes, env_step)     # the episodes that finished, the run's env steps
            levels = curriculum.levels()              # one dict per env, env_id order
        curriculum.eval_levels()                      # the levels the deterministic evaluations run at
        curriculum.state_dict() / load_state_dict()   # checkpoints: the round trip is exact

    A kind is a subclass that names its ``kind`` and its ``config_class`` and implements :meth:`_setup`,
    :meth:`update`, :meth:`level_for`, :meth:`all_levels`, :meth:`state_dict` and :meth:`load_state_dict`.
    The constructor is this class's: it checks the arguments, keeps ``config``, ``num_envs`` and
    ``value_key``, then calls :meth:`_setup` for the kind's own state. :meth:`levels`,
    :meth:`eval_levels` (all levels), :meth:`values` and :meth:`metrics` (none) come for free.
    ``state_dict()`` must return only plain containers (dict, list, str, int, float, bool, None) so that
    checkpoints load with ``torch.load(weights_only=True)``, and ``level_for`` must hand out a fresh copy
    every call.

    Args:
        config: the kind's config dataclass (an instance of ``config_class``).
        num_envs: the run's total number of envs (``num_workers * envs_per_worker``).
        value_key: the level key that :meth:`values` reads (``slope_deg``: the curves show slopes).
        seed: seeds the kinds that draw levels at random (each keeps its generator in its state); the
            others ignore it.
    """

    #: The kind's name: ``curriculum.kind`` in a config, and the ``kind`` of its state dicts.
    kind = "base"
    #: The kind's config dataclass (``curricula.config``; the ``curriculum.<kind>`` sub-section of a config).
    #: A config of another class is refused; ``object`` takes any.
    config_class: type = object
    #: Width of the bins that the per-level statistics (``curricula.stats``) group level values into;
    #: 0 for curricula whose levels are a short list of exact values.
    value_bin = 0.0
    #: The keys of the state that hold one entry per env, in env order. A state saved for another env count
    #: (a resume on a smaller or larger cluster) loads with env j taking saved env ``j mod N``'s entries;
    #: a kind whose level is the same for every env has none.
    per_env_keys: tuple[str, ...] = ()

    def __init__(self, config: Any, num_envs: int, value_key: str = VALUE_KEY, seed: int = 0) -> None:
        if not isinstance(config, self.config_class):
            raise ValueError(f"{self.kind}: {config!r:.60} is not a {self.config_class.__name__}")
        if not isinstance(num_envs, int) or isinstance(num_envs, bool) or num_envs < 1:
            raise ValueError(f"num_envs: {num_envs!r} is outside [1, inf)")
        if not isinstance(value_key, str) or not value_key:
            raise ValueError(f"value_key: {value_key!r} must be a non-empty string")
        self.config = config
        self.num_envs = num_envs
        self.value_key = value_key
        self._setup(seed)

    @abc.abstractmethod
    def _setup(self, seed: int) -> None:
        """Build the kind's own state from ``self.config`` (``num_envs`` and ``value_key`` are set);
        ``seed`` seeds its generator, if it draws at random."""

    @abc.abstractmethod
    def update(self, episodes: Sequence[EpisodeRecord], env_step: int) -> None:
        """Feed the episodes that finished since the last call; ``env_step`` is the run's total so far."""

    @abc.abstractmethod
    def level_for(self, env_id: int) -> dict[str, Any]:
        """Reset options for env ``env_id`` (0 <= env_id < num_envs); a fresh dict each call."""

    @abc.abstractmethod
    def all_levels(self) -> list[dict[str, Any]]:
        """Every level this curriculum can hand out (for a continuous range: its corners), so that the
        config can be checked against the env before any actor starts."""

    def levels(self) -> list[dict[str, Any]]:
        """``[level_for(i) for i in range(num_envs)]``."""
        return [self.level_for(i) for i in range(self.num_envs)]

    def eval_levels(self) -> list[dict[str, Any]]:
        """The levels the deterministic evaluations run at (default: :meth:`all_levels`)."""
        return self.all_levels()

    def values(self) -> list[float]:
        """The value (``value_key``) of every env's current level, env_id order."""
        return [level_value(level, self.value_key) for level in self.levels()]

    def metrics(self) -> dict[str, float]:
        """Scalars of the kind's own state (logged under ``curriculum/``); the driver adds the level
        mean / min / max and the per-level success itself."""
        return {}

    @abc.abstractmethod
    def state_dict(self) -> dict[str, Any]:
        """Plain-container state for checkpoints."""

    @abc.abstractmethod
    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` returned."""

    def _check_state(self, state: Any) -> dict[str, Any]:
        if not isinstance(state, dict) or state.get("kind") != self.kind:
            raise ValueError(f"state: {state!r:.80} is not a {type(self).__name__} state dict "
                             f"(kind must be {self.kind!r})")
        state = copy.deepcopy(state)
        saved = state.get("num_envs", self.num_envs)
        if self.per_env_keys and saved != self.num_envs:
            for key in self.per_env_keys:
                if state.get(key) is not None:
                    state[key] = _refit(state[key], key, saved, self.num_envs)
            state["num_envs"] = self.num_envs
        return state


def _refit(entries: Any, key: str, saved: int, num_envs: int) -> list:
    """Per-env ``entries`` saved for ``saved`` envs, for ``num_envs``: env j takes entry j mod saved."""
    if not isinstance(entries, list) or len(entries) != saved:
        held = len(entries) if isinstance(entries, list) else "no"
        raise ValueError(f"state: {key!r} holds {held} entries for the {saved} envs it was saved for")
    return [entries[j % saved] for j in range(num_envs)]


def check_env_index(env_id: Any, num_envs: int) -> int:
    """Validate an env id for :meth:`Curriculum.level_for` (shared by implementations)."""
    if not isinstance(env_id, int) or isinstance(env_id, bool) or not 0 <= env_id < num_envs:
        raise ValueError(f"env_id: {env_id!r} is outside [0, {num_envs})")
    return env_id
