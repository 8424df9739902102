"""TRPO: trust region respected, exact resume, worker policy parity, and real learning."""

from __future__ import annotations

import copy
import dataclasses
import io
import math

import gymnasium as gym
import numpy as np
import pytest
import torch

from algos.collector import Collector
from algos.config import ExplorationConfig, NetConfig, TRPOConfig
from algos.exploration import make_exploration
from algos.networks import gaussian_kl
from algos.trpo import TRPO

torch.set_num_threads(1)

SMALL = TRPOConfig(policy_net=NetConfig((32, 32)), value_net=NetConfig((32, 32)), value_epochs=2)


def _setup(env_id="Pendulum-v1", cfg=SMALL, seed=0, n_env=2, **make_kw):
    env = gym.make(env_id, **make_kw)
    algo = TRPO(
        env.observation_space.shape[0],
        env.action_space.shape[0],
        env.action_space.low,
        env.action_space.high,
        cfg,
        seed=seed,
    )
    col = Collector([lambda: gym.make(env_id, **make_kw)] * n_env, algo.make_policy(), seed=seed)
    return algo, col


def _mean_kl(pi_old, pi_new, obs_n):
    with torch.no_grad():
        m0, s0 = pi_old(obs_n)
        m1, s1 = pi_new(obs_n)
        return float(gaussian_kl(m0, s0, m1, s1).mean())


def test_update_respects_trust_region_and_reports_metrics():
    algo, col = _setup()
    for _ in range(3):
        col.set_weights(algo.policy_weights())
        batch, _ = col.collect(256)
        pi_old = copy.deepcopy(algo.pi)
        norm_before = copy.deepcopy(algo.obs_norm)
        m = algo.update(batch)
        obs_n = torch.as_tensor(norm_before.normalize(batch.obs.reshape(-1, 3)))
        kl = _mean_kl(pi_old, algo.pi, obs_n)
        assert kl <= SMALL.max_kl * (1 + 1e-5)
        assert kl == pytest.approx(m["kl"], rel=1e-4, abs=1e-7)
        for key in (
            "kl",
            "entropy",
            "surrogate_gain",
            "linesearch_steps",
            "value_loss",
            "explained_variance",
        ):
            assert key in m and np.isfinite(m[key])
        assert m["step_accepted"] == 1.0 and m["surrogate_gain"] > 0 and 1 <= m["linesearch_steps"] <= 10
    assert algo.iterations == 3 and algo.total_steps == 3 * 512


def test_line_search_backs_off_when_the_quadratic_model_overshoots():
    """With a large trust region the quadratic KL model is inaccurate: the full step is rejected at
    least once (deterministic with these seeds) and every accepted step satisfies both conditions."""
    cfg = TRPOConfig(
        policy_net=NetConfig((32,)),
        value_net=NetConfig((32,)),
        value_epochs=1,
        max_kl=1.0,
        line_search_backtrack=0.5,
    )
    algo, col = _setup(cfg=cfg)
    steps = []
    for _ in range(3):
        col.set_weights(algo.policy_weights())
        batch, _ = col.collect(200)
        pi_old = copy.deepcopy(algo.pi)
        obs_n = torch.as_tensor(algo.obs_norm.normalize(batch.obs.reshape(-1, 3)))
        m = algo.update(batch)
        assert _mean_kl(pi_old, algo.pi, obs_n) <= 1.0
        if m["step_accepted"]:
            assert m["surrogate_gain"] > 0
        else:  # rejected: parameters restored bitwise
            assert all(
                torch.equal(a, b) for a, b in zip(pi_old.parameters(), algo.pi.parameters(), strict=True)
            )
        steps.append(m["linesearch_steps"])
    assert max(steps) > 1, steps


def test_observation_stats_used_for_update_are_collection_stats():
    """Old log-probs equal the behaviour policy's: the normalizer changes only after the update."""
    algo, col = _setup()
    batch, _ = col.collect(64)
    before = algo.obs_norm.state_dict()
    algo.update(batch)
    after = algo.obs_norm.state_dict()
    assert after["count"] > before["count"]
    flat = batch.obs.reshape(-1, 3)
    # The update merged exactly this batch into the initial stats (mean 0 with pseudo-count 1e-4).
    assert np.allclose(after["mean"], flat.mean(0) * (len(flat) / (len(flat) + 1e-4)), atol=1e-4)


def test_state_dict_resumes_exactly_through_weights_only_checkpoint():
    a, col = _setup(seed=3)
    batch1, _ = col.collect(128)
    a.update(batch1)
    buf = io.BytesIO()
    torch.save(a.state_dict(), buf)
    buf.seek(0)
    state = torch.load(buf, weights_only=True)
    b, _ = _setup(seed=99)  # different init and generators, overwritten by the state
    b.load_state_dict(state)
    col.set_weights(a.policy_weights())
    batch2, _ = col.collect(128)
    ma, mb = a.update(batch2), b.update(batch2)
    for pa, pb in zip(a.modules.parameters(), b.modules.parameters(), strict=True):
        assert torch.equal(pa, pb)
    assert ma == mb
    assert np.array_equal(a.act(batch2.obs[0]), b.act(batch2.obs[0]))


def test_deferred_value_fit_is_bitwise_the_sequential_update():
    """update(defer=True) + finish_update() later == update(): the driver's overlap is exact."""
    seq, col = _setup(seed=5)
    dfr, _ = _setup(seed=5)
    batches = []
    for _ in range(3):
        col.set_weights(seq.policy_weights())
        batches.append(col.collect(64)[0])
    for i, batch in enumerate(batches):
        m_seq = seq.update(batch)
        m_dfr = dfr.update(batch, defer=True)
        assert "value_loss" not in m_dfr and m_dfr == {k: v for k, v in m_seq.items() if k != "value_loss"}
        # the next collection's weights are final before the value fit runs
        for k, v in seq.policy_weights().items():
            assert np.array_equal(v, dfr.policy_weights()[k]), k
        if i == 0:
            assert dfr.finish_update() == {"value_loss": m_seq["value_loss"]}
            assert dfr.finish_update() == {}  # nothing pending any more
        # i >= 1: the next update (or state_dict) finishes the pending fit itself
    state = dfr.state_dict()
    for pa, pb in zip(seq.modules.parameters(), dfr.modules.parameters(), strict=True):
        assert torch.equal(pa, pb)
    assert state["iterations"] == 3 and dfr.finish_update() == {}


def test_worker_policy_matches_learner_and_weights_are_numpy():
    algo, col = _setup()
    batch, _ = col.collect(64)
    algo.update(batch)
    w = algo.policy_weights()
    assert all(isinstance(v, np.ndarray) for v in w.values())
    assert {"obs_norm/mean", "obs_norm/var", "obs_norm/count", "actor/log_std"} <= set(w)
    pol = algo.make_policy(seed=1)
    pol.load_weights(w)
    obs = batch.obs[:, 0]
    assert np.allclose(pol.act(obs, deterministic=True), algo.act(obs, deterministic=True), atol=1e-6)
    executed, raw = pol.sample(obs)
    assert np.all(np.abs(executed) <= 2.0) and raw.shape == executed.shape


def test_bad_inputs_raise_value_error():
    algo, col = _setup()
    batch, _ = col.collect(8)
    other, col2 = _setup("InvertedPendulum-v5", n_env=1)
    with pytest.raises(ValueError, match="sizes"):
        other.update(batch)
    # a uniform warm-up replaces the policy's actions without flagging them exploratory
    warm = make_exploration(ExplorationConfig(warmup_steps=50), 2, np.array([-2.0]), np.array([2.0]))
    col_warm = Collector([lambda: gym.make("Pendulum-v1")] * 2, algo.make_policy(), exploration=warm, seed=1)
    warm_batch, _ = col_warm.collect(8)
    assert not warm_batch.exploratory.any()
    with pytest.raises(ValueError, match="did not come from the policy"):
        algo.update(warm_batch)
    batch.exploratory[0, 0] = True
    with pytest.raises(ValueError, match="exploratory"):
        algo.update(batch)
    with pytest.raises(ValueError, match="TRPOConfig"):
        TRPO(3, 1, np.array([-1.0]), np.array([1.0]), config={"gamma": 0.9})
    with pytest.raises(ValueError, match="action_low"):
        TRPO(3, 2, np.array([-1.0]), np.array([1.0]))


def test_construction_does_not_touch_global_rng():
    state = torch.random.get_rng_state()
    a = TRPO(3, 1, np.array([-1.0]), np.array([1.0]), SMALL, seed=5)
    b = TRPO(3, 1, np.array([-1.0]), np.array([1.0]), SMALL, seed=5)
    assert torch.equal(torch.random.get_rng_state(), state)
    assert all(torch.equal(p, q) for p, q in zip(a.modules.parameters(), b.modules.parameters(), strict=True))


@pytest.mark.slow
def test_trpo_learns_inverted_pendulum():
    """Stated target: deterministic return >= 900 (max 1000) on InvertedPendulum-v5 within 40,960 steps.

    With the default 64-64 config, 1 env and 1024 steps per iteration this takes ~20 iterations
    (about 10-20 s on one core).
    """
    algo, col = _setup("InvertedPendulum-v5", cfg=TRPOConfig(), seed=0, n_env=1)
    while col.total_steps < 40_960:
        col.set_weights(algo.policy_weights())
        batch, _ = col.collect(1024)
        algo.update(batch)
    env = gym.make("InvertedPendulum-v5")
    rets = []
    for k in range(3):
        obs, _ = env.reset(seed=1000 + k)
        done, ret = False, 0.0
        while not done:
            obs, r, term, trunc, _ = env.step(algo.act(obs[None], deterministic=True)[0])
            ret += r
            done = term or trunc
        rets.append(ret)
    assert np.mean(rets) >= 900, rets


@pytest.mark.parametrize("subsample", [1, 3])  # fisher_max_samples 0 (all 10 rows) and 4 (every 3rd)
@pytest.mark.parametrize("freeze", [[], ["pi.log_std"], ["pi.net.trunk"]])
def test_fisher_product_is_the_kl_hessian_on_every_kth_sample(subsample, freeze):
    """Step 4's product equals the double-backprop Hessian of the mean KL over obs[::k] at the old
    parameters (plus damping), for the trainable parameters only (frozen log-std or trunk)."""
    from algos import transfer
    from algos.maths import flat_grad
    from algos.trpo import OldPolicy, mean_kl

    cfg = TRPOConfig(policy_net=NetConfig((8, 8)), value_net=NetConfig((8,)), damping=0.3,
                     fisher_max_samples={1: 0, 3: 4}[subsample])
    algo = TRPO(4, 2, -np.ones(2), np.ones(2), cfg, seed=1)
    with torch.no_grad():
        algo.pi.log_std.copy_(torch.tensor([-0.4, 0.3]))
    transfer.freeze(algo.modules, freeze)
    params = transfer.trainable_parameters(algo.pi)
    obs = torch.randn(10, 4, generator=torch.Generator().manual_seed(2))
    with torch.no_grad():
        m, ls = algo.pi(obs)
        old = OldPolicy(m.clone(), ls.clone(), torch.zeros(10))
    fvp = algo._fisher_product(params, obs, old)
    sub = obs[::subsample]
    sub_old = OldPolicy(old.mean[::subsample], old.log_std[::subsample], old.logp[::subsample])
    grad_kl = flat_grad(mean_kl(algo.pi, sub, sub_old), params, create_graph=True)
    gen = torch.Generator().manual_seed(4)
    for _ in range(2):
        v = torch.randn(grad_kl.numel(), generator=gen)
        expected = flat_grad(torch.dot(grad_kl, v), params, retain_graph=True) + 0.3 * v
        assert torch.allclose(fvp(v), expected, rtol=1e-4, atol=1e-6)
    if subsample > 1:  # the whole batch gives a different matrix: the subsample is really used
        whole = dataclasses.replace(cfg, fisher_max_samples=0)
        full = TRPO(4, 2, -np.ones(2), np.ones(2), whole, seed=1)
        full.pi.load_state_dict(algo.pi.state_dict())
        transfer.freeze(full.modules, freeze)
        v = torch.randn(grad_kl.numel(), generator=gen)
        assert not torch.allclose(full._fisher_product(transfer.trainable_parameters(full.pi), obs, old)(v),
                                  fvp(v), rtol=1e-3)


def test_fisher_stride_is_the_smallest_that_fits_the_sample_cap():
    from algos.trpo import fisher_stride

    assert [fisher_stride(b, 4096) for b in (1, 1024, 4096, 4097, 16384, 16385)] == [1, 1, 1, 2, 4, 5]
    assert fisher_stride(16384, 0) == 1 and fisher_stride(10, 4) == 3
    assert TRPOConfig().fisher_max_samples == 4096
    with pytest.raises(ValueError, match="fisher_max_samples"):
        TRPOConfig(fisher_max_samples=-1)


def _value_fit_case(holdout, epochs, noise_only, seed=0):
    cfg = TRPOConfig(policy_net=NetConfig((8,)), value_net=NetConfig((16,)), value_epochs=epochs,
                     value_minibatch_size=32, value_holdout=holdout, normalize_values=False)
    algo = TRPO(3, 1, -np.ones(1), np.ones(1), cfg, seed=seed)
    gen = torch.Generator().manual_seed(seed)
    obs = torch.randn(400, 3, generator=gen)
    noise = torch.randn(400, generator=gen)
    returns = noise if noise_only else obs @ torch.tensor([1.0, -2.0, 0.5]) + 0.1 * noise
    return algo, obs, returns


def test_value_holdout_stops_when_the_held_out_loss_stops_falling_and_keeps_the_best_weights():
    algo, obs, returns = _value_fit_case(0.25, 200, noise_only=True)
    split_rng = copy.deepcopy(algo.rng)
    out = algo._fit_value(obs, returns)
    held = torch.as_tensor(split_rng.permutation(400))[:100]
    assert 1 <= out["value_epochs"] < 200  # pure noise: nothing to learn, it stops early
    with torch.no_grad():
        kept = float((algo.vf(obs[held]) - returns[held]).pow(2).mean())
    assert kept == pytest.approx(out["value_holdout_loss"], rel=1e-6)
    # the held-out rows never enter a gradient step: the steps taken are those of 300 rows
    steps = int(next(iter(algo.vf_opt.state.values()))["step"])
    assert steps == out["value_epochs"] * math.ceil(300 / 32)


def test_value_holdout_learnable_target_runs_more_epochs_and_fits():
    algo, obs, returns = _value_fit_case(0.25, 30, noise_only=False)
    out = algo._fit_value(obs, returns)
    assert out["value_epochs"] >= 10
    assert out["value_holdout_loss"] < 0.2 * float(returns.var())


def test_value_fit_without_holdout_runs_every_epoch_on_the_whole_batch():
    algo, obs, returns = _value_fit_case(0.0, 3, noise_only=True)
    out = algo._fit_value(obs, returns)
    assert set(out) == {"value_loss"}
    assert int(next(iter(algo.vf_opt.state.values()))["step"]) == 3 * math.ceil(400 / 32)
    with pytest.raises(ValueError, match="value_holdout"):
        TRPOConfig(value_holdout=0.6)


def test_one_value_fit_epoch_sees_every_sample_exactly_once():
    """50 samples in minibatches of 7 (the last one short): each sample is in exactly one minibatch."""
    cfg = dataclasses.replace(SMALL, value_epochs=1, value_minibatch_size=7, value_holdout=0.0)
    algo = TRPO(3, 1, np.array([-2.0]), np.array([2.0]), cfg, seed=0)
    obs = torch.zeros(50, 3)
    obs[:, 0] = torch.arange(50, dtype=torch.float32)  # each row names its sample
    seen: list[float] = []
    forward = algo.vf.forward

    def recording(x):
        seen.extend(x[:, 0].tolist())
        return forward(x)

    algo.vf.forward = recording
    algo._fit_value(obs, torch.randn(50))
    assert sorted(seen) == list(range(50))


@pytest.mark.parametrize("field, value", [("damping", -0.1), ("damping", 10.5), ("max_kl", 1.5),
                                          ("max_kl", 0.0)])
def test_trust_region_settings_outside_their_ranges_are_refused_by_name(field, value):
    with pytest.raises(ValueError, match=rf"^{field}: "):
        TRPOConfig(**{field: value})
    assert TRPOConfig(damping=10.0, max_kl=1.0)  # the ends themselves are allowed
