"""DDPG: target maths, polyak, UTD bookkeeping, buffers, state round trip, frozen transfer, learning."""

from __future__ import annotations

import copy

import gymnasium as gym
import numpy as np
import pytest
import torch
from torch import nn

from algos.collector import Collector
from algos.config import DDPGConfig, ExplorationConfig, NetConfig
from algos.ddpg import DDPG, compute_loss_critic
from algos.exploration import make_exploration
from algos.maths import polyak_update
from algos.storage import TransitionBatch

torch.set_num_threads(1)

SMALL = NetConfig(hidden_sizes=(16, 16), activation="relu", orthogonal_init=False)
LOW = np.array([-1.0, -2.0])
HIGH = np.array([1.0, 0.5])


def _cfg(**kw) -> DDPGConfig:
    base = dict(actor_net=SMALL, critic_net=SMALL, batch_size=32, buffer_size=5000, learning_starts=0)
    base.update(kw)
    return DDPGConfig(**base)


def _batch(t: int, n: int, obs_dim: int = 3, seed: int = 0, exploratory=None) -> TransitionBatch:
    """Random (t, n) transitions with 2-D actions inside [LOW, HIGH]."""
    rng = np.random.default_rng(seed)
    obs = rng.standard_normal((t, n, obs_dim))
    acts = rng.uniform(LOW, HIGH, size=(t, n, 2))
    return TransitionBatch(
        obs=obs,
        actions=acts,
        rewards=rng.standard_normal((t, n)),
        next_obs=obs + 0.1 * rng.standard_normal((t, n, obs_dim)),
        terminated=rng.random((t, n)) < 0.1,
        truncated=rng.random((t, n)) < 0.05,
        exploratory=np.zeros((t, n), bool) if exploratory is None else exploratory,
    )


def _params(module: nn.Module) -> dict[str, torch.Tensor]:
    return {k: v.detach().clone() for k, v in module.named_parameters()}


# --- pure maths
def test_critic_target_bootstraps_on_truncation_not_on_termination():
    class ConstQ(nn.Module):
        def __init__(self, value):
            super().__init__()
            self.value = value
            self.w = nn.Parameter(torch.zeros(()))

        def forward(self, obs, actions):
            return self.value + 0.0 * self.w + 0.0 * obs.sum(-1)

    obs = torch.zeros(3, 2)
    acts = torch.zeros(3, 1)
    rewards = torch.tensor([1.0, 2.0, 3.0])
    term = torch.tensor([0.0, 1.0, 0.0])  # row 2: truncated (bootstraps), row 1: terminated
    loss, q = compute_loss_critic(ConstQ(0.5), ConstQ(10.0), lambda s: torch.zeros(s.shape[0], 1),
                                  obs, acts, rewards, obs, term, gamma=0.9)
    y = torch.tensor([1.0 + 9.0, 2.0, 3.0 + 9.0])
    assert float(loss.detach()) == pytest.approx(float(torch.mean((0.5 - y) ** 2)))
    np.testing.assert_allclose(q.numpy(), 0.5)


def test_polyak_tau_one_copies_exactly_and_tau_blends():
    a, b = nn.Linear(4, 3), nn.Linear(4, 3)
    polyak_update(b.parameters(), a.parameters(), 1.0)
    for pa, pb in zip(a.parameters(), b.parameters(), strict=True):
        assert torch.equal(pa, pb)
    c = nn.Linear(4, 3)
    before = [p.clone() for p in c.parameters()]
    polyak_update(c.parameters(), a.parameters(), 0.25)
    for pc, p0, pa in zip(c.parameters(), before, a.parameters(), strict=True):
        torch.testing.assert_close(pc, 0.25 * pa + 0.75 * p0)


def test_ddpg_with_tau_one_targets_equal_online_after_each_step():
    algo = DDPG(3, 2, LOW, HIGH, _cfg(tau=1.0), seed=0)
    algo.update(_batch(20, 2))
    assert algo.grad_steps == 40
    for online, target in ((algo.actor, algo.actor_target), (algo.critic, algo.critic_target)):
        for p, q in zip(online.parameters(), target.parameters(), strict=True):
            assert torch.equal(p, q)


# --- bookkeeping
def test_learning_starts_and_update_to_data_ratio():
    algo = DDPG(3, 2, LOW, HIGH, _cfg(learning_starts=100, utd_ratio=0.5), seed=0)
    m = algo.update(_batch(30, 2))  # 60 stored < 100: no step, no credit
    assert m["grad_steps"] == 0 and np.isnan(m["critic_loss"]) and algo.grad_steps == 0
    m = algo.update(_batch(25, 2, seed=1))  # 110 stored: 50 new transitions * 0.5
    assert m["grad_steps"] == 25 and np.isfinite(m["critic_loss"]) and np.isfinite(m["mean_q"])
    assert m["buffer_size"] == 110


def test_fractional_utd_carries_over():
    algo = DDPG(3, 2, LOW, HIGH, _cfg(utd_ratio=0.3), seed=0)
    steps = [algo.update(_batch(5, 1, seed=s))["grad_steps"] for s in range(4)]
    assert steps == [1, 2, 1, 2]  # 1.5 -> 1 (+0.5), 2.0 -> 2, 1.5 -> 1, 2.0 -> 2
    assert algo.grad_steps == 6


def test_high_utd_and_policy_delay():
    algo = DDPG(3, 2, LOW, HIGH, _cfg(utd_ratio=4.0, policy_delay=2), seed=0)
    algo.update(_batch(10, 1))
    assert algo.grad_steps == 40 and algo.actor_steps == 20


def test_actions_stay_inside_the_box():
    algo = DDPG(3, 2, LOW, HIGH, _cfg(actor_lr=0.5), seed=0)
    algo.update(_batch(50, 2))
    obs = np.random.default_rng(0).standard_normal((100, 3)) * 1e3
    a = algo.act(obs)
    assert a.shape == (100, 2) and np.all(a >= LOW) and np.all(a <= HIGH)


def test_policy_copy_acts_like_the_learner_with_normalization():
    algo = DDPG(3, 2, LOW, HIGH, _cfg(normalize_observations=True), seed=0)
    algo.update(_batch(40, 2))
    assert algo.obs_norm is not None and algo.obs_norm.count > 50
    pol = algo.make_policy()
    algo.update(_batch(40, 2, seed=5))
    pol.load_weights(algo.policy_weights())
    obs = np.random.default_rng(1).standard_normal((7, 3)).astype(np.float32)
    np.testing.assert_allclose(pol.act(obs), algo.act(obs), rtol=1e-6, atol=1e-6)
    assert all(isinstance(v, np.ndarray) for v in algo.policy_weights().values())


def test_separate_exploration_buffer_routes_and_trains_only_the_critic_on_it():
    cfg = _cfg(exploration_buffer="separate", exploration_batch_fraction=0.25)
    algo = DDPG(3, 2, LOW, HIGH, cfg, seed=0)
    actor0 = _params(algo.actor)
    m = algo.update(_batch(10, 2, exploratory=np.ones((10, 2), bool)))
    assert m["buffer_size"] == 0 and m["exploration_buffer_size"] == 20
    assert algo.grad_steps == 20 and algo.actor_steps == 0  # B^d empty: the actor is not trained
    for k, v in _params(algo.actor).items():
        assert torch.equal(v, actor0[k])
    flags = np.zeros((10, 2), bool)
    flags[:3] = True
    m = algo.update(_batch(10, 2, seed=1, exploratory=flags))
    assert m["buffer_size"] == 14 and m["exploration_buffer_size"] == 26
    assert algo.actor_steps == 20
    mb, n_d = algo._sample()
    assert n_d == 24 and mb["obs"].shape == (32, 3)


def test_shared_buffer_keeps_the_flag():
    algo = DDPG(3, 2, LOW, HIGH, _cfg(), seed=0)
    algo.update(_batch(10, 2, exploratory=np.ones((10, 2), bool)))
    assert algo.replay_explore is None and len(algo.replay) == 20 and algo.replay.exploratory[:20].all()


def test_minibatch_reads_only_the_fields_a_step_needs_and_the_same_rows():
    algo = DDPG(3, 2, LOW, HIGH, _cfg(), seed=0)
    algo.add(_batch(10, 2))
    twin = copy.deepcopy(algo.replay)
    part = algo.replay.sample(32, ("obs", "terminated"))
    full = twin.sample(32)  # the same generator state: the same rows, whatever the fields
    assert set(part) == {"obs", "terminated"}
    np.testing.assert_array_equal(part["obs"], full["obs"])
    assert not np.shares_memory(part["obs"], algo.replay.obs)  # a copy the caller owns
    with pytest.raises(ValueError, match="unknown ReplayBuffer keys"):
        algo.replay.sample(4, ("obs", "dones"))
    mb, n_d = algo._sample()
    assert set(mb) == {"obs", "actions", "rewards", "next_obs", "terminated"} and n_d == 32
    assert all(v.dtype == torch.float32 and v.shape[0] == 32 for v in mb.values())


# --- learning signal on a tiny problem (seconds)
@pytest.mark.parametrize("matmul_dtype", ["float32", "bfloat16"])
def test_actor_finds_the_best_action_of_a_one_step_task(matmul_dtype):
    # Every transition is terminal with reward -|a - a*|^2: Q learns the reward, mu moves to a*.
    target = np.array([0.5, -1.0])
    algo = DDPG(3, 2, LOW, HIGH, _cfg(batch_size=64, actor_lr=3e-3, critic_lr=3e-3, utd_ratio=3.0,
                                      matmul_dtype=matmul_dtype), seed=1)
    rng = np.random.default_rng(0)
    for _ in range(30):
        obs = rng.standard_normal((20, 1, 3))
        acts = rng.uniform(LOW, HIGH, size=(20, 1, 2))
        algo.update(TransitionBatch(
            obs=obs, actions=acts, rewards=-np.sum((acts - target) ** 2, -1), next_obs=obs,
            terminated=np.ones((20, 1), bool), truncated=np.zeros((20, 1), bool),
            exploratory=np.zeros((20, 1), bool),
        ))
    a = algo.act(rng.standard_normal((50, 3)))
    np.testing.assert_allclose(a.mean(0), target, atol=0.15)


def test_bfloat16_steps_stay_near_the_float32_steps_and_keep_float32_state():
    """matmul_dtype="bfloat16" changes only the precision of the passes: from the same weights and
    minibatches, 10 steps move the parameters along nearly the same path (Adam's first steps are
    sign-like, so the difference is small against the change itself), and every stored tensor (parameters,
    gradients, Adam moments, targets) stays float32."""
    algos = {d: DDPG(3, 2, LOW, HIGH, _cfg(matmul_dtype=d), seed=0) for d in ("float32", "bfloat16")}
    f32_start = algos["float32"]
    start = _params(f32_start.actor) | {"c." + k: v for k, v in _params(f32_start.critic).items()}
    for algo in algos.values():
        algo.add(_batch(20, 2))
        for _ in range(10):
            cl, al, q = algo._gradient_step()
            assert np.isfinite([cl, al, q]).all()
    f32, b16 = ({**_params(a.actor), **{"c." + k: v for k, v in _params(a.critic).items()}}
                for a in (algos["float32"], algos["bfloat16"]))
    moved = torch.cat([(f32[k] - start[k]).flatten() for k in start]).norm()
    apart = torch.cat([(f32[k] - b16[k]).flatten() for k in start]).norm()
    assert moved > 0 and apart < 0.2 * moved, (float(apart), float(moved))
    b = algos["bfloat16"]
    tensors = [*b.actor.parameters(), *b.critic.parameters(), *b.actor_target.parameters(),
               *b.critic_target.parameters(), *(p.grad for p in b.critic.parameters())]
    for opt in (b.actor_optim, b.critic_optim):
        tensors += [t for st in opt.state.values() for k, t in st.items() if k != "step"]
    assert all(t.dtype == torch.float32 for t in tensors)


# --- state
def test_state_dict_round_trip_continues_bitwise():
    cfg = _cfg(normalize_observations=True, exploration_buffer="separate", utd_ratio=0.7)
    a = DDPG(3, 2, LOW, HIGH, cfg, seed=0)
    flags = np.random.default_rng(0).random((15, 2)) < 0.3
    a.update(_batch(15, 2, exploratory=flags))
    state = copy.deepcopy(a.state_dict())
    b = DDPG(3, 2, LOW, HIGH, cfg, seed=123)
    b.load_state_dict(state)
    for algo in (a, b):
        for s in range(3):
            algo.update(_batch(9, 2, seed=10 + s, exploratory=flags[:9]))
    for name in ("actor", "critic", "actor_target", "critic_target"):
        pa, pb = _params(getattr(a, name)), _params(getattr(b, name))
        for k in pa:
            assert torch.equal(pa[k], pb[k]), (name, k)
    assert a.grad_steps == b.grad_steps and a._credit == pytest.approx(b._credit)
    np.testing.assert_array_equal(a.obs_norm.mean, b.obs_norm.mean)


def test_state_without_replay_data_restores_counters():
    a = DDPG(3, 2, LOW, HIGH, _cfg(), seed=0)
    a.update(_batch(10, 2))
    b = DDPG(3, 2, LOW, HIGH, _cfg(), seed=0)
    b.load_state_dict(a.state_dict(include_replay=False))
    assert len(b.replay) == 0 and b.env_steps == 20 and b.grad_steps == a.grad_steps


# --- transfer
def test_frozen_layers_bitwise_unchanged_after_many_updates():
    src = DDPG(3, 2, LOW, HIGH, _cfg(), seed=0)
    src.update(_batch(20, 2))
    dst = DDPG(3, 2, LOW, HIGH, _cfg(critic_weight_decay=1e-2, actor_lr=1e-2, critic_lr=1e-2), seed=5)
    frozen = dst.load_pretrained(src.state_dict(), freeze=["actor.net.trunk", "critic.net.trunk.0"],
                                 residual=True)
    assert "actor.net.trunk.0.weight" in frozen and "critic.net.trunk.0.bias" in frozen
    assert "critic.net.trunk.2.weight" not in frozen
    obs = np.random.default_rng(2).standard_normal((10, 3)).astype(np.float32)
    # The residual head starts as the pretrained output layer: same function as the source.
    np.testing.assert_allclose(dst.act(obs), src.act(obs), rtol=1e-5, atol=1e-6)
    before = _params(dst.modules)
    for s in range(10):
        dst.update(_batch(20, 2, seed=100 + s))
    after = _params(dst.modules)
    assert dst.grad_steps == 400
    for k in before:
        if k in frozen:
            assert torch.equal(before[k], after[k]), k
        else:
            assert not torch.equal(before[k], after[k]), k
    groups = dst.actor_optim.param_groups + dst.critic_optim.param_groups
    opt_ids = {id(p) for g in groups for p in g["params"]}
    named = dict(dst.modules.named_parameters())
    assert not any(id(named[k]) in opt_ids for k in frozen)
    # Polyak leaves the frozen target copies equal to the online ones.
    tgt = dict(nn.ModuleDict({"actor": dst.actor_target, "critic": dst.critic_target}).named_parameters())
    for k in frozen:
        assert torch.equal(tgt[k], named[k])


def test_transfer_keeps_observation_statistics_fixed_when_layers_are_frozen():
    src = DDPG(3, 2, LOW, HIGH, _cfg(normalize_observations=True), seed=0)
    src.update(_batch(20, 2))
    for kw, fixed in (({"freeze": ["actor.net.trunk"], "residual": True}, True), ({}, False),
                      ({"freeze": ["actor.net.trunk"], "residual": True, "freeze_normalizer": False}, False)):
        dst = DDPG(3, 2, LOW, HIGH, _cfg(normalize_observations=True), seed=1)
        dst.load_pretrained(src.state_dict(), **kw)
        mean0 = dst.obs_norm.mean.copy()
        dst.update(_batch(20, 2, seed=7))
        assert dst.obs_norm.frozen is fixed and np.array_equal(dst.obs_norm.mean, mean0) is fixed, kw


def test_transfer_state_round_trip_keeps_structure_and_freezing():
    src = DDPG(3, 2, LOW, HIGH, _cfg(), seed=0)
    dst = DDPG(3, 2, LOW, HIGH, _cfg(), seed=1)
    dst.load_pretrained(src.state_dict(), freeze=["actor.net.trunk"], residual=True)
    dst.update(_batch(10, 2))
    fresh = DDPG(3, 2, LOW, HIGH, _cfg(), seed=2)
    fresh.load_state_dict(copy.deepcopy(dst.state_dict()))
    assert fresh.frozen_parameters() == dst.frozen_parameters()
    obs = np.random.default_rng(0).standard_normal((4, 3)).astype(np.float32)
    np.testing.assert_array_equal(fresh.act(obs), dst.act(obs))


def test_transfer_size_mismatch_names_both_sizes():
    src = DDPG(5, 2, LOW, HIGH, _cfg(), seed=0)
    dst = DDPG(3, 2, LOW, HIGH, _cfg(), seed=0)
    with pytest.raises(ValueError, match="observation size 5 .* observation size 3"):
        dst.load_pretrained(src.state_dict())
    src_a = DDPG(3, 3, -np.ones(3), np.ones(3), _cfg(), seed=0)
    with pytest.raises(ValueError, match="action size 3 .* action size 2"):
        dst.load_pretrained(src_a.state_dict())
    with pytest.raises(ValueError, match="matches no parameter"):
        dst.load_pretrained(DDPG(3, 2, LOW, HIGH, _cfg()).state_dict(), freeze=["actor.nope"], residual=True)


# --- config
@pytest.mark.parametrize(
    "field,value",
    [("tau", 0.0), ("gamma", 1.5), ("batch_size", 0), ("utd_ratio", 0.0), ("exploration_buffer", "both"),
     ("critic_action_layer", 2), ("learning_starts", -1), ("policy_delay", 0), ("matmul_dtype", "float16")],
)
def test_config_rejects_bad_values_naming_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        DDPGConfig(**{field: value})


# --- with the real collector and MuJoCo
def test_collector_polyrl_ddpg_on_reacher_routes_exploratory_transitions():
    env = gym.make("Reacher-v5")
    low, high = env.action_space.low, env.action_space.high
    obs_dim = env.observation_space.shape[0]
    algo = DDPG(obs_dim, 2, low, high, _cfg(exploration_buffer="separate", learning_starts=50), seed=0)
    expl = make_exploration(ExplorationConfig(kind="polyrl", polyrl=dict(bond_length=0.2, restart_prob=0.1)),
                            2, low, high, seed=0)
    col = Collector([lambda: gym.make("Reacher-v5")] * 2, algo.make_policy(), expl, seed=0)
    batch, _ = col.collect(60)
    m = algo.update(batch)
    n_expl = int(batch.exploratory.sum())
    assert 0 < n_expl < 120
    assert m["exploration_buffer_size"] == n_expl and m["buffer_size"] == 120 - n_expl
    assert m["grad_steps"] == 120 and np.isfinite(m["critic_loss"])
    assert np.all(batch.actions >= low) and np.all(batch.actions <= high)


@pytest.mark.slow
def test_ddpg_learns_pendulum():
    """Target: mean deterministic return > -400 over 5 episodes after 8000 env steps (Pendulum-v1; random
    policy ~ -1200, solved ~ -150). About 30-60 s on one core."""
    net = NetConfig(hidden_sizes=(64, 64), activation="relu", orthogonal_init=False)
    cfg = DDPGConfig(actor_net=net, critic_net=net, batch_size=128, learning_starts=1000, buffer_size=100_000)
    env = gym.make("Pendulum-v1")
    low, high = env.action_space.low, env.action_space.high
    algo = DDPG(3, 1, low, high, cfg, seed=0)
    expl = make_exploration(ExplorationConfig(kind="gaussian", gaussian={"sigma": 0.2}, warmup_steps=1000),
                            1, low, high, seed=0)
    col = Collector([lambda: gym.make("Pendulum-v1")], algo.make_policy(), expl, seed=0)
    for _ in range(8000 // 200):
        col.set_weights(algo.policy_weights())
        batch, _ = col.collect(200)
        algo.update(batch)
    returns = []
    for ep in range(5):
        obs, _ = env.reset(seed=1000 + ep)
        done, ret = False, 0.0
        while not done:
            obs, r, term, trunc, _ = env.step(algo.act(obs[None])[0])
            ret += float(r)
            done = term or trunc
        returns.append(ret)
    assert np.mean(returns) > -400, returns


# --- reference check against Stable-Baselines3
def test_gradient_steps_match_stable_baselines3_on_the_same_minibatches():
    """Same initial weights, same minibatches: our critic/actor/target updates equal SB3 DDPG's ``train()``.

    Hopper's action box is [-1, 1], where SB3's scaled actions and ours coincide (on another box SB3's
    critic sees actions scaled to [-1, 1], ours the env's own). Over hundreds of steps the two drift apart
    by float rounding that Adam amplifies where gradients vanish (a saturated tanh); 20 steps stay within it.
    """
    from stable_baselines3 import DDPG as SB3DDPG
    from stable_baselines3.common.type_aliases import ReplayBufferSamples

    env = gym.make("Hopper-v5")
    sb3 = SB3DDPG("MlpPolicy", env, learning_rate=1e-3, batch_size=32, tau=0.005, gamma=0.99,
                  policy_kwargs={"net_arch": [16, 16]}, seed=0, device="cpu", learning_starts=0)
    net = NetConfig(hidden_sizes=(16, 16), activation="relu", orthogonal_init=False)
    ours = DDPG(11, 3, env.action_space.low, env.action_space.high,
                DDPGConfig(actor_net=net, critic_net=net, batch_size=32, learning_starts=0), seed=0)

    def linears(m: nn.Module) -> list[nn.Linear]:
        return [layer for layer in m.modules() if isinstance(layer, nn.Linear)]

    def pairs():
        return ((ours.actor, sb3.actor), (ours.critic, sb3.critic), (ours.actor_target, sb3.actor_target),
                (ours.critic_target, sb3.critic_target))

    for mine, theirs in pairs()[:2]:
        for a, b in zip(linears(mine), linears(theirs), strict=True):
            with torch.no_grad():
                a.weight.copy_(b.weight)
                a.bias.copy_(b.bias)
    ours._build_optimizer()  # targets copied from the online nets (as SB3's), fresh Adam moments
    rng = np.random.default_rng(0)
    batches = [
        {"obs": rng.normal(size=(32, 11)), "actions": rng.uniform(-1, 1, size=(32, 3)),
         "rewards": 0.1 * rng.normal(size=32), "next_obs": rng.normal(size=(32, 11)),
         "terminated": (rng.random(32) < 0.1).astype(np.float64)}
        for _ in range(20)
    ]

    def t(x) -> torch.Tensor:
        return torch.as_tensor(x, dtype=torch.float32)

    sb3_batches = iter(batches)
    sb3.replay_buffer.sample = lambda batch_size, env=None: (lambda d: ReplayBufferSamples(
        t(d["obs"]), t(d["actions"]), t(d["next_obs"]), t(d["terminated"])[:, None],
        t(d["rewards"])[:, None]))(next(sb3_batches))
    sb3._setup_learn(total_timesteps=1)
    sb3.train(gradient_steps=len(batches), batch_size=32)
    our_batches = iter(batches)
    ours._sample = lambda: ({k: t(v) for k, v in next(our_batches).items()}, 32)
    for _ in batches:
        ours._gradient_step()
    for mine, theirs in pairs():
        for a, b in zip(linears(mine), linears(theirs), strict=True):
            assert torch.allclose(a.weight, b.weight, atol=1e-6) and torch.allclose(a.bias, b.bias, atol=1e-6)
