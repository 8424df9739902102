"""Exploration strategies: statistics of the PolyRL chain, box safety, seeding, state round trips, and
the per-kind configs (validation messages, renamed keys, unused sections)."""

from __future__ import annotations

import copy
import dataclasses
import math

import numpy as np
import pytest

from algos import seeding
from algos.config import ExplorationConfig, GaussianNoiseConfig, OUNoiseConfig, PolyRLConfig
from algos.exploration import (
    Exploration,
    GaussianExploration,
    NoExploration,
    OUExploration,
    UniformWarmup,
    make_exploration,
)
from algos.polyrl import (
    PolyRLExploration,
    chain_gyration_factor,
    effective_persistence_length,
    rotate_in_random_plane,
)

LOW8 = np.array([-1.0, -2.0, 0.0, -0.5, -3.0, -1.0, 10.0, -0.1])
HIGH8 = np.array([1.0, 0.5, 4.0, 0.5, 3.0, 2.0, 12.0, 0.1])


def _run_chain(dim: int, steps: int, seed: int = 0, **kw) -> tuple[np.ndarray, PolyRLExploration]:
    """Actions (steps, dim) of one env, normalized units (box [-1, 1]^dim), policy action 0.

    ``e.chain_id`` (steps,) records which chain emitted each action (a chain that leaves the box restarts).
    """
    params = dict(bond_length=0.002, persistence_length=0.02, sigma=0.0, epsilon=1.0, restart_prob=0.0,
                  on_exit="restart")
    params.update(kw)
    e = PolyRLExploration(1, -np.ones(dim), np.ones(dim), PolyRLConfig(**params), seed=seed)
    e.reset(0)
    out = np.empty((steps, dim))
    zero = np.zeros((1, dim))
    ids = np.empty(steps, dtype=np.int64)
    for t in range(steps):
        out[t] = e.action(zero)[0]
        ids[t] = e.chains_started[0]
    e.chain_id = ids
    return out, e


def _lag_correlations(actions: np.ndarray, chain_id: np.ndarray, lags) -> np.ndarray:
    """Mean <u_i . u_{i+k}> over bond pairs that lie inside one chain."""
    u = _unit_bonds(actions)
    bond_chain = np.where(chain_id[1:] == chain_id[:-1], chain_id[1:], -1)  # -1: jump between chains
    out = []
    for k in lags:
        ok = (bond_chain[k:] == bond_chain[:-k]) & (bond_chain[k:] >= 0)
        out.append(np.mean(np.sum(u[k:] * u[:-k], axis=1)[ok]))
    return np.array(out)


def _unit_bonds(actions: np.ndarray) -> np.ndarray:
    h = np.diff(actions, axis=0)
    return h / np.linalg.norm(h, axis=1, keepdims=True)


# --- pure maths
@pytest.mark.parametrize("dim", [2, 3, 8])
def test_rotation_keeps_norm_and_sets_angle(dim):
    rng = np.random.default_rng(0)
    for _ in range(50):
        h = rng.standard_normal(dim) * 0.3
        theta = rng.uniform(0.0, math.pi)
        g = rotate_in_random_plane(h, theta, rng)
        assert np.linalg.norm(g) == pytest.approx(np.linalg.norm(h), rel=1e-12)
        cos = np.dot(g, h) / np.dot(h, h)
        assert cos == pytest.approx(math.cos(theta), abs=1e-12)


def test_rotation_in_2d_is_a_coin_flip_between_plus_and_minus_theta():
    rng = np.random.default_rng(1)
    h = np.array([1.0, 0.0])
    signs = [np.sign(rotate_in_random_plane(h, 0.3, rng)[1]) for _ in range(2000)]
    frac = np.mean(np.array(signs) > 0)
    assert 0.45 < frac < 0.55


def test_rotation_rejects_bad_input():
    with pytest.raises(ValueError, match="dimension >= 2"):
        rotate_in_random_plane(np.array([1.0]), 0.1, np.random.default_rng(0))
    with pytest.raises(ValueError, match="non-zero"):
        rotate_in_random_plane(np.zeros(3), 0.1, np.random.default_rng(0))


def test_gyration_factor_closed_forms():
    for n in (1, 2, 7, 100):
        assert chain_gyration_factor(n, 0.0) == pytest.approx(n * (n + 2) / (6 * (n + 1)))
        assert chain_gyration_factor(n, 1.0) == pytest.approx(n * (n + 2) / 12)
    assert chain_gyration_factor(0, 0.5) == 0.0


def test_gyration_factor_tends_to_benoit_doty():
    b, lp, n = 0.005, 1.0, 2000
    contour = n * b
    tail = 2 * lp**4 / contour**2 * (1 - math.exp(-contour / lp))
    wlc = contour * lp / 3 - lp**2 + 2 * lp**3 / contour - tail
    assert chain_gyration_factor(n, math.exp(-b / lp)) * b * b == pytest.approx(wlc, rel=2e-3)


@pytest.mark.parametrize("dim", [2, 8])
def test_gyration_factor_matches_simulated_chains(dim):
    # Mean Rg^2 of the emitted action chains (positions A_0..A_N) against the exact formula.
    b, lp, n_bonds, chains = 0.002, 0.02, 40, 300
    rg2 = []
    for seed in range(chains):
        acts, _ = _run_chain(dim, n_bonds + 1, seed=seed, bond_length=b, persistence_length=lp)
        rg2.append(np.mean(np.sum((acts - acts.mean(0)) ** 2, axis=1)))
    expected = chain_gyration_factor(n_bonds, math.exp(-b / lp)) * b * b
    assert np.mean(rg2) == pytest.approx(expected, rel=0.05)


def test_effective_persistence_length_formula():
    b, lp, s = 0.1, 1.0, 0.2
    theta_bar = math.acos(math.exp(-b / lp))
    assert effective_persistence_length(b, theta_bar, 0.0) == pytest.approx(lp)
    assert 1 / effective_persistence_length(b, theta_bar, s) == pytest.approx(1 / lp + s * s / (2 * b))


# --- chain statistics
@pytest.mark.parametrize("dim", [2, 8])
def test_chain_mean_cosine_and_persistence_length(dim):
    # sigma = 0: every consecutive cosine is exactly cos(theta_bar) = exp(-b/L_p); the long-range decay of
    # the bond correlation <u_i . u_{i+k}> = exp(-k b / L_p) gives L_p back.
    b, lp = 0.002, 0.02
    # The 2-D estimate of L_p is noisier (std about 3% of L_p over seeds at 20k steps, 1.3% at 80k).
    steps = 80_000 if dim == 2 else 20_000
    acts, e = _run_chain(dim, steps, seed=dim, bond_length=b, persistence_length=lp)
    # A chain that leaves the box restarts (a jump, not a bond): only bond pairs inside one chain count.
    assert e.chains_started[0] == e.exits_box[0] + 1
    mean_cos = _lag_correlations(acts, e.chain_id, [1])[0]
    assert mean_cos == pytest.approx(math.exp(-b / lp), rel=0.05)
    lags = np.arange(1, 16)
    corr = _lag_correlations(acts, e.chain_id, lags)
    slope = np.sum(lags * np.log(corr)) / np.sum(lags * lags)  # least squares through the origin
    assert -b / slope == pytest.approx(lp, rel=0.05)


@pytest.mark.parametrize("dim", [2, 8])
@pytest.mark.parametrize("compensate", [False, True])
def test_chain_statistics_with_angle_noise(dim, compensate):
    # theta ~ N(theta_bar, sigma): E[cos theta] = cos(theta_bar) exp(-sigma^2/2). Without compensation the
    # realized persistence length is the smaller L_eff; with compensation it is L_p itself.
    b, lp, sigma = 0.002, 0.02, 0.3
    acts, e = _run_chain(dim, 40_000, seed=10 + dim, bond_length=b, persistence_length=lp, sigma=sigma,
                         compensate_sigma=compensate)
    # Only bond pairs inside one chain count (a restart after leaving the box adds a jump).
    mean_cos = _lag_correlations(acts, e.chain_id, [1])[0]
    assert mean_cos == pytest.approx(math.cos(e.theta_bar) * math.exp(-sigma**2 / 2), rel=0.05)
    target_lp = lp if compensate else effective_persistence_length(b, e.theta_bar, sigma)
    if compensate:
        assert mean_cos == pytest.approx(math.exp(-b / lp), rel=0.05)
    lags = np.arange(1, 11)
    corr = _lag_correlations(acts, e.chain_id, lags)
    slope = np.sum(lags * np.log(corr)) / np.sum(lags * lags)
    assert -b / slope == pytest.approx(target_lp, rel=0.05)


def test_bond_length_is_exact():
    acts, _ = _run_chain(8, 500, bond_length=0.003, persistence_length=0.05, sigma=0.1)
    assert np.allclose(np.linalg.norm(np.diff(acts, axis=0), axis=1), 0.003, rtol=1e-9)


def test_compensation_rejects_too_large_sigma():
    message = r"^sigma: 0.5 is too large for compensate_sigma: need sigma\^2 / 2 <= "
    with pytest.raises(ValueError, match=message + r"bond_length / persistence_length = 0.01$"):
        PolyRLConfig(bond_length=0.01, persistence_length=1.0, sigma=0.5, compensate_sigma=True)


# --- box and seeds
def _drive(expl, steps: int, seed: int = 0, obs_dim: int = 5, reset_every: int = 50):
    """Random policy actions (some outside the box) and random-walk observations; returns actions, flags."""
    rng = np.random.default_rng(seed)
    n, a = expl.num_envs, expl.action_dim
    low, high = expl.box.low, expl.box.high
    for i in range(n):
        expl.reset(i)
    obs = np.zeros((n, obs_dim))
    acts, flags = [], []
    for t in range(steps):
        pa = rng.uniform(low - 0.5 * (high - low), high + 0.5 * (high - low), size=(n, a))
        acts.append(expl.action(pa, obs))
        flags.append(expl.exploring)
        obs = obs + rng.standard_normal(obs.shape)
        if (t + 1) % reset_every == 0:
            for i in range(n):
                expl.reset(i)
    return np.array(acts), np.array(flags)


def _all_kinds(num_envs=3, seed=0):
    chain = PolyRLConfig(bond_length=0.3, persistence_length=2.0, sigma=0.2)
    return [
        NoExploration(num_envs, LOW8, HIGH8, seed),
        GaussianExploration(num_envs, LOW8, HIGH8, GaussianNoiseConfig(sigma=0.5), seed),
        OUExploration(num_envs, LOW8, HIGH8, OUNoiseConfig(theta=0.15, sigma=0.3), seed),
        PolyRLExploration(num_envs, LOW8, HIGH8, chain, seed),
        PolyRLExploration(num_envs, LOW8, HIGH8, dataclasses.replace(chain, on_exit="policy", start="uniform",
                                                                     restart_prob=0.2), seed),
    ]


@pytest.mark.parametrize("idx", range(5))
def test_every_action_is_inside_the_box(idx):
    expl = _all_kinds()[idx]
    acts, _ = _drive(expl, 600)
    assert np.all(acts >= LOW8) and np.all(acts <= HIGH8)
    assert acts.shape == (600, 3, 8)


@pytest.mark.parametrize("idx", range(5))
def test_same_seed_same_actions_other_seed_other_actions(idx):
    a1, f1 = _drive(_all_kinds(seed=7)[idx], 300)
    a2, f2 = _drive(_all_kinds(seed=7)[idx], 300)
    np.testing.assert_array_equal(a1, a2)
    np.testing.assert_array_equal(f1, f2)
    if idx > 0:
        a3, _ = _drive(_all_kinds(seed=8)[idx], 300)
        assert not np.array_equal(a1, a3)


def test_env_streams_do_not_depend_on_the_number_of_envs():
    cfg = PolyRLConfig(bond_length=0.2, sigma=0.1)
    one = PolyRLExploration(1, LOW8, HIGH8, cfg, seed=4)
    three = PolyRLExploration(3, LOW8, HIGH8, cfg, seed=4)
    one.reset(0)
    for i in range(3):
        three.reset(i)
    pa = np.tile((LOW8 + HIGH8) / 2, (3, 1))
    for _ in range(100):
        np.testing.assert_array_equal(one.action(pa[:1])[0], three.action(pa)[0])


@pytest.mark.parametrize("idx", range(5))
def test_state_dict_round_trip_resumes_exactly(idx):
    expl = _all_kinds()[idx]
    _drive(expl, 137)
    state = copy.deepcopy(expl.state_dict())
    cont_a, cont_f = _drive(expl, 200, seed=3)
    fresh = _all_kinds(seed=99)[idx]  # different seed: everything must come from the state
    fresh.load_state_dict(state)
    res_a, res_f = _drive(fresh, 200, seed=3)
    np.testing.assert_array_equal(cont_a, res_a)
    np.testing.assert_array_equal(cont_f, res_f)


def test_load_state_dict_rejects_other_kind_or_size():
    g = GaussianExploration(2, LOW8, HIGH8)
    with pytest.raises(ValueError, match="kind"):
        OUExploration(2, LOW8, HIGH8).load_state_dict(g.state_dict())
    with pytest.raises(ValueError, match="num_envs"):
        GaussianExploration(3, LOW8, HIGH8).load_state_dict(g.state_dict())


# --- PolyRL control flow
def test_chain_starts_at_episode_start_from_the_policy_action():
    e = PolyRLExploration(2, -np.ones(3), np.ones(3), PolyRLConfig(bond_length=0.05), seed=0)
    for i in range(2):
        e.reset(i)
    pa = np.array([[0.1, 0.2, -0.3], [0.0, 0.5, 0.5]])
    a0 = e.action(pa)
    np.testing.assert_allclose(a0, pa)
    assert e.exploring.all()
    a1 = e.action(pa)
    np.testing.assert_allclose(np.linalg.norm(a1 - a0, axis=1), 0.05)
    assert e.exploring.all()


def test_leaving_the_box_hands_over_to_the_policy():
    e = PolyRLExploration(1, -np.ones(2), np.ones(2), PolyRLConfig(bond_length=0.5, persistence_length=100.0,
                                                                   sigma=0.0, on_exit="policy",
                                                                   restart_prob=0.0), seed=0)
    e.reset(0)
    pa = np.array([[0.3, -0.2]])
    flags = []
    for _ in range(20):
        a = e.action(pa)
        flags.append(bool(e.exploring[0]))
        if not flags[-1]:
            np.testing.assert_allclose(a, pa)
    assert e.exits_box[0] == 1 and e.chains_started[0] == 1
    first_off = flags.index(False)
    assert first_off >= 2 and not any(flags[first_off:])


def test_leaving_the_box_restarts_the_chain():
    e = PolyRLExploration(1, -np.ones(2), np.ones(2), PolyRLConfig(bond_length=0.5, persistence_length=100.0,
                                                                   sigma=0.0, on_exit="restart",
                                                                   restart_prob=0.0), seed=0)
    e.reset(0)
    for _ in range(50):
        e.action(np.zeros((1, 2)))
        assert e.exploring[0]
    assert e.exits_box[0] >= 5 and e.chains_started[0] == e.exits_box[0] + 1


@pytest.mark.parametrize("obs_dtype", [np.float64, np.int64])
def test_gyration_check_stops_a_stuck_trajectory(obs_dtype):
    # States oscillating between two points are far more compact than a random walk: the check must fail,
    # at the min_check_states-th state (integer observations count as floats).
    e = PolyRLExploration(1, -np.ones(2), np.ones(2), PolyRLConfig(bond_length=0.01, persistence_length=0.1,
                                                                   epsilon=0.9, min_check_states=5,
                                                                   restart_prob=0.0), seed=0)
    e.reset(0)
    flags = []
    for t in range(30):
        e.action(np.zeros((1, 2)), np.array([[t % 2, 0]], dtype=obs_dtype))
        flags.append(bool(e.exploring[0]))
    assert e.exits_gyration[0] == 1
    assert flags == [True] * 4 + [False] * 26


def test_gyration_check_lets_a_persistent_trajectory_continue():
    # States that follow the action chain itself (s_t = A_{t-1}) spread exactly like the model.
    e = PolyRLExploration(1, -np.ones(4), np.ones(4), PolyRLConfig(bond_length=0.002, persistence_length=0.02,
                                                                   sigma=0.1, epsilon=0.9, min_check_states=5,
                                                                   restart_prob=0.0), seed=1)
    e.reset(0)
    s = np.zeros((1, 4))
    for _ in range(400):
        s = e.action(np.zeros((1, 4)), s)
    assert e.exits_gyration[0] == 0 and e.in_chain[0]


def test_gyration_bounds_bracket_the_model_value():
    e = PolyRLExploration(1, -np.ones(2), np.ones(2), PolyRLConfig(bond_length=0.1, persistence_length=1.0,
                                                                   epsilon=0.5))
    lo, hi = e.gyration_bounds(20, 1.0)
    model = chain_gyration_factor(19, e.bond_correlation)
    assert chain_gyration_factor(19, 0.0) < lo < model < hi
    assert lo == pytest.approx((chain_gyration_factor(19, 0.0) + model) / 2)  # halfway for epsilon = 0.5
    assert hi == pytest.approx(2.0 * model)
    e1 = PolyRLExploration(1, -np.ones(2), np.ones(2), PolyRLConfig(bond_length=0.1, persistence_length=1.0,
                                                                    epsilon=1.0))
    lo1, hi1 = e1.gyration_bounds(20, 1.0)
    assert lo1 == pytest.approx(chain_gyration_factor(19, 0.0)) and hi1 == math.inf


def test_restart_probability_decays_with_episodes():
    e = PolyRLExploration(1, -np.ones(2), np.ones(2), PolyRLConfig(restart_prob=0.5, restart_decay=0.9,
                                                                   restart_min=0.01))
    e.reset(0)
    assert e.epsilon_n[0] == pytest.approx(0.5)  # first episode: epsilon_0 = restart_prob
    e.reset(0)
    assert e.epsilon_n[0] == pytest.approx(0.5 * 0.9)
    for _ in range(200):
        e.reset(0)
    assert e.epsilon_n[0] == pytest.approx(0.01)


def test_restart_rate_while_policy_in_control():
    # start_prob=0 and max_chain_length=1: each chain lasts its A_0 plus one bond, so the number of chains
    # started over T policy steps estimates epsilon_n.
    e = PolyRLExploration(1, -np.ones(2), np.ones(2), PolyRLConfig(start_prob=0.0, restart_prob=0.1,
                                                                   restart_decay=1.0, max_chain_length=1,
                                                                   bond_length=0.01), seed=5)
    e.reset(0)
    for _ in range(20_000):
        e.action(np.zeros((1, 2)))
    policy_steps = 20_000 - 2 * e.chains_started[0]
    assert e.chains_started[0] / policy_steps == pytest.approx(0.1, rel=0.1)


# --- noise processes
def test_gaussian_noise_std_in_normalized_units():
    e = GaussianExploration(1, np.array([-4.0, 0.0]), np.array([4.0, 1.0]), GaussianNoiseConfig(sigma=0.1))
    mid = np.array([[0.0, 0.5]])
    acts = np.array([e.action(mid)[0] for _ in range(20_000)])
    np.testing.assert_allclose(acts.std(0), [0.4, 0.05], rtol=0.05)
    assert e.exploring.all()


@pytest.mark.parametrize("theta,dt", [(0.15, 1.0), (0.5, 0.5), (1.0, 1.0)])
def test_ou_stationary_variance_and_reset(theta, dt):
    sigma = 0.2
    e = OUExploration(1, -np.ones(2), np.ones(2), OUNoiseConfig(theta=theta, sigma=sigma, dt=dt), seed=0)
    e.reset(0)
    xs = []
    for _ in range(40_000):
        e.action(np.zeros((1, 2)))
        xs.append(e.noise[0])
    xs = np.array(xs[int(5 / (theta * dt)):])  # after 5 relaxation times
    # Exact variance of the Euler-discretized process x' = (1 - theta dt) x + sigma sqrt(dt) w.
    var = sigma**2 * dt / (1 - (1 - theta * dt) ** 2)
    np.testing.assert_allclose(xs.var(0), var, rtol=0.1)
    lag1 = np.mean(xs[1:] * xs[:-1], axis=0) / xs.var(0)
    np.testing.assert_allclose(lag1, 1 - theta * dt, atol=0.03)
    e.reset(0)
    np.testing.assert_array_equal(e.noise, 0.0)


def test_ou_rejects_an_unstable_euler_step():
    """theta * dt > 1 over-corrects (and past 2 diverges to inf/NaN actions): refused by the config, which
    is the only way to give the class its parameters."""
    with pytest.raises(ValueError, match=r"^dt: theta \* dt = 5 \* 1 = 5 must be <= 1 \("):
        OUNoiseConfig(theta=5.0, dt=1.0)
    with pytest.raises(ValueError, match=r"^dt: theta \* dt = 3 \* 1 = 3 must be <= 1"):
        ExplorationConfig(kind="ou", ou=OUNoiseConfig(theta=3.0, dt=1.0))
    assert OUNoiseConfig(theta=1.0, dt=1.0).theta == 1.0  # the boundary itself is a stable step
    assert ExplorationConfig(kind="ou").ou.dt == 0.01  # OpenAI baselines' and SB3's default
    with pytest.raises(TypeError, match="OUNoiseConfig"):
        OUExploration(1, -np.ones(2), np.ones(2), GaussianNoiseConfig())


# --- factory
@pytest.mark.parametrize("kind,cls", [("none", NoExploration), ("gaussian", GaussianExploration),
                                      ("ou", OUExploration), ("polyrl", PolyRLExploration)])
def test_factory_builds_each_kind(kind, cls):
    e = make_exploration(ExplorationConfig(kind=kind), 2, LOW8, HIGH8, seed=1)
    assert isinstance(e, cls) and isinstance(e, Exploration) and e.num_envs == 2 and e.action_dim == 8
    assert isinstance(make_exploration(None, 2, LOW8, HIGH8), NoExploration)


def test_factory_hands_the_kinds_section_to_the_strategy_whole():
    cfg = ExplorationConfig(kind="polyrl", polyrl=PolyRLConfig(bond_length=0.2, restart_prob=0.1),
                            gaussian=GaussianNoiseConfig(sigma=0.7))
    e = make_exploration(cfg, 2, LOW8, HIGH8, seed=1)
    assert e.config is cfg.polyrl
    ou = make_exploration(ExplorationConfig(kind="ou", ou=OUNoiseConfig(theta=0.3)), 1, LOW8, HIGH8)
    assert ou.config == OUNoiseConfig(theta=0.3)
    assert GaussianExploration(1, LOW8, HIGH8).config == GaussianNoiseConfig()  # None: the defaults


def test_bad_constructor_input():
    with pytest.raises(ValueError, match="num_envs"):
        GaussianExploration(0, LOW8, HIGH8)
    with pytest.raises(ValueError, match="high > low"):
        GaussianExploration(1, HIGH8, LOW8)
    with pytest.raises(ValueError, match="action dimension"):
        PolyRLExploration(1, -np.ones(1), np.ones(1))
    with pytest.raises(ValueError, match="policy_action"):
        GaussianExploration(2, LOW8, HIGH8).action(np.zeros((3, 8)))
    with pytest.raises(ValueError, match="env_index"):
        OUExploration(2, LOW8, HIGH8).reset(2)
    with pytest.raises(TypeError, match="PolyRLConfig"):
        PolyRLExploration(1, LOW8, HIGH8, ExplorationConfig(kind="polyrl"))
    with pytest.raises(ValueError, match="seed"):
        GaussianExploration(1, LOW8, HIGH8, seed=-1)


# --- configs: one per kind, message style "<field>: <value> is outside [lo, hi]"
@pytest.mark.parametrize(
    "cls,kwargs,message",
    [
        (GaussianNoiseConfig, {"sigma": -0.1}, r"^sigma: -0.1 is outside \[0, 10\]$"),
        (GaussianNoiseConfig, {"sigma": math.nan}, r"^sigma: nan is outside \[0, 10\]$"),
        (GaussianNoiseConfig, {"sigma": True}, r"^sigma: True is not a number$"),
        (OUNoiseConfig, {"theta": -1.0}, r"^theta: -1.0 is outside \[0, 100\]$"),
        (OUNoiseConfig, {"sigma": 11.0}, r"^sigma: 11.0 is outside \[0, 10\]$"),
        (OUNoiseConfig, {"dt": 0.0}, r"^dt: 0.0 is outside \(0, 100\]$"),
        (PolyRLConfig, {"bond_length": 0.0}, r"^bond_length: 0.0 is outside \(0, 2\]$"),
        (PolyRLConfig, {"persistence_length": -1.0}, r"^persistence_length: -1.0 is outside \(0, "),
        (PolyRLConfig, {"sigma": 4.0}, r"^sigma: 4.0 is outside \[0, 3.14159\]$"),  # the limit pi
        (PolyRLConfig, {"compensate_sigma": 1}, r"^compensate_sigma: 1 is not a bool"),
        (PolyRLConfig, {"epsilon": 1.5}, r"^epsilon: 1.5 is outside \(0, 1\]$"),
        (PolyRLConfig, {"min_check_states": 2}, r"^min_check_states: 2 is outside \[3, "),
        (PolyRLConfig, {"min_check_states": 10.0}, r"^min_check_states: 10.0 is not an integer$"),
        (PolyRLConfig, {"on_exit": "stop"}, r"^on_exit: 'stop' is not one of 'restart', 'policy'$"),
        (PolyRLConfig, {"start": "random"}, r"^start: 'random' is not one of 'policy', 'uniform'$"),
        (PolyRLConfig, {"start_prob": 1.1}, r"^start_prob: 1.1 is outside \[0, 1\]$"),
        (PolyRLConfig, {"restart_prob": -0.1}, r"^restart_prob: -0.1 is outside \[0, 1\]$"),
        (PolyRLConfig, {"restart_decay": 0.0}, r"^restart_decay: 0.0 is outside \(0, 1\]$"),
        (PolyRLConfig, {"restart_min": 2.0}, r"^restart_min: 2.0 is outside \[0, 1\]$"),
        (PolyRLConfig, {"max_chain_length": -1}, r"^max_chain_length: -1 is outside \[0, "),
        (ExplorationConfig, {"kind": "boltzmann"},
         r"^kind: 'boltzmann' is not one of 'none', 'gaussian', 'ou', 'polyrl'$"),
        (ExplorationConfig, {"warmup_steps": -1}, r"^warmup_steps: -1 is outside \[0, "),
        (ExplorationConfig, {"gaussian": OUNoiseConfig()}, r"^gaussian: OUNoiseConfig\(.*\) is not a "
                                                           r"GaussianNoiseConfig$"),
        # a section given as a YAML mapping is built, and its own field is named
        (ExplorationConfig, {"polyrl": {"bond_length": 0}}, r"^bond_length: 0 is outside \(0, 2\]$"),
    ],
)
def test_configs_reject_bad_values_naming_the_field(cls, kwargs, message):
    with pytest.raises(ValueError, match=message):
        cls(**kwargs)


def test_config_reads_the_yaml_shape():
    # exploration: {kind: polyrl, warmup_steps: 0, polyrl: {bond_length: 0.2, restart_prob: 0.1}}
    cfg = ExplorationConfig(kind="polyrl", warmup_steps=0, polyrl={"bond_length": 0.2, "restart_prob": 0.1})
    assert cfg.polyrl == PolyRLConfig(bond_length=0.2, restart_prob=0.1)
    assert cfg.gaussian == GaussianNoiseConfig() and cfg.ou == OUNoiseConfig()


#: The keys of the flat section before it was split per kind.
OLD_FLAT_KEYS = (
    "gaussian_sigma", "ou_theta", "ou_sigma", "ou_dt", "polyrl_bond_length", "polyrl_persistence_length",
    "polyrl_sigma", "polyrl_compensate_sigma", "polyrl_epsilon", "polyrl_min_check_states", "polyrl_on_exit",
    "polyrl_start", "polyrl_start_prob", "polyrl_restart_prob", "polyrl_restart_decay", "polyrl_restart_min",
    "polyrl_max_chain_length",
)


def test_renamed_keys_cover_every_old_key_and_point_at_a_real_field():
    renamed = ExplorationConfig.RENAMED_KEYS
    assert sorted(renamed) == sorted(OLD_FLAT_KEYS)
    assert renamed["polyrl_bond_length"] == "polyrl.bond_length"
    assert renamed["gaussian_sigma"] == "gaussian.sigma" and renamed["ou_dt"] == "ou.dt"
    defaults = ExplorationConfig()
    for old, new in renamed.items():
        section, name = new.split(".")
        assert old == f"{section}_{name}"
        assert name in {f.name for f in dataclasses.fields(getattr(defaults, section))}
    # every field of every per-kind section had a flat key, and no old key is still a field
    new_places = {f"{s}.{f.name}" for s in ExplorationConfig.SECTIONS
                  for f in dataclasses.fields(ExplorationConfig.SECTIONS[s])}
    assert set(renamed.values()) == new_places
    assert not set(renamed) & {f.name for f in dataclasses.fields(ExplorationConfig)}
    assert "RENAMED_KEYS" not in {f.name for f in dataclasses.fields(ExplorationConfig)}


def test_unused_sections_are_the_other_kinds_set_away_from_their_defaults():
    assert ExplorationConfig().unused_sections() == []
    assert ExplorationConfig(kind="gaussian", gaussian=GaussianNoiseConfig(sigma=0.3)).unused_sections() == []
    cfg = ExplorationConfig(kind="gaussian", gaussian=GaussianNoiseConfig(sigma=0.2),
                            ou=OUNoiseConfig(sigma=0.5), polyrl=PolyRLConfig(bond_length=0.2))
    assert cfg.unused_sections() == ["ou", "polyrl"]
    # a section written out at its defaults (a saved config lists them all) does not count
    written_out = ExplorationConfig(kind="ou", polyrl=PolyRLConfig(), gaussian={"sigma": 0.1})
    assert written_out.unused_sections() == []
    everything = ExplorationConfig(kind="none", gaussian=GaussianNoiseConfig(sigma=0.2),
                                   ou=OUNoiseConfig(theta=0.2), polyrl=PolyRLConfig(sigma=0.1))
    assert everything.unused_sections() == ["gaussian", "ou", "polyrl"]


# --- optional hooks and named streams
@pytest.mark.parametrize("idx", range(3))
def test_skip_calls_and_count_episodes_are_no_ops_by_default(idx):
    hooked, plain = _all_kinds(seed=2)[idx], _all_kinds(seed=2)[idx]
    hooked.skip_calls(17)
    hooked.count_episodes([1, 2, 3])
    a1, f1 = _drive(hooked, 50)
    a2, f2 = _drive(plain, 50)
    np.testing.assert_array_equal(a1, a2)
    np.testing.assert_array_equal(f1, f2)


def test_warmup_forwards_count_episodes_and_skip_calls_ends_the_warmup():
    polyrl = PolyRLExploration(2, LOW8, HIGH8, PolyRLConfig(restart_prob=0.5, restart_decay=0.5))
    warm = UniformWarmup(polyrl, steps=10)
    for i in range(2):
        warm.reset(i)
    warm.count_episodes([2, 0])  # two more finished episodes for env 0 only
    np.testing.assert_allclose(polyrl.epsilon_n, [0.5 * 0.5**2, 0.5])
    UniformWarmup(GaussianExploration(2, LOW8, HIGH8), steps=10).count_episodes([1, 1])  # no-op inside
    warm.skip_calls(10)
    mid = np.tile((LOW8 + HIGH8) / 2, (2, 1))
    np.testing.assert_array_equal(warm.action(mid), mid)  # PolyRL's first chain action is the policy's
    assert warm.exploring.all()


def test_envs_and_warmup_draw_from_distinct_named_streams():
    seed, n, sigma = 7, 2, 0.01
    cfg = ExplorationConfig(kind="gaussian", gaussian=GaussianNoiseConfig(sigma=sigma), warmup_steps=1)
    e = make_exploration(cfg, n, LOW8, HIGH8, seed=seed)
    mid = np.tile((LOW8 + HIGH8) / 2, (n, 1))
    half = (HIGH8 - LOW8) / 2
    # The warm-up: one generator on the stream (seed, WARMUP) for all envs.
    warm_rng = np.random.default_rng(seeding.stream(seed, seeding.WARMUP))
    np.testing.assert_allclose(e.action(mid), mid + half * warm_rng.uniform(-1.0, 1.0, (n, 8)), rtol=1e-12)
    # Then env i's noise is the first draw of its stream (seed, EXPLORATION, i): the warm-up left it alone.
    z = (e.action(mid) - mid) / (half * sigma)
    expected = [np.random.default_rng(seeding.stream(seed, seeding.EXPLORATION, i)).standard_normal(8)
                for i in range(n)]
    np.testing.assert_allclose(z, np.stack(expected), atol=1e-9)
    assert not np.allclose(expected[0], expected[1])
    # None of these streams is the plain integer seed an env of the same worker gets from reset(seed=...).
    plain = np.random.default_rng(seed).standard_normal(8)
    assert not any(np.allclose(plain, x) for x in expected)
    warm_again = np.random.default_rng(seeding.stream(seed, seeding.WARMUP)).uniform(-1.0, 1.0, (n, 8))
    assert not np.allclose(np.random.default_rng(seed).uniform(-1.0, 1.0, (n, 8)), warm_again)


# --- warm-up wrapper
def test_uniform_warmup_then_inner_strategy_and_round_trip():
    cfg = ExplorationConfig(kind="gaussian", gaussian=GaussianNoiseConfig(sigma=0.1), warmup_steps=500)
    e = make_exploration(cfg, 2, LOW8, HIGH8, seed=3)
    mid = np.tile((LOW8 + HIGH8) / 2, (2, 1))
    warm = np.array([e.action(mid) for _ in range(500)])
    assert not e.exploring.any()
    assert np.all(warm >= LOW8) and np.all(warm <= HIGH8)
    # Uniform on the box: per-dimension mean at the centre, std = width / sqrt(12).
    np.testing.assert_allclose(warm.reshape(-1, 8).std(0), (HIGH8 - LOW8) / math.sqrt(12), rtol=0.1)
    state = copy.deepcopy(e.state_dict())
    after = e.action(mid)
    assert e.exploring.all()
    assert np.all(np.abs(after - mid) < 0.6 * (HIGH8 - LOW8))
    e2 = make_exploration(cfg, 2, LOW8, HIGH8, seed=4)
    e2.load_state_dict(state)
    np.testing.assert_array_equal(e2.action(mid), after)


# --- PolyRL: the exact rules behind the statistics (gaps found by mutation testing)
def test_gyration_factor_range_of_the_bond_correlation():
    with pytest.raises(ValueError, match="num_bonds"):
        chain_gyration_factor(-1, 0.5)
    for c in (-1.5, -1.0 - 1e-12, 1.0 + 1e-12, 1.5):
        with pytest.raises(ValueError, match="bond_correlation"):
            chain_gyration_factor(3, c)
    # c = -1 is allowed: the bonds alternate, the N + 1 points sit on two sites one bond apart.
    for n in (1, 2, 5, 6):
        p = (n // 2 + 1) / (n + 1) if n % 2 == 0 else 0.5  # share of the points on the first site
        assert chain_gyration_factor(n, -1.0) == pytest.approx(p * (1 - p))


def test_effective_persistence_length_limits():
    assert effective_persistence_length(0.1, 0.0, 0.0) == math.inf  # a rod: E[cos theta] = 1 exactly
    assert effective_persistence_length(0.1, 2.0, 0.0) == 0.0  # bonds turn back on average
    assert effective_persistence_length(0.1, 0.5, 40.0) == 0.0  # E[cos theta] underflows to 0 exactly


@pytest.mark.parametrize("dim", [2, 3, 8])
def test_rotation_uses_the_orthogonal_part_of_one_gaussian_draw(dim):
    # The docstring's construction exactly: v from the first draw, result |h| (cos theta u + sin theta v).
    rng = np.random.default_rng(dim)
    for _ in range(20):
        h, theta = rng.standard_normal(dim), rng.uniform(-math.pi, math.pi)
        twin = copy.deepcopy(rng)
        u = h / np.linalg.norm(h)
        v = twin.standard_normal(dim)
        v -= np.dot(v, u) * u
        v /= np.linalg.norm(v)
        expected = np.linalg.norm(h) * (math.cos(theta) * u + math.sin(theta) * v)
        np.testing.assert_allclose(rotate_in_random_plane(h, theta, rng), expected, rtol=1e-12, atol=1e-15)
        assert rng.random() == twin.random()  # one draw taken, no more


@pytest.mark.parametrize("compensate", [False, True])
def test_bond_correlation_is_the_realized_mean_cosine(compensate):
    b, lp, sigma = 0.1, 1.0, 0.3
    e = PolyRLExploration(1, -np.ones(2), np.ones(2), PolyRLConfig(bond_length=b, persistence_length=lp,
                                                                   sigma=sigma, compensate_sigma=compensate))
    realized = math.cos(e.theta_bar) * math.exp(-sigma**2 / 2)
    assert e.bond_correlation == pytest.approx(realized, rel=1e-12)
    assert e.bond_correlation == pytest.approx(math.exp(-b / lp if compensate else -b / lp - sigma**2 / 2),
                                               rel=1e-12)
    assert -b / math.log(e.bond_correlation) == pytest.approx(effective_persistence_length(b, e.theta_bar,
                                                                                          sigma))


def test_compensation_at_its_limit_is_a_straight_chain():
    # sigma^2 / 2 = b / L_p exactly (0.03125), but exp(-b/L_p) exp(sigma^2/2) rounds to 1 + 2^-52.
    e = PolyRLExploration(1, -np.ones(2), np.ones(2), PolyRLConfig(bond_length=0.125, persistence_length=4.0,
                                                                   sigma=0.25, compensate_sigma=True))
    assert e.theta_bar == 0.0
    assert e.bond_correlation == pytest.approx(math.exp(-0.125 / 4.0))


def test_policy_start_clips_the_policy_action_into_the_box():
    # A chain starts at the policy action clipped to the box and walks from there (it does not leave at once).
    n = 40
    cfg = PolyRLConfig(bond_length=0.01, restart_prob=0.0)
    e = PolyRLExploration(n, -np.ones(2), np.ones(2), cfg, seed=0)
    for i in range(n):
        e.reset(i)
    pa = np.where(np.arange(n)[:, None] % 2 == 0, [[-5.0, 0.3]], [[0.2, 7.0]])
    a0 = e.action(pa)
    np.testing.assert_array_equal(a0, np.clip(pa, -1.0, 1.0))
    a1 = e.action(pa)
    walked = e.exploring
    assert 10 < walked.sum() < n and e.exits_box.sum() == n - walked.sum()
    np.testing.assert_allclose(np.linalg.norm(a1 - a0, axis=1)[walked], 0.01, rtol=1e-9)


def test_uniform_start_draws_the_first_action_uniformly_in_the_box():
    e = PolyRLExploration(1, -np.ones(4), np.ones(4), PolyRLConfig(start="uniform", restart_prob=0.0), seed=2)
    a0 = []
    for _ in range(500):
        e.reset(0)
        a0.append(e.action(np.full((1, 4), 0.5))[0])
    a0 = np.array(a0)
    assert np.all(np.abs(a0) < 1.0)
    assert np.abs(a0.mean()) < 0.05 and a0.std() == pytest.approx(1 / math.sqrt(3), rel=0.05)
    assert a0.min() < -0.99 and a0.max() > 0.99


def test_max_chain_length_caps_the_chain_at_its_first_action_and_that_many_bonds():
    e = PolyRLExploration(1, -np.ones(3), np.ones(3), PolyRLConfig(bond_length=0.01, max_chain_length=3,
                                                                   restart_prob=0.0), seed=0)
    e.reset(0)
    pa = np.full((1, 3), 0.2)
    flags = []
    for _ in range(8):
        a = e.action(pa)
        flags.append(bool(e.exploring[0]))
        if not flags[-1]:
            np.testing.assert_allclose(a, pa)
    assert flags == [True] * 4 + [False] * 4
    assert e.chains_started[0] == 1 and e.exits_box[0] == 0


def test_a_restart_after_leaving_the_box_leaves_the_other_envs_alone():
    e = PolyRLExploration(2, -np.ones(2), np.ones(2), PolyRLConfig(bond_length=0.5, persistence_length=100.0,
                                                                   sigma=0.0, on_exit="restart",
                                                                   restart_prob=0.0), seed=0)
    e.reset(0)  # env 1 never starts an episode here: the policy keeps it
    pa = np.array([[0.0, 0.0], [0.3, -0.4]])
    for _ in range(30):
        a = e.action(pa)
        assert e.exploring.tolist() == [True, False]
        np.testing.assert_allclose(a[1], pa[1])
    assert e.exits_box[0] >= 3 and e.chains_started.tolist() == [e.exits_box[0] + 1, 0]


def test_gyration_check_stops_a_chain_whose_state_does_not_move():
    e = PolyRLExploration(1, -np.ones(2), np.ones(2), PolyRLConfig(bond_length=0.01, epsilon=1.0,
                                                                   min_check_states=4, restart_prob=0.0))
    e.reset(0)
    flags = []
    for _ in range(8):
        e.action(np.zeros((1, 2)), np.array([[0.5, -2.0, 3.0]]))
        flags.append(bool(e.exploring[0]))
    assert flags == [True] * 3 + [False] * 5 and e.exits_gyration[0] == 1


def _gyration_ok_of(e: PolyRLExploration, states: list[np.ndarray]) -> bool:
    """The check recomputed from a chain's visited states, in the plain (non-running) form."""
    x = np.array(states)
    n = len(x)
    step2 = np.sum(np.diff(x, axis=0) ** 2) / (n - 1)
    if step2 <= 0.0:
        return False
    rg2 = np.mean(np.sum((x - x.mean(0)) ** 2, axis=1))
    lower, upper = e.gyration_bounds(n, step2)
    return lower <= rg2 <= upper


def test_gyration_check_matches_the_visited_states_of_every_chain():
    # States wander with a drift that changes every few steps, so the chains end by both bounds, by
    # leaving the box (restart: the new chain starts at that step's state) and by chance; after every step
    # the strategy's decision must be the one computed from the states of the current chain alone.
    m = 3
    cfg = PolyRLConfig(bond_length=0.3, persistence_length=0.3, sigma=0.1, epsilon=0.5, min_check_states=m,
                       restart_prob=1.0, restart_decay=1.0, on_exit="restart")
    e = PolyRLExploration(1, -np.ones(2), np.ones(2), cfg, seed=3)
    rng = np.random.default_rng(0)
    e.reset(0)
    s, drift, states = np.full(3, 10.0), np.zeros(3), []
    checks = fails = 0
    lengths = set()
    for t in range(600):
        if t % 5 == 0:
            drift = rng.standard_normal(3) * rng.uniform(0.0, 3.0)
        s = s + drift + rng.standard_normal(3) * rng.uniform(0.1, 1.0)
        was_in_chain, starts, exits = bool(e.in_chain[0]), e.chains_started[0], e.exits_gyration[0]
        e.action(np.zeros((1, 2)), s[None])
        failed = False
        if was_in_chain:
            visited = [*states, s]
            if len(visited) >= m:
                checks += 1
                lengths.add(len(visited))
                failed = not _gyration_ok_of(e, visited)
                fails += failed
            assert e.exits_gyration[0] - exits == failed, t
            assert e.exploring[0] != failed
        if e.chains_started[0] > starts:
            states = [s]
        elif was_in_chain and not failed:
            states = visited
    assert checks > 150 and 30 < fails < checks - 30 and len(lengths) > 4
    assert e.exits_box[0] > 10 and e.exits_gyration[0] == fails


def _persistent_chain_steps(e: PolyRLExploration, steps: int, s: np.ndarray):
    """States that follow the chain (s_t = A_{t-1} + 5): the gyration check passes, but only with the
    chain's own running statistics (a lost mean or last state ends it)."""
    acts, flags = [], []
    for _ in range(steps):
        a = e.action(np.zeros((1, 4)), s)
        s = a + 5.0
        acts.append(a)
        flags.append(e.exploring.copy())
    return np.array(acts), np.array(flags), s


def _persistent_chain():
    cfg = PolyRLConfig(bond_length=0.002, persistence_length=0.02, sigma=0.1, epsilon=0.9, min_check_states=5,
                       restart_prob=0.0)
    return PolyRLExploration(1, -np.ones(4), np.ones(4), cfg, seed=1), cfg


def test_state_dict_round_trip_in_the_middle_of_a_checked_chain():
    e, cfg = _persistent_chain()
    e.reset(0)
    _, _, s = _persistent_chain_steps(e, 60, np.full((1, 4), 5.0))
    assert e.in_chain[0] and e._s_n[0] > cfg.min_check_states
    state = copy.deepcopy(e.state_dict())
    cont_a, cont_f, _ = _persistent_chain_steps(e, 100, s)
    assert cont_f.all() and e.exits_gyration[0] == 0
    fresh = PolyRLExploration(1, -np.ones(4), np.ones(4), cfg, seed=99)
    fresh.load_state_dict(state)
    res_a, res_f, _ = _persistent_chain_steps(fresh, 100, s)
    np.testing.assert_array_equal(res_a, cont_a)
    np.testing.assert_array_equal(res_f, cont_f)


def test_state_dict_round_trip_before_the_first_observation():
    e, cfg = _persistent_chain()
    e.reset(0)
    state = copy.deepcopy(e.state_dict())  # no observation seen yet: nothing allocated
    cont_a, cont_f, _ = _persistent_chain_steps(e, 40, np.full((1, 4), 5.0))
    fresh = PolyRLExploration(1, -np.ones(4), np.ones(4), cfg, seed=99)
    fresh.load_state_dict(state)
    res_a, res_f, _ = _persistent_chain_steps(fresh, 40, np.full((1, 4), 5.0))
    np.testing.assert_array_equal(res_a, cont_a)
    np.testing.assert_array_equal(res_f, cont_f)


def test_count_episodes_rejects_negative_counts_and_wrong_shapes():
    e = PolyRLExploration(2, -np.ones(2), np.ones(2))
    with pytest.raises(ValueError, match="counts"):
        e.count_episodes([1, -1])
    with pytest.raises(ValueError, match="counts"):
        e.count_episodes([1, 2, 3])
    e.count_episodes([0, 3])
    assert e._episodes.tolist() == [0, 3]


# --- the other strategies and the factory: gaps found by mutation testing
@pytest.mark.parametrize("kind", ["gaussian", "ou", "polyrl"])
def test_factory_passes_the_seed_to_every_kind(kind):
    def actions(seed):
        e = make_exploration(ExplorationConfig(kind=kind), 2, LOW8, HIGH8, seed=seed)
        return _drive(e, 30)[0]

    np.testing.assert_array_equal(actions(1), actions(1))
    assert not np.array_equal(actions(1), actions(2))


def test_factory_refuses_a_kind_it_does_not_build():
    # ExplorationConfig refuses unknown kinds; this guards a kind added there but not in the factory.
    cfg = ExplorationConfig()
    object.__setattr__(cfg, "kind", "boltzmann")
    message = r"^kind: 'boltzmann' is not one of 'none', 'gaussian', 'ou', 'polyrl'$"
    with pytest.raises(ValueError, match=message):
        make_exploration(cfg, 1, LOW8, HIGH8)


def test_exploring_flags_say_whether_noise_was_added():
    mid = np.tile((LOW8 + HIGH8) / 2, (2, 1))
    quiet = [NoExploration(2, LOW8, HIGH8),
             GaussianExploration(2, LOW8, HIGH8, GaussianNoiseConfig(sigma=0.0)),
             OUExploration(2, LOW8, HIGH8, OUNoiseConfig(sigma=0.0))]
    for e in quiet:
        np.testing.assert_array_equal(e.action(mid), mid)
        assert e.exploring.tolist() == [False, False], e.kind
    for e in (GaussianExploration(2, LOW8, HIGH8, GaussianNoiseConfig(sigma=0.3)),
              OUExploration(2, LOW8, HIGH8, OUNoiseConfig(sigma=0.3))):
        assert not np.array_equal(e.action(mid), mid)
        assert e.exploring.tolist() == [True, True], e.kind


def test_ou_steps_from_the_env_streams():
    # x_1 = sigma sqrt(dt) w_1, x_2 = (1 - theta dt) x_1 + sigma sqrt(dt) w_2, action = mid + half * x.
    theta, sigma, dt, seed = 0.5, 0.2, 0.1, 5
    e = OUExploration(2, LOW8, HIGH8, OUNoiseConfig(theta=theta, sigma=sigma, dt=dt), seed=seed)
    mid, half = (LOW8 + HIGH8) / 2, (HIGH8 - LOW8) / 2
    rngs = [np.random.default_rng(seeding.stream(seed, seeding.EXPLORATION, i)) for i in range(2)]
    x = np.zeros((2, 8))
    for _ in range(2):
        w = np.stack([r.standard_normal(8) for r in rngs])
        x = x - theta * x * dt + sigma * math.sqrt(dt) * w
        np.testing.assert_allclose(e.action(np.tile(mid, (2, 1))), mid + half * x, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(e.noise, x, rtol=1e-12)


def test_uniform_warmup_checks_its_steps_and_flags_nothing():
    inner = GaussianExploration(2, LOW8, HIGH8, GaussianNoiseConfig(sigma=0.3))
    with pytest.raises(ValueError, match=r"^steps: -1 is outside \[0, "):
        UniformWarmup(inner, -1)
    with pytest.raises(ValueError, match=r"^steps: 2.0 is not an integer$"):
        UniformWarmup(inner, 2.0)
    mid = np.tile((LOW8 + HIGH8) / 2, (2, 1))
    warm = UniformWarmup(inner, 3)
    warm.action(mid)
    assert warm.exploring.dtype == bool and warm.exploring.tolist() == [False, False]
    none = UniformWarmup(GaussianExploration(2, LOW8, HIGH8, GaussianNoiseConfig(sigma=0.3)), 0)
    twin = GaussianExploration(2, LOW8, HIGH8, GaussianNoiseConfig(sigma=0.3))
    np.testing.assert_array_equal(none.action(mid), twin.action(mid))  # no warm-up at all
    assert none.exploring.all()


def test_uniform_warmup_hands_the_observations_to_the_inner_strategy():
    # After the warm-up PolyRL must see the states: a stuck state ends its chain by the gyration check.
    polyrl = PolyRLExploration(1, -np.ones(2), np.ones(2), PolyRLConfig(bond_length=0.01, min_check_states=4,
                                                                        restart_prob=0.0))
    warm = UniformWarmup(polyrl, 2)
    warm.reset(0)
    for _ in range(10):
        warm.action(np.zeros((1, 2)), np.ones((1, 3)))
    assert polyrl.exits_gyration[0] == 1 and not warm.exploring[0]


def test_uniform_warmup_skip_calls_adds_to_the_calls_made():
    warm = UniformWarmup(GaussianExploration(1, LOW8, HIGH8), 10)
    mid = ((LOW8 + HIGH8) / 2)[None]
    for _ in range(3):
        warm.action(mid)
    warm.skip_calls(0)
    warm.skip_calls(-4)  # nothing to skip
    assert warm.calls == 3
    warm.skip_calls(5)
    assert warm.calls == 8
    for _ in range(2):
        warm.action(mid)
        assert not warm.exploring[0]
    warm.action(mid)
    assert warm.exploring[0]  # the 11th call is the inner strategy's


def test_uniform_warmup_reseed_replaces_both_generators_reproducibly():
    mid = np.tile((LOW8 + HIGH8) / 2, (2, 1))

    def reseeded(entropy):
        warm = UniformWarmup(GaussianExploration(2, LOW8, HIGH8, GaussianNoiseConfig(sigma=0.1)), 20, seed=0)
        if entropy is not None:
            warm.reseed(np.random.SeedSequence(entropy))
        return np.array([warm.action(mid) for _ in range(40)])

    first, again, other, plain = reseeded(5), reseeded(5), reseeded(6), reseeded(None)
    np.testing.assert_array_equal(first, again)
    for acts in (other, plain):
        assert not np.any(first[:20] == acts[:20])  # the warm-up's draws
        assert not np.any(first[20:] == acts[20:])  # the inner strategy's
