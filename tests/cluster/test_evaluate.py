"""cluster/runtime/evaluate.py as a whole: what the periodic and the command-line evaluations promise
(deterministic actions, distinct and repeatable episode starts, a seed stream of their own, the "climbed"
rule), on real Pendulum episodes and the learner's real weights."""

from __future__ import annotations

import numpy as np
import pytest

from cluster.config.loader import config_from_dict
from cluster.outputs import tags
from cluster.runtime import evaluate as ev
from cluster.runtime.factory import env_seed_base, env_spaces, learner_spec, make_algorithm

RAW = {"env": {"id": "Pendulum-v1", "max_episode_steps": 60},
       "algo": {"name": "trpo", "policy_net": {"hidden_sizes": [8]}, "value_net": {"hidden_sizes": [8]}},
       "workers": {"num_workers": 2, "envs_per_worker": 2}, "train": {"seed": 5}}


def _cfg_weights():
    cfg = config_from_dict(RAW)
    algo = make_algorithm(learner_spec(cfg, env_spaces(cfg.env.id, {})))
    return cfg, algo.policy_weights()


def _with_log_std(weights: dict, value: float) -> dict:
    key = next(k for k in weights if k.endswith("log_std"))
    return {**weights, key: np.full_like(weights[key], value)}


def test_evaluation_acts_with_the_policy_mean_whatever_its_std():
    cfg, weights = _cfg_weights()
    narrow = ev.evaluate_weights(cfg, _with_log_std(weights, -3.0), episodes=2)
    wide = ev.evaluate_weights(cfg, _with_log_std(weights, 1.5), episodes=2)
    assert narrow == wide


def _recorded_reset_seeds(monkeypatch) -> list:
    seeds: list = []
    make = ev._make_eval_env

    def recording(*args, **kwargs):
        env = make(*args, **kwargs)
        reset = env.reset

        def reset_and_record(*, seed=None, options=None):
            seeds.append(seed)
            return reset(seed=seed, options=options)

        env.reset = reset_and_record
        return env

    monkeypatch.setattr(ev, "_make_eval_env", recording)
    return seeds


def test_episodes_start_apart_and_an_evaluation_repeats_them(monkeypatch):
    cfg, weights = _cfg_weights()
    seeds = _recorded_reset_seeds(monkeypatch)
    policy = ev._policy_from_weights(cfg, weights)
    first, _ = ev.run_episodes(cfg, policy, 3, seed=100)
    again, _ = ev.run_episodes(cfg, policy, 3, seed=100)
    assert seeds == [100, 101, 102] * 2
    returns = [e["return"] for e in first]
    assert len(set(returns)) == 3  # three different starting states
    assert returns == [e["return"] for e in again]


def test_the_periodic_evaluation_draws_its_seeds_from_its_own_stream(monkeypatch):
    cfg, weights = _cfg_weights()
    seeds = _recorded_reset_seeds(monkeypatch)
    ev.evaluate_levels(cfg, weights, 2, [{}])
    start = ev.eval_seed(cfg.train.seed)
    assert seeds == [start, start + 1]
    envs = cfg.workers.num_workers * cfg.workers.envs_per_worker
    training = {env_seed_base(cfg.train.seed, r) + k for r in range(4) for k in range(envs)}
    assert not set(seeds) & training
    assert ev.eval_seed(cfg.train.seed + 1) != start  # a stream of the run's seed, not a constant


@pytest.mark.parametrize("successes, climbed", [((1.0, 0.5, 0.0), 10.0), ((1.0, 0.49, 0.0), 0.0),
                                                ((0.0, 0.0, 0.5), 20.0)])
def test_a_level_at_half_success_counts_as_climbed(successes, climbed):
    levels = [({"slope_deg": float(a)}, {"success": s, "return": 1.0}) for a, s in zip((0, 10, 20), successes,
                                                                                          strict=True)]
    out = ev.eval_scalars({"levels": levels, "mean": {"success": 0.0}}, "slope_deg")
    assert out[tags.EVAL_MAX_LEVEL_CLIMBED] == climbed
