"""TRPO behaviours pinned through the paths that use them (a mutation audit of algos/trpo.py found
these gaps): metrics of a step that is not taken, the batch and advantage edge cases, the line search's
configured length and its gain, the Fisher stride 2, the value fit's targets, clipping, reported loss and
early stop, transfer of the critic and of a residual head, the state's frozen names, acting and the
worker copies. Small networks and hand-made batches: every test runs well under a second."""

from __future__ import annotations

import copy
import dataclasses
import math

import numpy as np
import pytest
import torch

from algos import seeding, transfer
from algos.config import NetConfig, TRPOConfig
from algos.maths import flat_grad, flat_params
from algos.storage import TransitionBatch
from algos.trpo import TRPO, OldPolicy, mean_kl, surrogate

torch.set_num_threads(1)

OBS, ACT = 3, 2
LOW, HIGH = -np.ones(ACT), np.ones(ACT)
NET = NetConfig(hidden_sizes=(8,), activation="tanh")
CFG = TRPOConfig(policy_net=NET, value_net=NET, value_epochs=1)
STEP_KEYS = {"kl", "surrogate_gain", "linesearch_steps", "step_accepted", "expected_improvement", "grad_norm"}
METRIC_KEYS = STEP_KEYS | {"entropy", "policy_std", "value_loss", "explained_variance", "advantage_mean",
                           "return_mean"}


def _algo(cfg: TRPOConfig = CFG, seed: int = 0, low=LOW, high=HIGH) -> TRPO:
    return TRPO(OBS, ACT, low, high, cfg, seed=seed)


def _batch(t: int = 32, n: int = 2, seed: int = 0, rewards: float | None = None, raw: bool = True,
           ) -> TransitionBatch:
    """An on-policy looking batch: unclipped samples as raw_actions (or, raw=False, actions inside the
    box and no raw_actions); rewards around 3, or all equal to ``rewards``."""
    rng = np.random.default_rng(seed)
    obs = rng.standard_normal((t, n, OBS))
    acts = rng.standard_normal((t, n, ACT)) if raw else rng.uniform(-0.9, 0.9, (t, n, ACT))
    rew = 3.0 + rng.standard_normal((t, n)) if rewards is None else np.full((t, n), rewards)
    return TransitionBatch(
        obs=obs, actions=np.clip(acts, LOW, HIGH), raw_actions=acts if raw else None, rewards=rew,
        next_obs=obs + 0.1, terminated=np.zeros((t, n), bool), truncated=np.zeros((t, n), bool),
        exploratory=np.zeros((t, n), bool),
    )


def _params(module: torch.nn.Module) -> list[torch.Tensor]:
    return [p.detach().clone() for p in module.parameters()]


def _same(a: list[torch.Tensor], b: list[torch.Tensor]) -> bool:
    return all(torch.equal(x, y) for x, y in zip(a, b, strict=True))


def _old(algo: TRPO, obs: torch.Tensor, acts: torch.Tensor) -> OldPolicy:
    from algos.networks import gaussian_log_prob

    with torch.no_grad():
        m, ls = algo.pi(obs)
        m, ls = m.clone(), ls.clone()
        return OldPolicy(m, ls, gaussian_log_prob(m, ls, acts))


# ------------------------------------------------------------------ update metrics and edge cases


def test_update_reports_exactly_the_documented_metrics():
    m = _algo().update(_batch())
    assert set(m) == METRIC_KEYS
    assert m["step_accepted"] == 1.0 and m["grad_norm"] > 0 and m["expected_improvement"] > 0


def test_a_batch_without_any_advantage_leaves_the_policy_and_reports_zero_step_metrics():
    """Zero rewards and a value net that outputs 0: every advantage is 0, so g = 0, CG returns 0 and
    the step is skipped (not divided by x^T F x = 0)."""
    algo = _algo()
    with torch.no_grad():
        algo.vf.net.out.weight.zero_()
        algo.vf.net.out.bias.zero_()
    before = _params(algo.pi)
    m = algo.update(_batch(rewards=0.0))
    assert set(m) == METRIC_KEYS
    assert {k: m[k] for k in STEP_KEYS} == dict.fromkeys(STEP_KEYS, 0.0)
    assert _same(before, _params(algo.pi))


def test_fully_frozen_networks_update_nothing_report_zeros_and_a_nan_value_loss():
    src = _algo(seed=1)
    algo = _algo()
    assert algo.load_pretrained(src.state_dict(), freeze=["pi", "vf"])
    assert algo.vf_opt is None
    pi0, vf0 = _params(algo.pi), _params(algo.vf)
    m = algo.update(_batch())
    assert set(m) == METRIC_KEYS
    assert {k: m[k] for k in STEP_KEYS} == dict.fromkeys(STEP_KEYS, 0.0)
    assert math.isnan(m["value_loss"])
    assert _same(pi0, _params(algo.pi)) and _same(vf0, _params(algo.vf))
    state = algo.state_dict()
    assert state["vf_opt"] is None
    twin = _algo(seed=2)
    twin.load_state_dict(state)
    assert twin.vf_opt is None and set(twin.frozen_parameters()) == set(algo.frozen_parameters())


def test_a_batch_without_raw_actions_steps_on_its_actions():
    """raw_actions is optional: without it the executed actions are the samples (same update)."""
    plain = _batch(raw=False)
    with_raw = dataclasses.replace(plain, raw_actions=plain.actions.copy())
    a, b = _algo(), _algo()
    ma, mb = a.update(plain), b.update(with_raw)
    assert ma == mb and ma["step_accepted"] == 1.0
    assert _same(_params(a.pi), _params(b.pi))


@pytest.mark.filterwarnings("ignore:var\\(\\)")  # explained variance of one sample
@pytest.mark.parametrize("n_env", [1, 2])
def test_advantages_of_one_and_two_samples(n_env):
    """One sample: nothing to standardize (its std is undefined), the raw advantage is used and the
    step is taken. Two samples: standardized like any batch (+-1/sqrt(2))."""
    algo = _algo()
    seen = []
    step = algo._policy_step
    algo._policy_step = lambda obs, acts, adv: seen.append(adv.clone()) or step(obs, acts, adv)
    m = algo.update(_batch(t=1, n=n_env))
    (adv,) = seen
    if n_env == 1:
        assert float(adv[0]) == pytest.approx(m["advantage_mean"], rel=1e-6)
        assert math.isfinite(m["grad_norm"]) and m["grad_norm"] > 0 and m["step_accepted"] == 1.0
    else:
        assert sorted(adv.tolist()) == pytest.approx([-2**-0.5, 2**-0.5], rel=1e-4)


def test_cg_stops_at_the_configured_residual_tolerance():
    """cg_residual_tol is the config's: above |g|^2, CG stops before its first iteration (x = 0), and
    no step is made."""
    algo = _algo(dataclasses.replace(CFG, cg_residual_tol=1.0))
    before = _params(algo.pi)
    m = algo.update(_batch())
    assert 0 < m["grad_norm"] < 1.0
    assert m["step_accepted"] == 0.0 and m["expected_improvement"] == 0.0
    assert _same(before, _params(algo.pi))


# ------------------------------------------------------------------ line search, Fisher subsample


def _line_search_case(cfg: TRPOConfig = CFG):
    algo = _algo(cfg)
    gen = torch.Generator().manual_seed(3)
    obs, acts = torch.randn(40, OBS, generator=gen), torch.randn(40, ACT, generator=gen)
    adv = 1.0 + torch.randn(40, generator=gen)  # not standardized: the surrogate at pi_old is mean(adv) != 0
    old = _old(algo, obs, acts)
    params = transfer.trainable_parameters(algo.pi)
    return algo, obs, acts, adv, old, params


def test_line_search_reports_the_surrogate_gain_over_the_old_surrogate():
    algo, obs, acts, adv, old, params = _line_search_case()
    surr0 = surrogate(algo.pi, obs, acts, adv, old)
    g = flat_grad(surr0, params)
    assert abs(float(surr0.detach())) > 0.5
    out = algo._line_search(params, obs, acts, adv, old, 1e-3 * g, float(surr0.detach()))
    assert out["step_accepted"] == 1.0 and out["linesearch_steps"] == 1.0
    with torch.no_grad():
        surr1, kl1 = float(surrogate(algo.pi, obs, acts, adv, old)), float(mean_kl(algo.pi, obs, old))
    assert out["surrogate_gain"] == pytest.approx(surr1 - float(surr0.detach()), rel=1e-5)
    assert out["kl"] == pytest.approx(kl1, rel=1e-6)


def test_line_search_tries_the_configured_number_of_fractions():
    algo, obs, acts, adv, old, params = _line_search_case(dataclasses.replace(CFG, line_search_steps=3))
    before = flat_params(params)
    huge = torch.full_like(before, 1e3)  # breaks the KL bound at every fraction
    out = algo._line_search(params, obs, acts, adv, old, huge, 0.0)
    assert out["step_accepted"] == 0.0 and out["linesearch_steps"] == 3.0
    assert torch.equal(flat_params(params), before)


def test_fisher_product_with_stride_two_uses_every_second_sample():
    """fisher_max_samples 5 of 10 rows: stride 2, the same product as the whole-batch one on obs[::2]."""
    algo = _algo(dataclasses.replace(CFG, fisher_max_samples=5))
    whole = _algo(dataclasses.replace(CFG, fisher_max_samples=0))
    obs = torch.randn(10, OBS, generator=torch.Generator().manual_seed(5))
    acts = torch.zeros(10, ACT)
    old = _old(algo, obs, acts)
    sub = OldPolicy(old.mean[::2], old.log_std[::2], old.logp[::2])
    v = torch.randn(sum(p.numel() for p in algo.pi.parameters()), generator=torch.Generator().manual_seed(6))
    got = algo._fisher_product(list(algo.pi.parameters()), obs, old)(v)
    assert torch.allclose(got, whole._fisher_product(list(whole.pi.parameters()), obs[::2], sub)(v),
                          rtol=1e-5, atol=1e-7)
    assert not torch.allclose(got, whole._fisher_product(list(whole.pi.parameters()), obs, old)(v), rtol=1e-3)


# ------------------------------------------------------------------ batch check


def test_the_on_policy_check_tolerates_float_rounding_only():
    """Executed actions may differ from clip(raw_actions) by a relative 1e-5, no more."""
    box = 2 * np.ones(ACT)
    algo = _algo(low=-box, high=box)
    b = _batch(t=4, n=1)
    raw = np.where(b.raw_actions > 0, 1.5, -1.5).astype(np.float32)  # inside the box: executed == raw
    scale = 1.0 + np.abs(raw)  # 2.5
    near = dataclasses.replace(b, raw_actions=raw, actions=raw + 0.5e-5 * scale)
    algo._check_batch(near)
    off = dataclasses.replace(b, raw_actions=raw, actions=raw + 1.2e-5 * scale)
    with pytest.raises(ValueError, match="did not come from the policy"):
        algo._check_batch(off)


def test_an_action_box_with_one_bound_of_the_wrong_size_is_refused():
    with pytest.raises(ValueError, match="action_low"):
        TRPO(OBS, ACT, LOW, np.ones(ACT + 1))
    with pytest.raises(ValueError, match="action_low"):
        TRPO(OBS, ACT, np.ones(1), HIGH)


# ------------------------------------------------------------------ value fit


def _value_case(epochs: int, seed: int = 0, **kw):
    cfg = TRPOConfig(policy_net=NET, value_net=NetConfig((16,)), value_epochs=epochs,
                     value_minibatch_size=kw.pop("mb", 400), **kw)
    algo = _algo(cfg, seed=seed)
    gen = torch.Generator().manual_seed(seed)
    obs = torch.randn(400, OBS, generator=gen)
    returns = obs @ torch.tensor([1.0, -2.0, 0.5]) + 0.1 * torch.randn(400, generator=gen)
    return algo, obs, returns


def test_values_are_fitted_standardized_and_predicted_in_return_units():
    algo, obs, returns = _value_case(300, value_lr=1e-2)
    returns = 50.0 + 5.0 * returns  # mean 50, std ~12: far from standardized
    algo._fit_value(obs, returns)
    assert float(algo.ret_norm.mean) == pytest.approx(float(returns.mean()), rel=1e-4)
    with torch.no_grad():
        pred = algo._values(obs)
    assert float((pred - returns).abs().mean()) < 0.2 * float(returns.std())


def test_value_loss_is_the_mean_loss_of_the_last_epoch():
    """One minibatch per epoch: the last epoch's loss is the MSE of the weights after the epochs before."""
    algo, obs, returns = _value_case(3, normalize_values=False)
    twin, _, _ = _value_case(2, normalize_values=False)
    out = algo._fit_value(obs, returns)
    twin._fit_value(obs, returns)
    with torch.no_grad():
        expected = float((twin.vf(obs) - returns).pow(2).mean())
    assert out["value_loss"] == pytest.approx(expected, rel=1e-5)


def test_value_gradients_are_clipped_to_the_configured_norm():
    algo, obs, returns = _value_case(1, normalize_values=False, value_max_grad_norm=0.5, mb=50)
    algo._fit_value(obs, 100.0 * returns)  # large targets: raw gradient norms far above 0.5
    norm = torch.sqrt(sum(p.grad.pow(2).sum() for p in algo.vf.parameters()))
    assert float(norm) <= 0.5 * (1 + 1e-5)
    free, _, _ = _value_case(1, normalize_values=False, mb=50)
    free._fit_value(obs, 100.0 * returns)
    assert float(torch.sqrt(sum(p.grad.pow(2).sum() for p in free.vf.parameters()))) > 5.0


def test_value_holdout_early_stop_restores_the_previous_epochs_weights_bitwise():
    """The fit stops after epoch E (no lower held-out loss) and keeps the weights of epoch E - 1: the
    weights of the same fit capped at E - 1 epochs."""
    kw = dict(normalize_values=False, value_holdout=0.25, mb=32)
    algo, obs, noise = _value_case(200, **kw)
    noise = torch.randn(400, generator=torch.Generator().manual_seed(9))  # nothing to learn: stops early
    out = algo._fit_value(obs, noise)
    epochs = int(out["value_epochs"])
    assert 2 <= epochs < 200
    capped, _, _ = _value_case(epochs - 1, **kw)
    capped_out = capped._fit_value(obs, noise)
    assert capped_out["value_epochs"] == epochs - 1
    assert _same(_params(algo.vf), _params(capped.vf))
    assert out["value_holdout_loss"] == capped_out["value_holdout_loss"]


def test_value_holdout_reports_a_non_finite_held_out_loss_as_it_is():
    algo, obs, returns = _value_case(5, normalize_values=False, value_holdout=0.25, mb=32)
    returns[:] = float("nan")
    out = algo._fit_value(obs, returns)
    assert out["value_epochs"] == 1.0 and math.isnan(out["value_holdout_loss"])


# ------------------------------------------------------------------ state


def test_state_dict_is_a_snapshot_that_later_updates_do_not_change():
    algo = _algo()
    algo.update(_batch(seed=1))
    state = algo.state_dict()
    saved = copy.deepcopy(state)
    algo.update(_batch(seed=2))
    for pid, s in saved["vf_opt"]["state"].items():
        for k, v in s.items():
            assert torch.equal(torch.as_tensor(state["vf_opt"]["state"][pid][k]), torch.as_tensor(v)), k
    assert state["rng"] == saved["rng"] and state["act_rng"] == saved["act_rng"]


def test_load_state_dict_keeps_the_frozen_names_for_a_later_transfer_and_reads_states_without_them():
    src = _algo(seed=1)
    a = _algo()
    a.load_pretrained(src.state_dict(), freeze=["pi.net.trunk"])
    b = _algo(seed=2)
    b.load_state_dict(a.state_dict())
    frozen = b.load_pretrained(src.state_dict(), freeze=["vf.net.trunk"])
    assert frozen == sorted(b.frozen_parameters()) and set(a.frozen_parameters()) < set(frozen)
    assert b.obs_norm.frozen
    plain = _algo().state_dict()
    del plain["frozen"]
    c = _algo(seed=3)
    c.load_state_dict(a.state_dict())
    c.load_state_dict(plain)  # an older state without the key: nothing frozen
    assert c.frozen_parameters() == []


# ------------------------------------------------------------------ transfer


def _trained_source(**cfg_kw) -> TRPO:
    src = _algo(dataclasses.replace(CFG, **cfg_kw), seed=7)
    src.update(_batch(seed=4))
    return src


def test_load_pretrained_copies_the_critic_and_its_return_statistics_unless_told_not_to():
    src = _trained_source()
    state = src.state_dict()
    a = _algo()
    a.load_pretrained(state)  # load_critic by default
    assert _same(_params(a.vf), _params(src.vf))
    assert a.ret_norm.state_dict()["mean"] == src.ret_norm.state_dict()["mean"] != 0
    b = _algo()
    fresh_vf, fresh_ret = _params(b.vf), b.ret_norm.state_dict()
    b.load_pretrained(state, load_critic=False)
    assert _same(_params(b.vf), fresh_vf)
    assert {k: float(v) for k, v in b.ret_norm.state_dict().items()} == {
        k: float(v) for k, v in fresh_ret.items()}
    assert _same(_params(b.pi), _params(src.pi))


def test_load_pretrained_from_a_source_without_observation_statistics_keeps_the_learners():
    src = _trained_source(normalize_observations=False)
    algo = _algo()
    algo.load_pretrained(src.state_dict())
    assert float(algo.obs_norm.count) == pytest.approx(1e-4)
    assert _same(_params(algo.pi), _params(src.pi))


def test_a_residual_source_makes_the_learner_residual():
    base = _trained_source()
    res = _algo(seed=8)
    res.load_pretrained(base.state_dict(), residual=True)
    algo = _algo()
    algo.load_pretrained(res.state_dict())  # no residual flag: the source's structure is followed
    assert algo.state_dict()["residual"]
    obs = torch.randn(5, OBS, generator=torch.Generator().manual_seed(1))
    with torch.no_grad():
        assert torch.equal(algo.pi(obs)[0], res.pi(obs)[0])


# ------------------------------------------------------------------ acting, policies, seeds


def test_act_samples_the_gaussian_by_default_and_clips_into_the_box():
    """Box [-1, 1] x [-5, 5] with std 1: dimension 0 clipped at both ends, dimension 1 unclipped."""
    low, high = np.array([-1.0, -5.0]), np.array([1.0, 5.0])
    algo = _algo(low=low, high=high)
    obs = np.tile(np.array([[0.3, -0.2, 0.1]]), (4000, 1))
    mean = algo.act(obs[:1], deterministic=True)[0]
    acts = algo.act(obs)
    assert acts.dtype == np.float32 and acts.shape == (4000, ACT)
    assert acts[:, 0].min() == -1.0 and acts[:, 0].max() == 1.0
    assert acts[:, 1].std() == pytest.approx(1.0, rel=0.1)
    assert acts[:, 1].mean() == pytest.approx(mean[1], abs=0.1)
    assert np.abs(acts[:, 0] - acts[:, 1]).max() > 0  # independent noise per dimension


def test_learners_of_one_seed_act_alike_and_their_streams_follow_the_seed():
    """The minibatch and acting generators: fixed by the seed, different for another seed, apart from each
    other and from the streams the collector gives the envs and the policy noise of the same seed."""
    a, b, c = _algo(seed=5), _algo(seed=5), _algo(seed=6)

    def states(x: TRPO) -> list:
        return [x.rng.bit_generator.state["state"], x.act_rng.bit_generator.state["state"]]

    others = [np.random.default_rng(s).bit_generator.state["state"] for s in (5, 6, 7)]
    others.append(np.random.default_rng(seeding.stream(5, seeding.POLICY_NOISE)).bit_generator.state["state"])
    sa, sc = states(a), states(c)
    assert sa == states(b) and sa[0] != sc[0] and sa[1] != sc[1] and sa[0] != sa[1]
    assert not any(s in others for s in sa)
    obs = np.zeros((4, OBS))
    assert np.array_equal(a.act(obs), b.act(obs))


def test_init_log_std_sets_the_initial_policy_std():
    algo = _algo(dataclasses.replace(CFG, init_log_std=-0.7))
    assert torch.equal(algo.pi.log_std.detach(), torch.full((ACT,), -0.7))


def test_make_policy_clips_executed_actions_into_the_box_and_follows_its_seed():
    algo = _algo()
    obs = np.zeros((500, OBS))
    pol = algo.make_policy(seed=3)
    executed, raw = pol.sample(obs)
    assert np.abs(raw).max() > 1.5 and np.array_equal(executed, np.clip(raw, LOW, HIGH))
    assert np.array_equal(algo.make_policy(seed=3).sample(obs)[1], raw)
    assert not np.array_equal(algo.make_policy(seed=4).sample(obs)[1], raw)


def test_worker_policy_clips_observations_like_the_learner_and_follows_its_seed():
    cfg = dataclasses.replace(CFG, obs_clip=2.0)
    algo = _algo(cfg)
    algo.update(_batch())
    far = np.array([[40.0, -30.0, 25.0]])
    assert np.abs(algo._norm_obs(far).numpy()).max() == 2.0
    w = algo.policy_weights()
    workers = [TRPO.worker_policy(OBS, ACT, LOW, HIGH, cfg, seed=s) for s in (3, 3, 4)]
    for wp in workers:
        wp.load_weights(w)
    assert np.allclose(workers[0].act(far, deterministic=True), algo.act(far, deterministic=True), atol=1e-6)
    unclipped = (far - algo.obs_norm.mean) / algo.obs_norm.std
    with torch.no_grad():
        mean_unclipped = algo.pi(torch.as_tensor(unclipped, dtype=torch.float32))[0].numpy()
    assert not np.allclose(mean_unclipped, algo.act(far, deterministic=True), atol=1e-5)  # the clip matters
    obs = np.zeros((50, OBS))
    samples = [wp.sample(obs)[1] for wp in workers]
    assert np.array_equal(samples[0], samples[1]) and not np.array_equal(samples[0], samples[2])


def test_without_observation_normalization_learner_and_worker_act_alike_on_float64_observations():
    cfg = dataclasses.replace(CFG, normalize_observations=False)
    algo = _algo(cfg)
    worker = TRPO.worker_policy(OBS, ACT, LOW, HIGH, cfg)
    worker.load_weights(algo.policy_weights())
    obs = np.random.default_rng(0).standard_normal((6, OBS))  # float64, as MuJoCo returns them
    got = algo.act(obs, deterministic=True)
    assert got.dtype == np.float32
    assert np.allclose(got, worker.act(obs, deterministic=True), atol=1e-6)


def test_load_state_dict_of_a_state_without_normalizers_and_into_a_learner_without_them():
    """Each normalizer is restored only when both the state and the learner have one (a state missing it
    leaves the learner's statistics as they were, a learner without one ignores the state's)."""
    bare_cfg = dataclasses.replace(CFG, normalize_observations=False, normalize_values=False)
    bare, full = _algo(bare_cfg), _trained_source()
    algo = _algo()
    before = {k: float(np.asarray(v).sum()) for k, v in algo.obs_norm.state_dict().items()}
    algo.load_state_dict(bare.state_dict())
    assert {k: float(np.asarray(v).sum()) for k, v in algo.obs_norm.state_dict().items()} == before
    assert float(algo.ret_norm.count) == pytest.approx(1e-4)
    other = _algo(bare_cfg, seed=4)
    other.load_state_dict(full.state_dict())
    assert other.obs_norm is None and other.ret_norm is None
    assert _same(_params(other.pi), _params(full.pi))
