"""What a run counts: env steps, iterations, updates, episodes, worker restarts, unstable resets, resumes and
wall time, in one :class:`Counters` that the checkpoints carry and a resumed run continues.

The loops (``cluster.runtime.loops``) count iterations and updates; :meth:`Counters.count` adds what the
accepted samples bring (their env steps, finished episodes and unstable resets). Nothing here imports Ray.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

__all__ = ["Counters"]


@dataclass
class Counters:
    """Everything the driver counts; checkpointed and continued on resume."""

    iteration: int = 0
    total_steps: int = 0
    episodes: int = 0
    updates: int = 0
    worker_restarts: int = 0
    unstable_resets: int = 0
    resumes: int = 0
    wall_time: float = 0.0

    def count(self, metas: list[dict]) -> list[dict]:
        """Count the accepted samples' (their ``metas``) steps, episodes and unstable resets; returns their
        episodes."""
        episodes = [ep for m in metas for ep in m["episodes"]]
        self.total_steps += sum(int(m["steps"]) for m in metas)
        self.episodes += len(episodes)
        self.unstable_resets += sum(int(m["unstable_resets"]) for m in metas)
        return episodes

    def to_dict(self) -> dict[str, float]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> Counters:
        known = {k: d[k] for k in asdict(cls()) if k in d}
        c = cls(**known)
        c.wall_time = float(c.wall_time)
        for k in asdict(c):
            if k != "wall_time":
                setattr(c, k, int(getattr(c, k)))
        return c
