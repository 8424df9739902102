"""One frozen, documented config dataclass per curriculum kind (the ``curriculum.<kind>`` sub-sections).

Each field is documented by the string literal under it (docs/config.md is generated from them).
Values are checked in ``__post_init__``; a message starts with the field name
(``window: 0 is outside [1, inf)``) and the config loader puts the section in front
(``curriculum.threshold.window: ...``). Levels are env reset-options dicts; whether the env accepts
them is checked before any actor starts (``Curriculum.all_levels`` against one env).

This package depends on nothing else of the project, so the few checks it needs are its own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

__all__ = ["FixedConfig", "LearningProgressConfig", "ScheduleConfig", "TerrainLevelsConfig",
           "ThresholdConfig"]

#: The thesis' slopes (section 4.8's course and the 45 degrees it never reached), as levels.
SLOPES = tuple({"slope_deg": float(d)} for d in (0, 9, 18, 27, 36, 45))
STATISTICS = ("success", "progress")


def _fraction(name: str, value: Any, allow_none: bool = False) -> None:
    if value is None and allow_none:
        return
    number = not isinstance(value, bool) and isinstance(value, int | float)
    if not number or math.isnan(value) or not 0 <= value <= 1:
        raise ValueError(f"{name}: {value!r} is outside [0, 1]")


def _at_least(name: str, value: Any, low: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f"{name}: {value!r} is not an integer")
    if value < low:
        raise ValueError(f"{name}: {value!r} is outside [{low}, inf)")


def _levels(name: str, levels: Any) -> tuple[dict[str, Any], ...]:
    if not isinstance(levels, list | tuple) or not levels:
        raise ValueError(f"{name}: {levels!r} must be a non-empty list of levels (env reset-options dicts)")
    for i, level in enumerate(levels):
        if not isinstance(level, dict) or not all(isinstance(k, str) for k in level):
            raise ValueError(f"{name}[{i}]: {level!r} is not a level (a mapping of env reset options)")
    return tuple(dict(level) for level in levels)


def _statistic(value: Any) -> None:
    if value not in STATISTICS:
        raise ValueError(f"statistic: {value!r} is not one of {', '.join(map(repr, STATISTICS))}")


@dataclass(frozen=True)
class FixedConfig:
    """``fixed``: every env always gets the same level."""

    level: dict[str, Any] = field(default_factory=dict)
    """The reset options every env gets, e.g. ``{slope_deg: 9.0}``; ``{}`` keeps the env's own course."""

    def __post_init__(self) -> None:
        _levels("level", [self.level])


@dataclass(frozen=True)
class ThresholdConfig:
    """``threshold``: one level for all envs, from an ordered list; advance when a statistic of the last
    ``window`` episodes at the current level reaches ``promote``, step back when it falls below
    ``demote``."""

    levels: tuple[dict[str, Any], ...] = SLOPES
    """The levels, easiest first, e.g. ``[{slope_deg: 0}, {slope_deg: 9}, ...]`` (default: slopes 0, 9, 18,
    27, 36 and 45 degrees on the env's course)."""
    statistic: str = "progress"
    """What is compared with the thresholds: ``success`` (the fraction of episodes that reached the top)
    or ``progress`` (the mean of each episode's furthest distance as a fraction of the course)."""
    window: int = 50
    """Episodes at the current level that the statistic is taken over (all envs together), >= 1."""
    promote: float = 0.5
    """Advance to the next level when the statistic reaches this, in [0, 1]."""
    demote: float | None = None
    """Step back to the previous level when the statistic falls below this, in [0, 1] and below
    ``promote``; ``null``: never step back."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "levels", _levels("levels", self.levels))
        _statistic(self.statistic)
        _at_least("window", self.window, 1)
        _fraction("promote", self.promote)
        _fraction("demote", self.demote, allow_none=True)
        if self.demote is not None and self.demote >= self.promote:
            raise ValueError(f"demote: {self.demote!r} must be below promote = {self.promote!r}")


@dataclass(frozen=True)
class TerrainLevelsConfig:
    """``terrain_levels``: every env keeps its own level (legged_gym's terrain curriculum, Rudin et al.
    2021): promoted after an episode that got farther than ``promote_progress`` of the course, demoted
    after one that fell short of ``demote_progress``; an env promoted past the top level goes to a
    random level, so that the easier ones are not forgotten."""

    levels: tuple[dict[str, Any], ...] = SLOPES
    """The levels, easiest first (default: slopes 0, 9, 18, 27, 36 and 45 degrees)."""
    promote_progress: float | tuple[float, ...] = 0.8
    """Promote an env whose episode reached this fraction of the course (or succeeded), in [0, 1]; or a
    list of one such fraction per level (e.g. half the course on gentle slopes, past the top edge, about
    0.8 of a climb course, on steep ones)."""
    demote_progress: float = 0.2
    """Demote an env whose episode fell short of this fraction of the course, in [0, 1], below
    ``promote_progress`` (below every level's, given a list)."""
    initial_levels: int = 1
    """Envs start spread evenly over the lowest this many levels (1: all at the first), >= 1 and at most
    the number of levels."""
    replay_fraction: float = 0.0
    """The probability, in [0, 1), that an env whose episodes at its own level were counted in an update
    spends the next iteration at a random lower level: a replay, which moves no env, so that envs that never
    pass the top level still revisit the easy ones (0: never; about p / (1 + p) of the iterations)."""
    replay_first_fraction: float = 0.0
    """The share of replays, in [0, 1], that go to the first level rather than to one drawn uniformly below
    the env's own: with many rungs a uniform replay comes back to the first (the flat) rarely, and a policy
    busy with steep slopes forgets it (0: uniform; 1: every replay is the first level)."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "levels", _levels("levels", self.levels))
        if isinstance(self.promote_progress, list | tuple):
            object.__setattr__(self, "promote_progress", tuple(self.promote_progress))
            if len(self.promote_progress) != len(self.levels):
                raise ValueError(f"promote_progress: {len(self.promote_progress)} values for "
                                 f"{len(self.levels)} levels (give one fraction, or one per level)")
            for i, value in enumerate(self.promote_progress):
                _fraction(f"promote_progress[{i}]", value)
        else:
            _fraction("promote_progress", self.promote_progress)
        _fraction("replay_fraction", self.replay_fraction)
        _fraction("replay_first_fraction", self.replay_first_fraction)
        if self.replay_fraction == 1:
            raise ValueError("replay_fraction: 1 is outside [0, 1) (all episodes replays: no env would move)")
        _fraction("demote_progress", self.demote_progress)
        if self.demote_progress >= min(self.promotion_thresholds()):
            raise ValueError(f"demote_progress: {self.demote_progress!r} must be below promote_progress = "
                             f"{self.promote_progress!r}")
        _at_least("initial_levels", self.initial_levels, 1)
        if self.initial_levels > len(self.levels):
            raise ValueError(f"initial_levels: {self.initial_levels} is outside [1, {len(self.levels)}] "
                             f"(the number of levels)")

    def promotion_thresholds(self) -> tuple[float, ...]:
        """``promote_progress`` as one fraction per level."""
        if isinstance(self.promote_progress, tuple):
            return self.promote_progress
        return (float(self.promote_progress),) * len(self.levels)


@dataclass(frozen=True)
class ScheduleConfig:
    """``schedule``: the level is a function of the run's env steps, the same for every env."""

    steps: tuple[int, ...] = (0,)
    """Env steps at which each level starts, increasing, the first 0."""
    levels: tuple[dict[str, Any], ...] = ({},)
    """One level per entry of ``steps``."""
    interpolate: bool = False
    """Between two steps, interpolate the numeric options that both levels set (e.g. ``slope_deg``)
    linearly; false: each level holds until the next step."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "levels", _levels("levels", self.levels))
        if not isinstance(self.steps, list | tuple):
            raise ValueError(f"steps: {self.steps!r} must be a list of env steps")
        steps = tuple(self.steps)
        object.__setattr__(self, "steps", steps)
        if len(steps) != len(self.levels):
            raise ValueError(f"steps: {len(steps)} entries but levels has {len(self.levels)}")
        for i, s in enumerate(steps):
            _at_least(f"steps[{i}]", s, 0)
        if steps[0] != 0 or any(b <= a for a, b in zip(steps, steps[1:], strict=False)):
            raise ValueError(f"steps: {list(steps)!r} must start at 0 and increase")
        if not isinstance(self.interpolate, bool):
            raise ValueError(f"interpolate: {self.interpolate!r} is not a bool (true or false)")


@dataclass(frozen=True)
class LearningProgressConfig:
    """``learning_progress``: continuous levels sampled where the absolute learning progress is high, after
    ALP-GMM (Portelas et al., CoRL 2019): a Gaussian mixture is fitted to (level, |progress change|) pairs
    and each new level comes from a component chosen in proportion to its mean progress change."""

    ranges: dict[str, tuple[float, float]] = field(default_factory=lambda: {"slope_deg": (0.0, 45.0)})
    """The continuous reset options to sample and their ``[low, high]`` ranges, e.g. ``{slope_deg: [0, 45],
    friction: [0.5, 1.5]}``."""
    base: dict[str, Any] = field(default_factory=dict)
    """Options added unchanged to every sampled level (e.g. ``{course: grooved-18}``)."""
    statistic: str = "progress"
    """The competence an episode is scored by: ``success`` (0 or 1) or ``progress`` (fraction of the
    course)."""
    fit_every: int = 50
    """Episodes between two fits of the mixture, >= 1."""
    history: int = 1000
    """The last this many (level, learning progress) pairs are fitted, >= 10."""
    random_fraction: float = 0.2
    """Fraction of levels drawn uniformly from the ranges (exploration, and all of them until the first
    fit), in [0, 1]."""
    max_components: int = 5
    """The mixture has 1 to this many components (chosen by the lowest AIC at each fit), >= 1."""

    def __post_init__(self) -> None:
        if not isinstance(self.ranges, dict) or not self.ranges:
            raise ValueError(f"ranges: {self.ranges!r} must name at least one option with its [low, high]")
        ranges = {}
        for key, bounds in self.ranges.items():
            if not isinstance(key, str) or not key:
                raise ValueError(f"ranges: {key!r} is not an option name")
            if not isinstance(bounds, list | tuple) or len(bounds) != 2:
                raise ValueError(f"ranges.{key}: {bounds!r} must be [low, high]")
            if not all(isinstance(b, int | float) and not isinstance(b, bool) for b in bounds):
                raise ValueError(f"ranges.{key}: {list(bounds)!r} must be two numbers [low, high]")
            low, high = (float(b) for b in bounds)
            if not (math.isfinite(low) and math.isfinite(high) and low < high):
                raise ValueError(f"ranges.{key}: {list(bounds)!r} must be finite with low < high")
            ranges[key] = (low, high)
        object.__setattr__(self, "ranges", ranges)
        if not isinstance(self.base, dict) or not all(isinstance(k, str) for k in self.base):
            raise ValueError(f"base: {self.base!r} is not a mapping of env reset options")
        object.__setattr__(self, "base", dict(self.base))
        overlap = set(self.base) & set(ranges)
        if overlap:
            raise ValueError(f"base: {sorted(overlap)} are also sampled (ranges); name each option once")
        _statistic(self.statistic)
        _at_least("fit_every", self.fit_every, 1)
        _at_least("history", self.history, 10)
        _fraction("random_fraction", self.random_fraction)
        _at_least("max_components", self.max_components, 1)
