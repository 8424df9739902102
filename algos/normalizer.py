"""Running mean / variance of observations (or returns), mergeable across workers.

The statistics use the parallel-variance combination of Chan, Golub and LeVeque (1979, "Updating
formulae and a pairwise algorithm for computing sample variances"): two summaries
``(mean_a, var_a, n_a)`` and ``(mean_b, var_b, n_b)`` combine to

    n     = n_a + n_b
    delta = mean_b - mean_a
    mean  = mean_a + delta * n_b / n
    M2    = var_a * n_a + var_b * n_b + delta^2 * n_a * n_b / n
    var   = M2 / n

so merging the summaries of K workers gives exactly the statistics of the pooled data (up to the
tiny ``epsilon`` pseudo-count that keeps the initial variance defined), independent of order.

All statistics are float64 NumPy; :meth:`normalize` returns float32.
"""

from __future__ import annotations

import numpy as np


class RunningMeanStd:
    """Running mean/variance over the leading axis of batches of shape (B, *shape).

    Args:
        shape: shape of one sample, e.g. (D,) for observations or () for scalars.
        clip: normalized values are clipped to [-clip, clip] (None: no clipping).
        epsilon: initial pseudo-count (with mean 0, var 1), avoids dividing by zero before the
            first update; also added to the variance under the square root.

    Attributes:
        frozen: when True, :meth:`update` leaves the statistics as they are (frozen-layer transfer keeps
            the source run's statistics, so a frozen layer sees its inputs normalized as in training).
            Part of the state; :meth:`merge` is not affected.
    """

    def __init__(self, shape: tuple[int, ...] = (), clip: float | None = 10.0, epsilon: float = 1e-4) -> None:
        if clip is not None and not clip > 0:
            raise ValueError(f"clip={clip!r} must be > 0 or None")
        if not epsilon > 0:
            raise ValueError(f"epsilon={epsilon!r} must be > 0")
        self.shape = tuple(int(s) for s in shape)
        self.clip = None if clip is None else float(clip)
        self.epsilon = float(epsilon)
        self.mean = np.zeros(self.shape, dtype=np.float64)
        self.var = np.ones(self.shape, dtype=np.float64)
        self.count = float(epsilon)
        self.frozen = False

    # -- statistics ---------------------------------------------------------------------------

    def update(self, x: np.ndarray) -> None:
        """Add a batch (B, *shape). Non-finite rows are ignored (they would poison the stats).

        Does nothing while :attr:`frozen`.
        """
        if self.frozen:
            return
        x = np.asarray(x, dtype=np.float64)
        if x.shape[1:] != self.shape:
            x = x.reshape((-1, *self.shape))
        if x.size == 0:
            return
        finite = np.isfinite(x).reshape(x.shape[0], -1).all(axis=1)
        x = x[finite]
        if x.shape[0] == 0:
            return
        self.merge(x.mean(axis=0), x.var(axis=0), float(x.shape[0]))

    def merge(self, mean: np.ndarray, var: np.ndarray, count: float) -> None:
        """Merge another summary (e.g. a worker's) into this one (Chan et al. 1979)."""
        mean = np.asarray(mean, dtype=np.float64).reshape(self.shape)
        var = np.asarray(var, dtype=np.float64).reshape(self.shape)
        count = float(count)
        if count <= 0:
            return
        total = self.count + count
        delta = mean - self.mean
        new_mean = self.mean + delta * (count / total)
        m2 = self.var * self.count + var * count + delta**2 * (self.count * count / total)
        self.mean, self.var, self.count = new_mean, m2 / total, total

    def merge_from(self, other: RunningMeanStd) -> None:
        """Merge another normalizer's statistics into this one."""
        self.merge(other.mean, other.var, other.count)

    @property
    def std(self) -> np.ndarray:
        """sqrt(var + epsilon), shape ``shape``."""
        return np.sqrt(self.var + self.epsilon)

    # -- use ----------------------------------------------------------------------------------

    def normalize(self, x: np.ndarray) -> np.ndarray:
        """(x - mean) / std, clipped, as float32; any leading batch axes."""
        y = (np.asarray(x, dtype=np.float64) - self.mean) / self.std
        if self.clip is not None:
            y = np.clip(y, -self.clip, self.clip)
        return y.astype(np.float32)

    def denormalize(self, y: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`normalize` (without the clipping), float32."""
        return (np.asarray(y, dtype=np.float64) * self.std + self.mean).astype(np.float32)

    # -- state --------------------------------------------------------------------------------

    def state_dict(self) -> dict[str, np.ndarray]:
        """Copies of mean, var, count and frozen (the scalars as 0-d arrays, so the dict is all-numpy)."""
        return {"mean": self.mean.copy(), "var": self.var.copy(), "count": np.asarray(self.count),
                "frozen": np.asarray(self.frozen)}

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        """Restore from :meth:`state_dict`; the shape must match (a state without ``frozen``: not frozen)."""
        mean = np.asarray(state["mean"], dtype=np.float64)
        if mean.shape != self.shape:
            raise ValueError(f"normalizer mean shape {mean.shape} != expected {self.shape}")
        self.mean = mean.copy()
        self.var = np.asarray(state["var"], dtype=np.float64).reshape(self.shape).copy()
        self.count = float(np.asarray(state["count"]))
        self.frozen = bool(np.asarray(state.get("frozen", False)))
