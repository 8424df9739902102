"""The errors the cluster side raises on purpose, in one leaf module every other module can import.

The CLI turns :class:`ConfigError`, :class:`CheckpointError` (and any other ``ValueError``) into one
line ``climb: error: ...`` with exit code 2; :class:`LearnerDiedError` and :class:`WorkersLostError`
into one line and exit code 1.
"""

from __future__ import annotations

__all__ = ["CheckpointError", "ConfigError", "LearnerDiedError", "LevelRejectedError", "WorkersLostError"]


class ConfigError(ValueError):
    """A configuration value is missing, unknown, of the wrong type or out of range.

    The message always starts with the dotted field name (``train.total_steps: ...``) so the CLI can
    print it as a single line.
    """


class LevelRejectedError(ConfigError):
    """An env refused a curriculum level while training (the run writes a checkpoint and stops).

    Levels are checked against the env before any actor starts (``cluster.runtime.factory.check_levels``),
    so this means a level the check could not foresee, e.g. one a scheduler computed during the run.
    """


class CheckpointError(RuntimeError):
    """A checkpoint is missing, truncated, foreign, from a newer format, or the state cannot be stored."""


class LearnerDiedError(RuntimeError):
    """The learner actor died; the message names the last checkpoint to resume from."""


class WorkersLostError(RuntimeError):
    """A rollout worker died more often than ``workers.max_restarts`` allows."""
