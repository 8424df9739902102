"""No generator of a run replays an env's stream (Gymnasium seeds env k with the integer seed + k)."""

from __future__ import annotations

import numpy as np
from gymnasium.utils import seeding as gym_seeding

from algos import seeding
from algos.config import DDPGConfig, NetConfig, TRPOConfig
from algos.ddpg import DDPG
from algos.trpo import TRPO

LOW, HIGH = np.array([-1.0], np.float32), np.array([1.0], np.float32)
SMALL = NetConfig((8,))


def _first(rng: np.random.Generator) -> np.ndarray:
    return rng.bit_generator.state["state"]["state"]


def test_learner_generators_are_not_env_streams():
    seed = 17
    env_states = {_first(gym_seeding.np_random(seed + k)[0]) for k in range(8)}
    trpo = TRPO(3, 1, LOW, HIGH, TRPOConfig(policy_net=SMALL, value_net=SMALL), seed=seed)
    ddpg = DDPG(3, 1, LOW, HIGH, DDPGConfig(actor_net=SMALL, critic_net=SMALL, exploration_buffer="separate"),
                seed=seed)
    for pair in ((trpo.rng, trpo.act_rng), (ddpg.replay.rng, ddpg.replay_explore.rng)):
        states = {_first(r) for r in pair}
        assert not env_states & states and len(states) == 2  # and not each other's


def test_streams_are_distinct_and_reproducible():
    a = np.random.default_rng(seeding.stream(5, seeding.LEARNER, 0)).random(3)
    b = np.random.default_rng(seeding.stream(5, seeding.LEARNER, 0)).random(3)
    c = np.random.default_rng(seeding.stream(5, seeding.LEARNER, 1)).random(3)
    d = np.random.default_rng(seeding.stream(5, seeding.POLICY_NOISE)).random(3)
    assert np.array_equal(a, b) and not np.allclose(a, c) and not np.allclose(a, d)
    assert not np.allclose(a, np.random.default_rng(5).random(3))
