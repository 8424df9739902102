"""The terrain-levels curriculum: every env climbs its own ladder of levels.

After legged_gym's terrain curriculum (Rudin et al., "Learning to Walk in Minutes Using Massively
Parallel Deep Reinforcement Learning", CoRL 2021, arXiv:2109.11978, section 3.2) and Isaac Lab's
``terrain_levels``: each env keeps a level index, moved by its own episodes only.

1. Envs start spread evenly over the lowest ``initial_levels`` levels (env i at level
   ``i % initial_levels``: the envs of one worker are consecutive ids, so each worker gets a mix).
2. An episode counts only if its ``level`` record equals the env's current level: episodes that were
   already running when the env moved (stale ones) must not move it a second time.
3. Progress >= ``promote_progress`` (the level's own, given a list) or a success promotes the env by one,
   progress < ``demote_progress`` demotes it by one, never below the first level; in between it stays.
4. Promoted past the top, an env goes to a level drawn uniformly from all of them (the kind's own
   generator), so that a trained policy keeps seeing the easier ones and does not forget them.
5. With ``replay_fraction`` p > 0: after an update in which rule 2 counted an episode of an env above the
   first level, that env is handed, with probability p, a level drawn uniformly from those below its own
   until the next update (a level reaches the envs at their next resets and holds until changed, so a
   replay is all of the env's episodes of the next iteration). Replay episodes move nothing; the env then
   goes on at its own level. About p / (1 + p) of an env's iterations are replays. Envs that never pass
   the top (rule 4 never fires) thus still train on the easy levels. ``replay_first_fraction`` q sends a
   share q of the replays to the first level instead (the flat, which a uniform draw over many rungs
   rarely picks).

A checkpoint loads into a ladder with other levels (a resumed run that inserts rungs, e.g. a groove-depth
step between two slopes) when every env's saved level is one of the new ladder's: each env keeps its level.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from typing import Any

from curricula.base import Curriculum, EpisodeRecord, check_env_index
from curricula.config import TerrainLevelsConfig
from curricula.episodes import check_update, generator_from_state, new_generator, progress_of


class TerrainLevelsCurriculum(Curriculum):
    """A level index per env; see the module docstring for the rules. The config holds the levels and the
    promotion / demotion progress; ``seed`` seeds the generator of the wrap-around (rule 4) and the
    replays (rule 5), whose state is in :meth:`state_dict`."""

    kind = "terrain_levels"
    config_class = TerrainLevelsConfig
    per_env_keys = ("indices", "replay")

    def _setup(self, seed: int) -> None:
        num_envs = self.num_envs
        self._levels = copy.deepcopy(list(self.config.levels))
        self.indices = [i % self.config.initial_levels for i in range(num_envs)]  # rule 1
        self._rng = new_generator(seed)
        self.promotions = 0
        self.demotions = 0
        self.wraps = 0
        self.replay: list[int | None] = [None] * num_envs  # rule 5: the level index of a pending replay
        self.replays = 0

    def update(self, episodes: Sequence[EpisodeRecord], env_step: int) -> None:
        cfg = self.config
        promote = cfg.promotion_thresholds()
        top = len(self._levels) - 1
        counted: set[int] = set()
        for episode in check_update(episodes, env_step, self.num_envs):
            env_id = episode["env_id"]
            index = self.indices[env_id]
            pending = self.replay[env_id]
            if pending is not None and episode["level"] == self._levels[pending]:
                self.replay[env_id] = None  # rule 5: the replay ran
                continue
            if episode["level"] != self._levels[index]:
                continue  # rule 2
            counted.add(env_id)
            progress = progress_of(episode)
            if episode.get("success") or progress >= promote[index]:
                self.promotions += 1
                if index < top:
                    self.indices[env_id] = index + 1
                else:  # rule 4
                    self.wraps += 1
                    self.indices[env_id] = int(self._rng.integers(len(self._levels)))
            elif progress < cfg.demote_progress and index > 0:
                self.demotions += 1
                self.indices[env_id] = index - 1
            if pending is not None and pending >= self.indices[env_id]:
                self.replay[env_id] = None  # demoted to or below it: no longer a lower level
        if cfg.replay_fraction:  # rule 5, env_id order (a fixed order of draws)
            for env_id in sorted(counted):
                index = self.indices[env_id]
                if self.replay[env_id] is None and index > 0 and self._rng.random() < cfg.replay_fraction:
                    self.replays += 1
                    # no extra draw at replay_first_fraction 0: runs without it keep their streams
                    first = cfg.replay_first_fraction and self._rng.random() < cfg.replay_first_fraction
                    self.replay[env_id] = 0 if first else int(self._rng.integers(index))

    def level_for(self, env_id: int) -> dict[str, Any]:
        check_env_index(env_id, self.num_envs)
        replay = self.replay[env_id]
        return copy.deepcopy(self._levels[self.indices[env_id] if replay is None else replay])

    def all_levels(self) -> list[dict[str, Any]]:
        return copy.deepcopy(self._levels)

    def metrics(self) -> dict[str, float]:
        top = len(self._levels) - 1
        out = {"mean_level_index": sum(self.indices) / self.num_envs,
               "top_fraction": sum(i == top for i in self.indices) / self.num_envs,
               "wraps": float(self.wraps)}
        if self.config.replay_fraction:
            out["replays"] = float(self.replays)
        return out

    def state_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "num_envs": self.num_envs, "levels": copy.deepcopy(self._levels),
                "indices": list(self.indices), "rng": copy.deepcopy(self._rng.bit_generator.state),
                "promotions": self.promotions, "demotions": self.demotions, "wraps": self.wraps,
                "replay": [None if r is None else self._levels[r] for r in self.replay],
                "replays": self.replays}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        state = self._check_state(state)
        indices = [int(i) for i in state["indices"]]
        if state["levels"] != self._levels:  # rungs inserted or removed: each env keeps its level
            saved = [state["levels"][i] for i in indices]
            missing = [level for level in saved if level not in self._levels]
            if missing:
                raise ValueError(f"state: the saved level {missing[0]!r} of an env is not one of "
                                 f"the config's levels {self._levels!r:.200}")
            indices = [self._levels.index(level) for level in saved]
        self.indices = indices
        # a pending replay (rule 5) whose level the ladder lost is dropped; states before rule 5 have none
        replay = state.get("replay") or [None] * self.num_envs
        self.replay = [self._levels.index(r) if r in self._levels else None for r in replay]
        self.replays = int(state.get("replays", 0))
        self._rng = generator_from_state(state["rng"])
        self.promotions = int(state["promotions"])
        self.demotions = int(state["demotions"])
        self.wraps = int(state["wraps"])
