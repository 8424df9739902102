"""Reading episode records and keeping random generators, shared by the curriculum kinds.

A leaf module: the kinds import it, it imports nothing of theirs. What it reads from a record is
documented at :data:`curricula.base.EpisodeRecord`; a record is checked when it is handed to
``update`` so that a malformed one fails in the driver, naming its index, not later in a statistic.
"""

from __future__ import annotations

import copy
import math
import numbers
from collections.abc import Sequence
from typing import Any

import numpy as np

from curricula.base import EpisodeRecord

__all__ = ["check_update", "competence", "generator_from_state", "new_generator", "progress_of"]


def check_update(episodes: Any, env_step: Any, num_envs: int) -> Sequence[EpisodeRecord]:
    """Validate the arguments of ``Curriculum.update``: a list of records, each with an ``env_id`` in
    ``[0, num_envs)``, a ``level`` dict (the reset options it ran at) and, if any, a numeric
    ``progress``; ``env_step >= 0``. Everything is checked before a kind reads anything, so a bad batch
    changes nothing.

    Raises:
        ValueError: naming ``episodes``, ``episodes[i].<key>`` or ``env_step``.
    """
    if isinstance(env_step, bool) or not isinstance(env_step, numbers.Integral) or env_step < 0:
        raise ValueError(f"env_step: {env_step!r} is outside [0, inf)")
    if not isinstance(episodes, list | tuple):
        raise ValueError(f"episodes: {episodes!r:.80} must be a list of episode records (dicts)")
    for i, episode in enumerate(episodes):
        if not isinstance(episode, dict):
            raise ValueError(f"episodes[{i}]: {episode!r:.80} is not an episode record (a dict)")
        env_id = episode.get("env_id")
        if isinstance(env_id, bool) or not isinstance(env_id, numbers.Integral) or not 0 <= env_id < num_envs:
            raise ValueError(f"episodes[{i}].env_id: {env_id!r} is outside [0, {num_envs})")
        if not isinstance(episode.get("level"), dict):
            raise ValueError(f"episodes[{i}].level: {episode.get('level')!r:.80} is not a level "
                             f"(the reset-options dict the episode ran at)")
        progress = episode.get("progress")
        if progress is not None and not _fraction_like(progress):
            raise ValueError(f"episodes[{i}].progress: {progress!r:.80} is not a fraction of the course")
    return episodes


def _fraction_like(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool) and not math.isnan(value)


def progress_of(episode: EpisodeRecord) -> float:
    """The episode's ``progress`` clipped to [0, 1] (a float sum may overshoot 1 by a rounding error);
    for an env that reports none (not a climb env), 1.0 after a success and 0.0 otherwise."""
    progress = episode.get("progress")
    if progress is None:
        return 1.0 if episode.get("success") else 0.0
    return min(max(float(progress), 0.0), 1.0)


def competence(episode: EpisodeRecord, statistic: str) -> float:
    """The episode's score under ``statistic``: ``success`` (1.0 or 0.0) or ``progress``
    (:func:`progress_of`)."""
    if statistic == "success":
        return 1.0 if episode.get("success") else 0.0
    return progress_of(episode)


def new_generator(seed: int) -> np.random.Generator:
    """The kind's own generator. ``seed`` is already a named stream of the run (``cluster.runtime.factory``
    passes ``algos.seeding.int_seed(train.seed, CURRICULUM)``), so it is used as it is."""
    return np.random.Generator(np.random.PCG64(int(seed)))


def generator_from_state(state: dict[str, Any]) -> np.random.Generator:
    """Rebuild a generator from ``rng.bit_generator.state`` (a plain dict of ints and strings)."""
    rng = np.random.Generator(np.random.PCG64())
    rng.bit_generator.state = copy.deepcopy(state)
    return rng
