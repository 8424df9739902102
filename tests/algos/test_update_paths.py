"""Learning rules checked through the paths that use them, not on hand-made inputs.

Each test pins one behaviour that a single-line bug could break while every other fast test still
passes (a mutation audit found these gaps): DDPG's Bellman target as the replay buffer feeds it,
TD3's delayed target updates, TRPO's line search on the KL bound alone and its advantage
standardisation, and PolyRL's upper radius-of-gyration bound.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from torch import nn

from algos.config import DDPGConfig, NetConfig, PolyRLConfig, TRPOConfig
from algos.ddpg import DDPG
from algos.maths import backtracking_line_search
from algos.polyrl import PolyRLExploration
from algos.storage import TransitionBatch
from algos.trpo import TRPO

torch.set_num_threads(1)

OBS, ACT = 3, 2
LOW, HIGH = -np.ones(ACT), np.ones(ACT)
TINY = NetConfig(hidden_sizes=(4,), activation="relu", orthogonal_init=False)
GAMMA = 0.9


def _transitions(n: int, terminated: bool, truncated: bool, seed: int = 0) -> TransitionBatch:
    rng = np.random.default_rng(seed)
    obs = rng.standard_normal((n, 1, OBS))
    return TransitionBatch(
        obs=obs, actions=rng.uniform(-1, 1, (n, 1, ACT)), rewards=np.zeros((n, 1)),
        next_obs=obs + 0.1, terminated=np.full((n, 1), terminated), truncated=np.full((n, 1), truncated),
        exploratory=np.zeros((n, 1), bool),
    )


def _linears(module: nn.Module) -> list[nn.Linear]:
    return [m for m in module.modules() if isinstance(m, nn.Linear)]


def _ddpg(**kw) -> DDPG:
    """DDPG whose networks are set by hand so that the critic's loss on a batch is known exactly:

    Q(s, a) = 0 for the online critic; Q'(s, a) = 1 + a_0 + 2 for the target critic (a hidden unit
    relu(a_0 + 1) plus an output bias 2); the target actor outputs a_0 = tanh(0.5), the online actor
    a_0 = tanh(-0.5). With zero rewards the loss of one step is mean(y^2), y = gamma (1 - term) Q'.
    """
    base = dict(actor_net=TINY, critic_net=TINY, batch_size=8, buffer_size=100, learning_starts=0,
                utd_ratio=1 / 8, gamma=GAMMA, tau=0.5)
    algo = DDPG(OBS, ACT, LOW, HIGH, DDPGConfig(**{**base, **kw}), seed=0)
    with torch.no_grad():
        for net in (algo.critic, algo.critic_target, algo.actor, algo.actor_target):
            for p in net.parameters():
                p.zero_()
        first, last = _linears(algo.critic_target)
        first.weight[0, OBS + 0] = 1.0  # the action's first component enters hidden unit 0
        first.bias[0] = 1.0
        last.weight[0, 0] = 1.0
        last.bias[0] = 2.0
        _linears(algo.actor_target)[-1].bias[0] = 0.5
        _linears(algo.actor)[-1].bias[0] = -0.5
    return algo


TARGET_Q = 1.0 + math.tanh(0.5) + 2.0  # Q'(s', mu'(s')) of _ddpg, for every s'


@pytest.mark.parametrize(("terminated", "truncated", "bootstrap"), [
    (False, True, True),    # a time limit: the next state's value counts (Pardo et al. 2018)
    (True, False, False),   # a terminal state: it does not
    (True, True, False),    # both flags (the env ended it on the last allowed step): terminal wins
    (False, False, True),
])
def test_the_critic_target_of_replayed_transitions(terminated, truncated, bootstrap):
    algo = _ddpg()
    metrics = algo.update(_transitions(8, terminated, truncated))
    assert metrics["grad_steps"] == 1
    y = GAMMA * TARGET_Q if bootstrap else 0.0
    # uses the target critic AND the target actor: the online critic is 0, the online actor's action
    # would give 1 + tanh(-0.5) + 2
    assert metrics["critic_loss"] == pytest.approx(y * y, rel=1e-5)


def test_a_mixed_minibatch_keeps_each_transitions_own_flag_and_bootstraps_only_the_others():
    algo = _ddpg(batch_size=64, buffer_size=64, utd_ratio=1 / 64)
    data = _transitions(64, terminated=False, truncated=False)
    data.terminated[::2] = True      # every other transition terminal
    data.truncated[1::4] = True      # a quarter truncated, and not terminal: bootstrapped
    metrics = algo.update(data)
    assert metrics["grad_steps"] == 1
    mb, _ = algo._sample()
    sampled = mb["terminated"].numpy()
    for action, term in zip(mb["actions"].numpy().astype(np.float64), sampled, strict=True):
        distance = np.abs(data.actions[:, 0] - action).max(axis=1)
        row = int(distance.argmin())  # the stored transition this row of the minibatch came from
        assert distance[row] < 1e-6 and bool(data.terminated[row, 0]) == bool(term)
    assert 0.0 < sampled.mean() < 1.0
    # the update's own minibatch: its loss is the bootstrapped fraction times (gamma Q')^2
    frac = metrics["critic_loss"] / (GAMMA * TARGET_Q) ** 2
    assert 0.2 < frac < 0.8
    assert frac * 64 == pytest.approx(round(frac * 64), abs=1e-3)  # a whole number of bootstrapped rows


def _snapshot(module: nn.Module) -> list[torch.Tensor]:
    return [p.detach().clone() for p in module.parameters()]


def _same(a: list[torch.Tensor], b: list[torch.Tensor]) -> bool:
    return all(torch.equal(x, y) for x, y in zip(a, b, strict=True))


def test_with_policy_delay_the_targets_move_only_on_actor_steps():
    algo = DDPG(OBS, ACT, LOW, HIGH, DDPGConfig(actor_net=TINY, critic_net=TINY, batch_size=8,
                                                 learning_starts=0, utd_ratio=1 / 8, policy_delay=3,
                                                 tau=0.5), seed=0)
    moved = []
    for step in range(1, 7):
        targets = _snapshot(algo.critic_target) + _snapshot(algo.actor_target)
        actor = _snapshot(algo.actor)
        algo.update(_transitions(8, False, True, seed=step))
        assert algo.grad_steps == step
        after = _snapshot(algo.critic_target) + _snapshot(algo.actor_target)
        moved.append(not _same(targets, after))
        assert (not _same(actor, _snapshot(algo.actor))) == (step % 3 == 0)
    assert moved == [False, False, True, False, False, True]
    assert algo.actor_steps == 2


# ------------------------------------------------------------------ TRPO


def test_the_line_search_rejects_a_step_that_improves_the_surrogate_but_breaks_the_kl_bound():
    # The surrogate improves at every fraction; only the KL (= x^2) decides: 1 -> 0.5 -> 0.25 (kl 0.0625).
    calls = []

    def evaluate(x):
        calls.append(float(x[0]))
        return 1.0 + float(x[0]), float(x[0]) ** 2

    x, steps, ok, surr, kl = backtracking_line_search(
        evaluate, torch.zeros(1), torch.ones(1), surrogate_before=0.0, max_kl=0.1, backtrack=0.5,
        max_steps=10)
    assert ok and steps == 3 and calls == [1.0, 0.5, 0.25]
    assert float(x[0]) == 0.25 and kl == 0.0625 and surr == 1.25
    # at the bound itself the step is accepted (kl <= max_kl)
    _, steps, ok, _, kl = backtracking_line_search(
        evaluate, torch.zeros(1), torch.ones(1), surrogate_before=0.0, max_kl=0.25, backtrack=0.5)
    assert ok and steps == 2 and kl == 0.25
    # an equal surrogate is no improvement
    _, _, ok, _, _ = backtracking_line_search(
        lambda x: (0.0, 0.0), torch.zeros(1), torch.ones(1), surrogate_before=0.0, max_kl=1.0, max_steps=3)
    assert not ok


def _trpo_batch(t: int = 64, n: int = 2, seed: int = 0, reward_scale: float = 1.0) -> TransitionBatch:
    rng = np.random.default_rng(seed)
    obs = rng.standard_normal((t, n, OBS))
    raw = rng.standard_normal((t, n, ACT))
    return TransitionBatch(
        obs=obs, actions=np.clip(raw, LOW, HIGH), raw_actions=raw,
        rewards=reward_scale * (3.0 + rng.standard_normal((t, n))), next_obs=obs + 0.1,
        terminated=np.zeros((t, n), bool), truncated=np.zeros((t, n), bool),
        exploratory=np.zeros((t, n), bool),
    )


@pytest.mark.parametrize("normalize", [True, False])
def test_trpo_standardises_the_advantages_it_steps_on(normalize):
    net = NetConfig(hidden_sizes=(8,), activation="tanh")
    algo = TRPO(OBS, ACT, LOW, HIGH, TRPOConfig(policy_net=net, value_net=net, value_epochs=1,
                                                 normalize_advantages=normalize), seed=0)
    seen = []
    step = algo._policy_step
    algo._policy_step = lambda obs, acts, adv: seen.append(adv.clone()) or step(obs, acts, adv)
    metrics = algo.update(_trpo_batch())
    (adv,) = seen
    if normalize:
        assert float(adv.mean()) == pytest.approx(0.0, abs=1e-6)
        assert float(adv.std()) == pytest.approx(1.0, rel=1e-4)
    else:  # the raw GAE advantages: rewards around 3 and values near 0 give a clearly positive mean
        assert float(adv.mean()) == pytest.approx(metrics["advantage_mean"], rel=1e-6)
        assert float(adv.mean()) > 1.0


# ------------------------------------------------------------------ PolyRL


def _straight_line(config: PolyRLConfig, steps: int = 40) -> PolyRLExploration:
    """Feed a chain states on a straight line (a steady slide or fall): far more spread than the
    chain's low persistence predicts."""
    e = PolyRLExploration(1, LOW, HIGH, config, seed=0)
    e.reset(0)
    for t in range(steps):
        e.action(np.zeros((1, ACT)), np.array([[0.3 * t, 0.0, 0.0]]))
    return e


def test_a_chain_ends_when_the_states_spread_beyond_the_upper_gyration_bound():
    cfg = PolyRLConfig(bond_length=0.05, persistence_length=0.05, epsilon=0.5, min_check_states=5,
                       restart_prob=0.0, max_chain_length=0)
    e = _straight_line(cfg)
    assert e.exits_gyration[0] == 1 and e.exits_box[0] == 0 and not e.in_chain[0]
    # it was the upper bound: a straight line of n states has Rg^2 / b^2 = (n^2 - 1) / 12
    n = cfg.min_check_states
    lower, upper = e.gyration_bounds(n, 0.3**2)
    assert lower < 0.3**2 * (n * n - 1) / 12


def test_without_an_upper_bound_the_same_straight_line_keeps_the_chain():
    cfg = PolyRLConfig(bond_length=0.05, persistence_length=0.05, epsilon=1.0, min_check_states=5,
                       restart_prob=0.0, max_chain_length=0)
    e = _straight_line(cfg)
    assert e.exits_gyration[0] == 0 and (e.in_chain[0] or e.exits_box[0] == 1)


# ------------------------------------------------------------------ DDPG bookkeeping (mutation survivors)

METRIC_KEYS = {"critic_loss", "actor_loss", "mean_q", "grad_steps", "buffer_size", "exploration_buffer_size"}


def _plain_ddpg(**kw) -> DDPG:
    base = dict(actor_net=TINY, critic_net=TINY, batch_size=8, buffer_size=200, learning_starts=0)
    return DDPG(OBS, ACT, LOW, HIGH, DDPGConfig(**{**base, **kw}), seed=0)


def test_ddpg_update_metrics_name_and_value_every_field():
    algo = _plain_ddpg(policy_delay=2, utd_ratio=1.0)
    m = algo.update(_transitions(1, False, False))  # one step: a critic step, no actor step yet
    assert set(m) == METRIC_KEYS
    assert m["grad_steps"] == 1 and m["buffer_size"] == 1 and m["exploration_buffer_size"] == 0
    assert math.isfinite(m["critic_loss"]) and math.isfinite(m["mean_q"]) and math.isnan(m["actor_loss"])
    m = algo.update(_transitions(1, False, False, seed=1))  # the second step is an actor step
    assert math.isfinite(m["actor_loss"])


def test_ddpg_update_without_a_batch_adds_nothing_and_earns_no_steps():
    algo = _plain_ddpg(utd_ratio=1.0)
    algo.update(_transitions(4, False, False))
    m = algo.update(None)
    assert m["grad_steps"] == 0 and m["buffer_size"] == 4 and algo.env_steps == 4


@pytest.mark.parametrize(("learning_starts", "first", "steps"), [(0, 1, 1), (1, 1, 1), (5, 5, 5), (5, 4, 0)])
def test_ddpg_learning_starts_at_exactly_that_many_transitions(learning_starts, first, steps):
    algo = _plain_ddpg(learning_starts=learning_starts, utd_ratio=1.0)
    assert algo.update(_transitions(first, False, False))["grad_steps"] == steps


@pytest.mark.parametrize(("fraction", "n_d"), [(0.0, 8), (0.25, 6), (1.0, 1)])
def test_the_exploration_share_of_a_minibatch_keeps_at_least_one_policy_row(fraction, n_d):
    algo = _plain_ddpg(exploration_buffer="separate", exploration_batch_fraction=fraction, utd_ratio=1e-9)
    data = _transitions(10, False, False)
    algo.add(data)
    explore = _transitions(1, False, False, seed=3)
    explore.exploratory[:] = True
    algo.add(explore)  # B^e holds exactly one transition: it is used
    assert algo._sample()[1] == n_d
    before = algo.actor_steps
    algo._gradient_step()
    assert algo.actor_steps == before + 1  # even a single policy row trains the actor


def _grad_norm(module: nn.Module) -> float:
    grads = [p.grad.flatten() for p in module.parameters() if p.grad is not None]
    return float(torch.cat(grads).norm()) if grads else 0.0


def test_ddpg_clips_the_gradients_it_steps_with():
    algo = _plain_ddpg(max_grad_norm=1e-3)
    algo.add(_transitions(8, False, False))
    algo._gradient_step()
    assert 0.0 < _grad_norm(algo.critic) <= 1e-3 * (1 + 1e-4)
    assert 0.0 < _grad_norm(algo.actor) <= 1e-3 * (1 + 1e-4)
    free = _plain_ddpg(max_grad_norm=0.0)  # 0: no clipping
    free.add(_transitions(8, False, False))
    free._gradient_step()
    assert _grad_norm(free.critic) > 1e-2


def test_ddpg_add_takes_a_mapping_checks_each_shape_and_counts_every_transition():
    algo = _plain_ddpg()
    flat = _transitions(5, False, True).flatten()
    assert algo.add(dict(flat)) == 5 and algo.add(_transitions(1, False, False)) == 1
    assert algo.env_steps == 6 and algo.buffer_size == 6
    bad = dict(flat, actions=np.zeros((5, ACT + 1)))  # only the actions are wrong
    with pytest.raises(ValueError, match=r"expected \(B, 3\)/\(B, 2\)"):
        algo.add(bad)
    with pytest.raises(ValueError, match=r"expected \(B, 3\)/\(B, 2\)"):
        algo.add(dict(flat, obs=np.zeros((5, OBS + 1)), next_obs=np.zeros((5, OBS + 1))))
    assert algo.env_steps == 6
