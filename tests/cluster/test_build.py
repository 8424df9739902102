"""cluster.runtime.factory: the one place that turns a config into objects."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from cluster.config.loader import config_from_dict
from cluster.errors import ConfigError
from cluster.runtime import factory as build
from cluster.runtime.evaluate import eval_seed, evaluate_weights

SMALL = {"hidden_sizes": [8]}
TINY_TRPO = {"env": {"id": "Hopper-v5", "max_episode_steps": 20},
             "algo": {"name": "trpo", "policy_net": SMALL, "value_net": SMALL}}


def test_env_factory_is_picklable_and_applies_the_time_limit():
    factory = pickle.loads(pickle.dumps(build.EnvFactory("Hopper-v5", {}, max_episode_steps=7)))
    env = factory()
    env.reset(seed=0)
    steps = 0
    while True:
        steps += 1
        _, _, terminated, truncated, _ = env.step(np.zeros(3))
        if terminated or truncated:
            break
    env.close()
    assert steps <= 7


def test_env_seeds_of_a_resume_come_from_a_named_stream():
    assert build.env_seed_base(5, 0) == 5
    bases = {build.env_seed_base(5, r) for r in range(1, 4)}
    assert len(bases) == 3 and all(b > 2**40 for b in bases)  # far from every fresh run's env seeds
    assert eval_seed(5) not in bases and eval_seed(5) != eval_seed(6)


def test_an_exploration_that_does_not_fit_the_action_space_is_a_config_error():
    cfg = config_from_dict({"env": {"id": "Pendulum-v1"}, "algo": {"name": "ddpg"},
                            "exploration": {"kind": "polyrl"}})
    with pytest.raises(ConfigError, match=r"exploration.kind: 'polyrl' does not fit .*1-dimensional"):
        build.check_spaces(cfg, build.env_spaces("Pendulum-v1", {}))


def test_env_spaces_build_one_env_per_process_and_kwargs(monkeypatch):
    """The CLI's check, prepare and a transfer ask for the same spaces: one MuJoCo compile, not three."""
    built = []
    monkeypatch.setattr(build, "_SPACES", {})  # what earlier tests of this process asked for
    real = build.EnvFactory.__call__
    monkeypatch.setattr(build.EnvFactory, "__call__", lambda self: built.append(self.env_id) or real(self))
    kwargs = {"course": "grooved-18", "stall_steps": 90}
    first = build.env_spaces("climb/AntGroovedSlope-v0", kwargs)
    first[2][:] = 99.0  # the caller's arrays are its own
    again = build.env_spaces("climb/AntGroovedSlope-v0", dict(reversed(kwargs.items())))
    assert built == ["climb/AntGroovedSlope-v0"] and again[:2] == first[:2] and again[2].max() < 99
    build.env_spaces("climb/AntGroovedSlope-v0", {**kwargs, "stall_steps": 91})  # other kwargs: built anew
    assert len(built) == 2


def test_learner_spec_is_filled_from_the_config_with_overrides():
    cfg = config_from_dict(TINY_TRPO)
    spaces = build.env_spaces("Hopper-v5", {})
    spec = build.learner_spec(cfg, spaces, device="cpu", seed=3)
    assert (spec.algo, spec.obs_dim, spec.act_dim, spec.seed) == ("trpo", 11, 3, 3)
    assert spec.action_low == (-1.0, -1.0, -1.0) and spec.algo_config is cfg.algo.config


def test_worker_policy_from_residual_weights_has_the_residual_head():
    """Evaluating a transferred run (its policy has the residual head) must load its weights."""
    cfg = config_from_dict(TINY_TRPO)
    spaces = build.env_spaces("Hopper-v5", {})
    algo = build.make_algorithm(build.learner_spec(cfg, spaces))
    algo.load_pretrained(algo.state_dict(), freeze=["pi.net.trunk"], residual=True)
    weights = algo.policy_weights()
    policy = build.make_worker_policy("trpo", cfg.algo.config, spaces, weights=weights)
    obs = np.random.default_rng(0).standard_normal((4, 11)).astype(np.float32)
    np.testing.assert_allclose(policy.act(obs, deterministic=True), algo.act(obs, deterministic=True),
                               atol=1e-6)
    stats = evaluate_weights(cfg, weights, episodes=2)
    assert stats["length"] <= 20 and np.isfinite(stats["return"])
