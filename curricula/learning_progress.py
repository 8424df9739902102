"""The learning-progress curriculum: continuous levels sampled where the competence changes, ALP-GMM.

After Portelas, Colas, Hofmann and Oudeyer, "Teacher algorithms for curriculum learning of Deep RL in
continuously parameterized environments" (CoRL 2019, arXiv:1910.07224), section 4 and algorithm 1.
The levels are ``base`` plus one value per option of ``ranges`` (e.g. ``slope_deg`` in [0, 45]); all
the arithmetic happens in the unit cube (each option mapped from [low, high] to [0, 1]), so that the
options weigh alike whatever their units.

1. Every env gets a freshly sampled level at every episode start: after one of its episodes is fed to
   ``update``, ``level_for(env)`` changes.
2. An episode's competence ``c`` is its success (0 or 1) or its progress (``statistic``), its
   parameters ``p`` the (normalised) values of its own ``level`` record. Its *absolute learning
   progress* is ``alp = |c - c_nn|``, with ``c_nn`` the competence of the nearest earlier episode in
   parameter space (the most recent one on a tie; 0 for the very first episode). Competence that rises
   or falls gives a large ALP; a mastered or hopeless region gives none.
3. The last ``history`` pairs ``(p, alp)`` are kept; every ``fit_every`` recorded episodes a Gaussian
   mixture is fitted to the rows ``[p, alp]`` with 1 to ``max_components`` components, keeping the
   one of lowest AIC (scikit-learn's ``GaussianMixture``, full covariances, seeded from the kind's
   generator).
4. Sampling: with probability ``random_fraction`` (and always before the first fit) uniformly in the
   cube; otherwise a component is picked with probability proportional to its mean ALP (the last
   coordinate of its mean) and ``p`` is drawn from its Gaussian marginal over the parameters, clipped
   to the cube. A mixture whose components all have mean ALP 0 samples uniformly.

The fitted mixture is kept as plain lists (weights, means, covariances), so that a checkpoint restores
it bit for bit and the next samples are the ones the saved run would have drawn.
"""

from __future__ import annotations

import copy
import itertools
import numbers
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from curricula.base import Curriculum, EpisodeRecord, check_env_index
from curricula.config import LearningProgressConfig
from curricula.episodes import check_update, competence, generator_from_state, new_generator


class LearningProgressCurriculum(Curriculum):
    """ALP-GMM over the continuous options of ``config.ranges``, each env sampling its own levels; see the
    module docstring. The config holds the ranges, the base options, the statistic and the mixture's
    settings; ``seed`` seeds the kind's generator (samples and mixture fits), whose state is in
    :meth:`state_dict`."""

    kind = "learning_progress"
    config_class = LearningProgressConfig
    per_env_keys = ("current",)

    def _setup(self, seed: int) -> None:
        config = self.config
        self._base = copy.deepcopy(config.base)  # the config's dicts are the caller's: nothing shared
        self._keys = list(config.ranges)
        self._low = np.array([config.ranges[k][0] for k in self._keys])
        self._high = np.array([config.ranges[k][1] for k in self._keys])
        if self.value_key in config.ranges:  # continuous values: the per-level statistics use 10 bins
            low, high = config.ranges[self.value_key]
            self.value_bin = (high - low) / 10
        self._rng = new_generator(seed)
        # -- 3. the history: a ring buffer of normalised params, competence and ALP
        size, dims = config.history, len(self._keys)
        self._params = np.zeros((size, dims))
        self._competence = np.zeros(size)
        self._alp = np.zeros(size)
        self._size = 0
        self._next = 0
        self.recorded = 0
        self.fits = 0
        self._mixture: dict[str, list] | None = None
        # -- 1. every env starts at a sampled level
        self._current = [self._sample() for _ in range(self.num_envs)]

    # -- levels and the unit cube

    def _to_level(self, u: np.ndarray | Sequence[float]) -> dict[str, Any]:
        level = copy.deepcopy(self._base)
        for k, key in enumerate(self._keys):
            low, high = float(self._low[k]), float(self._high[k])
            level[key] = min(max(low + float(u[k]) * (high - low), low), high)
        return level

    def _to_unit(self, level: dict[str, Any]) -> np.ndarray | None:
        """The normalised parameters of an episode's level, or None when it lacks one of the options."""
        values = [level.get(key) for key in self._keys]
        if not all(isinstance(v, numbers.Real) and not isinstance(v, bool) for v in values):
            return None
        u = (np.array(values, dtype=float) - self._low) / (self._high - self._low)
        return np.clip(u, 0.0, 1.0)

    def _ordered(self) -> np.ndarray:
        """Ring-buffer rows in chronological order (oldest first)."""
        if self._size < self.config.history:
            return np.arange(self._size)
        return (self._next + np.arange(self._size)) % self.config.history

    # -- 2. learning progress

    def _record(self, u: np.ndarray, c: float) -> None:
        alp = 0.0
        if self._size:
            order = self._ordered()
            distances = np.sum((self._params[order] - u) ** 2, axis=1)
            last_nearest = order[len(order) - 1 - int(np.argmin(distances[::-1]))]  # most recent on a tie
            alp = abs(c - float(self._competence[last_nearest]))
        self._params[self._next] = u
        self._competence[self._next] = c
        self._alp[self._next] = alp
        self._next = (self._next + 1) % self.config.history
        self._size = min(self._size + 1, self.config.history)
        self.recorded += 1

    # -- 3. the mixture

    def _fit(self) -> None:
        # Imported here, not at the top: scikit-learn (with SciPy) costs ~1.2 CPU-s to import, and every
        # process that builds a run (each rollout worker and the learner, via cluster.runtime.factory)
        # imports the curricula package, while only the driver's learning-progress curriculum ever fits a
        # mixture.
        from sklearn.exceptions import ConvergenceWarning
        from sklearn.mixture import GaussianMixture

        order = self._ordered()
        data = np.column_stack([self._params[order], self._alp[order]])
        random_state = int(self._rng.integers(2**31 - 1))
        best, best_aic = None, np.inf
        # Trap: a fit this small is slowed tenfold or more by BLAS / OpenMP threads when the driver's
        # machine is busy with rollout workers (threads spin waiting for cores); one thread is fastest.
        with warnings.catch_warnings(), threadpool_limits(limits=1):
            warnings.simplefilter("ignore", ConvergenceWarning)  # a few EM steps short is harmless here
            for n in range(1, min(self.config.max_components, len(data)) + 1):
                gmm = GaussianMixture(n_components=n, covariance_type="full", random_state=random_state)
                gmm.fit(data)
                aic = gmm.aic(data)
                if aic < best_aic:
                    best, best_aic = gmm, aic
        self._mixture = {"weights": best.weights_.tolist(), "means": best.means_.tolist(),
                         "covariances": best.covariances_.tolist()}
        self.fits += 1

    # -- 4. sampling

    def _sample(self) -> list[float]:
        dims = len(self._keys)
        explore = self._rng.random() < self.config.random_fraction
        if self._mixture is not None and not explore:
            means = np.array(self._mixture["means"])
            alps = np.clip(means[:, -1], 0.0, None)
            if alps.sum() > 0:
                k = int(self._rng.choice(len(alps), p=alps / alps.sum()))
                cov = np.array(self._mixture["covariances"][k])[:dims, :dims]
                u = self._rng.multivariate_normal(means[k, :dims], cov)
                return np.clip(u, 0.0, 1.0).tolist()
        return self._rng.random(dims).tolist()

    # -- the Curriculum interface

    def update(self, episodes: Sequence[EpisodeRecord], env_step: int) -> None:
        fits_due = self.recorded // self.config.fit_every
        finished = set()
        for episode in check_update(episodes, env_step, self.num_envs):
            finished.add(episode["env_id"])
            u = self._to_unit(episode["level"])
            if u is not None:  # an episode at a level without the sampled options says nothing
                self._record(u, competence(episode, self.config.statistic))
        if self.recorded // self.config.fit_every > fits_due:
            self._fit()  # once per update even when several fit_every periods passed in one batch
        for env_id in sorted(finished):
            self._current[env_id] = self._sample()

    def level_for(self, env_id: int) -> dict[str, Any]:
        check_env_index(env_id, self.num_envs)
        return self._to_level(self._current[env_id])

    def all_levels(self) -> list[dict[str, Any]]:
        """The ``2**d`` corners of the ranges (each with the ``base`` options)."""
        return [self._to_level(corner) for corner in itertools.product((0.0, 1.0), repeat=len(self._keys))]

    def eval_levels(self) -> list[dict[str, Any]]:
        """One option: 5 evenly spaced values from low to high; more: the corners and the centre."""
        if len(self._keys) == 1:
            return [self._to_level([u]) for u in (0.0, 0.25, 0.5, 0.75, 1.0)]
        return self.all_levels() + [self._to_level([0.5] * len(self._keys))]

    def metrics(self) -> dict[str, float]:
        alps = self._alp[: self._size]
        return {"mean_alp": float(alps.mean()) if self._size else 0.0,
                "components": float(len(self._mixture["weights"])) if self._mixture else 0.0,
                "fits": float(self.fits)}

    def state_dict(self) -> dict[str, Any]:
        order = self._ordered()
        return {"kind": self.kind, "num_envs": self.num_envs,
                "ranges": {k: [float(lo), float(hi)] for k, lo, hi in zip(self._keys, self._low, self._high,
                                                                          strict=True)},
                "current": copy.deepcopy(self._current),
                "history": {"params": self._params[order].tolist(),
                            "competence": self._competence[order].tolist(),
                            "alp": self._alp[order].tolist()},
                "recorded": self.recorded, "fits": self.fits, "mixture": copy.deepcopy(self._mixture),
                "rng": copy.deepcopy(self._rng.bit_generator.state)}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        state = self._check_state(state)
        ranges = {k: [float(lo), float(hi)] for k, lo, hi in zip(self._keys, self._low, self._high,
                                                                 strict=True)}
        if state["ranges"] != ranges:
            raise ValueError(f"state: saved with ranges {state['ranges']!r:.80}, the config has "
                             f"{ranges!r:.80}")
        history = state["history"]
        size = min(len(history["alp"]), self.config.history)  # a smaller history keeps the newest rows
        self._params[:] = 0.0
        self._competence[:] = 0.0
        self._alp[:] = 0.0
        if size:
            self._params[:size] = np.array(history["params"][-size:], dtype=float)
            self._competence[:size] = history["competence"][-size:]
            self._alp[:size] = history["alp"][-size:]
        self._size = size
        self._next = size % self.config.history
        self._current = [[float(x) for x in u] for u in state["current"]]
        self.recorded = int(state["recorded"])
        self.fits = int(state["fits"])
        self._mixture = state["mixture"]
        self._rng = generator_from_state(state["rng"])
