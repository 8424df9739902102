"""Named random streams, so that no two parts of a run draw the same numbers by accident.

Gymnasium seeds an env with ``reset(seed=s)`` exactly as ``numpy.random.default_rng(s)`` would
(``SeedSequence(s)``, an empty spawn key). Env k of worker i gets ``s = train.seed + i*K + k``, so any
other generator seeded with a small integer derived from ``train.seed`` (the learner's, a worker's
policy noise) would replay one env's stream. Every other generator is therefore built from
``SeedSequence(seed, spawn_key=(stream, *sub))``: the spawn key is mixed into the state, so these
streams are distinct from every env's and from each other (NumPy's documented way to split streams).

Every random stream of the project is named here; nothing else adds offsets to seeds.
"""

from __future__ import annotations

import numpy as np

#: A rollout worker's policy noise (TRPO's Gaussian actions).
POLICY_NOISE = 1
#: The learner: TRPO's minibatch / action generators, DDPG's replay samplers (sub-keys 0, 1, ...).
LEARNER = 2
#: A rollout worker after its n-th restart (sub-keys: worker index, n): envs, policy noise, exploration.
RESTART = 3
#: Exploration noise / chains of one env (sub-key: the env's index inside its worker).
EXPLORATION = 4
#: The uniform warm-up of a worker's exploration (one generator for all its envs).
WARMUP = 5
#: The env seeds of the r-th resume of a run (sub-key: r), for workers whose saved generators do
#: not come back (another worker or env count).
RESUME = 6
#: Deterministic evaluation episodes (the driver's ``eval/`` curves): far from any training env seed.
EVALUATION = 7
#: A curriculum that draws levels at random (terrain_levels' wrap-around, learning_progress's sampler).
CURRICULUM = 8


def stream(seed: int, key: int, *sub: int) -> np.random.SeedSequence:
    """``SeedSequence(seed, spawn_key=(key, *sub))``: give it to ``np.random.default_rng``."""
    return np.random.SeedSequence(int(seed), spawn_key=(int(key), *(int(s) for s in sub)))


def int_seed(seed: int, key: int, *sub: int) -> int:
    """A non-negative integer below 2**62 drawn from :func:`stream`, for APIs that only take an int
    (``env.reset(seed=...)``). Adding small offsets (episode e, env k) keeps it far from ``seed``."""
    return int(stream(seed, key, *sub).generate_state(1, np.uint64)[0] >> np.uint64(2))
