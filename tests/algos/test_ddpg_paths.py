"""DDPG behaviours pinned through the paths that use them (a mutation audit of algos/ddpg.py found these
gaps): the constructor's checks and their messages, the default config, one-dimensional boxes,
``act``'s shape check and dtype, the configured critic wiring, weight decay and observation clip (learner
and worker copy), the float32 / bfloat16 precision contexts, the actor's policy rows of a mixed
minibatch, the seeding of the exploration buffer's sampler, ``add``'s routing of dict batches and of
empty ones, ``load_state_dict``'s size check and older or differently laid out states, the defaults and
sources of ``load_pretrained`` (critic, residual heads, the action joining a hidden layer, missing
statistics, which network a size error names) and ``state_io_sizes``. Small networks and hand-made
batches: every test runs well under a second."""

from __future__ import annotations

import copy
import warnings

import numpy as np
import pytest
import torch

from algos.config import DDPGConfig, NetConfig, TRPOConfig
from algos.ddpg import DDPG
from algos.storage import TransitionBatch

torch.set_num_threads(1)

OBS, ACT = 3, 2
LOW, HIGH = np.array([-1.0, -2.0]), np.array([1.0, 0.5])
NET = NetConfig(hidden_sizes=(8,), activation="relu", orthogonal_init=False)
NET2 = NetConfig(hidden_sizes=(8, 8), activation="relu", orthogonal_init=False)


CRITIC_SIZE_ERROR = r"^DDPG\.load_pretrained \(critic\): pretrained observation size 5 "


def _cfg(**kw) -> DDPGConfig:
    base = dict(actor_net=NET, critic_net=NET, batch_size=8, buffer_size=256, learning_starts=0)
    return DDPGConfig(**{**base, **kw})


def _algo(cfg: DDPGConfig | None = None, seed: int = 0, obs_dim: int = OBS, act_dim: int = ACT) -> DDPG:
    low, high = (LOW, HIGH) if act_dim == ACT else (-np.ones(act_dim), np.ones(act_dim))
    return DDPG(obs_dim, act_dim, low, high, _cfg() if cfg is None else cfg, seed=seed)


def _batch(t: int = 10, n: int = 2, seed: int = 0, exploratory=None, obs_dim: int = OBS) -> TransitionBatch:
    rng = np.random.default_rng(seed)
    obs = rng.standard_normal((t, n, obs_dim))
    return TransitionBatch(
        obs=obs, actions=rng.uniform(LOW, HIGH, size=(t, n, ACT)), rewards=rng.standard_normal((t, n)),
        next_obs=obs + 0.1 * rng.standard_normal((t, n, obs_dim)), terminated=rng.random((t, n)) < 0.1,
        truncated=np.zeros((t, n), bool),
        exploratory=np.zeros((t, n), bool) if exploratory is None else exploratory,
    )


def _flat(n: int, seed: int = 0, **extra) -> dict[str, np.ndarray]:
    """A dict batch of ``n`` flat transitions (the Mapping path of ``add``), without exploratory flags."""
    rng = np.random.default_rng(seed)
    obs = rng.standard_normal((n, OBS)).astype(np.float32)
    return {"obs": obs, "actions": rng.uniform(LOW, HIGH, size=(n, ACT)), "rewards": rng.standard_normal(n),
            "next_obs": obs + 0.1, "terminated": np.zeros(n, bool), "truncated": np.zeros(n, bool), **extra}


def _params(module: torch.nn.Module) -> list[torch.Tensor]:
    return [p.detach().clone() for p in module.parameters()]


def _same(a, b) -> bool:
    a, b = list(a), list(b)
    return len(a) == len(b) and all(torch.equal(x, y) for x, y in zip(a, b, strict=True))


def _obs(n: int = 6, seed: int = 1, scale: float = 1.0) -> np.ndarray:
    return (scale * np.random.default_rng(seed).standard_normal((n, OBS))).astype(np.float32)


# ------------------------------------------------------------------ construction and acting


def test_constructor_defaults_sizes_of_one_and_scalar_bounds():
    algo = DDPG(OBS, ACT, LOW, HIGH)  # no config: DDPGConfig's defaults
    assert algo.config == DDPGConfig()
    one = DDPG(1, 1, -2.0, 2.0, _cfg(), seed=0)  # a one-dimensional box may come as scalars
    a = one.act(np.full((4, 1), 3.0))
    assert a.shape == (4, 1) and np.all(np.abs(a) <= 2.0)


def test_constructor_errors_name_the_bad_argument():
    with pytest.raises(ValueError, match="config must be a DDPGConfig, got TRPOConfig"):
        DDPG(OBS, ACT, LOW, HIGH, TRPOConfig())
    for obs_dim, act_dim, message in ((3.0, ACT, "obs_dim=3.0 must be an integer >= 1"),
                                      (0, ACT, "obs_dim=0 must be an integer >= 1"),
                                      (OBS, True, "act_dim=True must be an integer >= 1")):
        with pytest.raises(ValueError, match=message):
            DDPG(obs_dim, act_dim, LOW, HIGH, _cfg())
    # one bound of the wrong size is enough
    box = r"action_low/action_high must have shape \(2,\), got \(3,\), \(2,\)"
    with pytest.raises(ValueError, match=box):
        DDPG(OBS, ACT, np.zeros(3) - 1, HIGH, _cfg())


def test_act_checks_the_observation_shape_and_returns_float32():
    algo = _algo()
    for bad in (np.zeros((4, OBS + 1)), np.zeros(OBS)):
        with pytest.raises(ValueError, match=r"obs must have shape \(N, 3\)"):
            algo.act(bad)
    assert algo.act(_obs().astype(np.float64)).dtype == np.float32


def test_check_exploration_says_what_to_use_instead():
    with pytest.raises(ValueError, match=r"use exploration_buffer: shared, or kind: polyrl \(whose "
                                         r"policy-controlled steps fill B\^d\)$"):
        DDPG.check_exploration(_cfg(exploration_buffer="separate"), type("E", (), {"kind": "ou"})())


# ------------------------------------------------------------------ configured networks and optimizers


def test_the_critic_takes_the_action_at_the_configured_hidden_layer():
    algo = _algo(_cfg(critic_net=NET2, critic_action_layer=1))
    assert algo.critic.action_layer == 1
    assert algo.critic.obs_net[0].weight.shape == (8, OBS)  # the observation alone enters first
    assert algo.critic.net.trunk[0].weight.shape == (8, 8 + ACT)


def test_critic_weight_decay_changes_the_critic_step():
    plain, decayed = _algo(), _algo(_cfg(critic_weight_decay=0.5))
    assert _same(plain.critic.parameters(), decayed.critic.parameters())
    for algo in (plain, decayed):
        algo.add(_batch())
        algo._gradient_step()
    assert not _same(plain.critic.parameters(), decayed.critic.parameters())


def test_normalized_observations_are_clipped_at_obs_clip():
    algo = _algo(_cfg(normalize_observations=True, obs_clip=0.5))
    algo.add(_batch())
    far = np.concatenate([np.full((1, OBS), 1e4), np.full((1, OBS), -1e4)]).astype(np.float32)
    np.testing.assert_array_equal(algo._norm_obs(far).numpy(), [[0.5] * OBS, [-0.5] * OBS])


def test_worker_policy_built_from_the_config_acts_like_the_learner():
    """Defaults (plain actor, no residual head) and the config's normalizer with its clip: after the
    strict first load_weights the worker acts as the learner, also on far-out observations."""
    for cfg in (_cfg(normalize_observations=True, obs_clip=0.5), _cfg()):
        algo = _algo(cfg)
        algo.update(_batch())
        worker = DDPG.worker_policy(OBS, ACT, LOW, HIGH, cfg)
        worker.load_weights(algo.policy_weights())
        for obs in (_obs(), _obs(scale=1e4)):
            np.testing.assert_allclose(worker.act(obs), algo.act(obs), rtol=1e-6, atol=1e-6)


# ------------------------------------------------------------------ gradient steps


def test_float32_steps_run_plain_and_bfloat16_steps_under_autocast():
    obs, act = torch.zeros(4, OBS), torch.zeros(4, ACT)
    f32, b16 = _algo(), _algo(_cfg(matmul_dtype="bfloat16"))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # e.g. "CPU autocast ... target dtype is not supported"
        with f32._precision():
            assert f32.critic(obs, act).dtype == torch.float32
        f32.add(_batch())
        f32._gradient_step()
    with b16._precision():
        assert b16.critic(obs, act).dtype == torch.bfloat16


def test_the_actor_learns_only_from_the_policy_rows_of_a_mixed_minibatch():
    """batch 4, exploration fraction 1/4: 3 rows from B^d (as many as the observation has entries) and 1
    from B^e. The actor loss a step reports is -mean Q(s, mu(s)) over the 3 B^d rows only, with the
    critic after its step and the actor before its own."""
    algo = _algo(_cfg(exploration_buffer="separate", batch_size=4, exploration_batch_fraction=0.25))
    flags = np.zeros((10, 2), bool)
    flags[::2] = True
    algo.add(_batch(exploratory=flags))
    twin = copy.deepcopy(algo)  # same sampler states: the same minibatch
    mb, n_d = twin._sample()
    assert n_d == 3 == OBS and mb["obs"].shape[0] == 4
    _, actor_loss, _ = algo._gradient_step()
    with torch.no_grad():
        rows = mb["obs"][:n_d]
        expected = -algo.critic(rows, twin.actor(rows)).mean().item()
        everything = -algo.critic(mb["obs"], twin.actor(mb["obs"])).mean().item()
    assert actor_loss == pytest.approx(expected, rel=1e-6, abs=1e-7)
    assert everything != pytest.approx(expected, rel=1e-4)


def test_the_exploration_buffer_sampler_follows_the_seed():
    cfg = _cfg(exploration_buffer="separate")
    flags = np.ones((10, 2), bool)
    draws = []
    for seed in (3, 3, 4):
        algo = _algo(cfg, seed=seed)
        algo.add(_batch(exploratory=flags))
        draws.append(algo.replay_explore.sample(16, ("obs",))["obs"])
    np.testing.assert_array_equal(draws[0], draws[1])
    assert not np.array_equal(draws[0], draws[2])


# ------------------------------------------------------------------ adding batches


def test_add_routes_dict_batches_by_flags_of_any_dtype_and_stores_the_flags():
    algo = _algo(_cfg(exploration_buffer="separate"))
    assert algo.add(_flat(6)) == 6  # no flags: policy transitions
    assert len(algo.replay) == 6 and len(algo.replay_explore) == 0
    flags = np.array([[1], [0], [1], [0], [0], [0]], np.uint8)  # (B, 1) integers
    batch = _flat(6, seed=1, exploratory=flags)
    assert algo.add(batch) == 6
    assert len(algo.replay) == 10 and len(algo.replay_explore) == 2
    np.testing.assert_array_equal(algo.replay_explore.obs[:2], batch["obs"][[0, 2]])
    np.testing.assert_array_equal(algo.replay.obs[6:10], batch["obs"][[1, 3, 4, 5]])
    assert algo.replay_explore.exploratory[:2].all() and not algo.replay.exploratory[:10].any()


def test_an_empty_batch_adds_nothing_and_earns_no_step():
    algo = _algo()
    algo.add(_batch())
    empty = {k: v[:0] for k, v in _flat(1).items()}
    assert algo.add(empty) == 0
    m = algo.update(empty)
    assert m["grad_steps"] == 0 and algo.grad_steps == 0 and algo.env_steps == 20


# ------------------------------------------------------------------ state


def test_load_state_dict_refuses_other_sizes_naming_both():
    dst = _algo()
    with pytest.raises(ValueError, match=r"^DDPG\.load_state_dict: pretrained observation size 5 != .* 3$"):
        dst.load_state_dict(_algo(obs_dim=5).state_dict())
    with pytest.raises(ValueError, match=r"^DDPG\.load_state_dict: pretrained action size 3 != .* 2$"):
        dst.load_state_dict(_algo(act_dim=3).state_dict())


def test_load_state_dict_reads_a_state_saved_before_sizes_residual_and_frozen_existed():
    src = _algo()
    src.update(_batch())
    state = copy.deepcopy(src.state_dict())
    for key in ("sizes", "residual", "frozen"):
        del state[key]
    dst = _algo(seed=9)
    dst.load_state_dict(state)
    assert dst.frozen == [] and dst.grad_steps == src.grad_steps
    np.testing.assert_array_equal(dst.act(_obs()), src.act(_obs()))


def test_load_state_dict_across_normalizer_and_buffer_layouts():
    """A state without normalizer or exploration buffer leaves the learner's own; a learner without them
    ignores the state's."""
    plain_cfg = _cfg()
    rich_cfg = _cfg(normalize_observations=True, exploration_buffer="separate")
    plain, rich = _algo(plain_cfg), _algo(rich_cfg, seed=1)
    plain.update(_batch())
    rich.update(_batch(seed=1, exploratory=np.ones((10, 2), bool)))
    mean, n_explore = rich.obs_norm.mean.copy(), len(rich.replay_explore)
    rich.load_state_dict(copy.deepcopy(plain.state_dict()))
    np.testing.assert_array_equal(rich.obs_norm.mean, mean)
    assert len(rich.replay_explore) == n_explore and len(rich.replay) == 20
    other = _algo(_cfg(normalize_observations=True, exploration_buffer="separate"), seed=2)
    other.update(_batch(seed=2, exploratory=np.ones((10, 2), bool)))
    plain.load_state_dict(copy.deepcopy(other.state_dict()))
    assert plain.obs_norm is None and plain.replay_explore is None and plain.grad_steps == other.grad_steps


def test_state_io_sizes_prefers_the_sizes_entry_and_falls_back_to_the_actor():
    state = _algo(obs_dim=5, act_dim=3).state_dict()
    assert DDPG.state_io_sizes(state) == (5, 3)
    older = {k: v for k, v in state.items() if k != "sizes"}
    assert DDPG.state_io_sizes(older) == (5, 3)
    assert DDPG.state_io_sizes({"sizes": {"obs_dim": 7, "act_dim": 4}, "actor": {}}) == (7, 4)


# ------------------------------------------------------------------ transfer


def test_load_pretrained_by_default_copies_the_critic_and_adds_no_residual_head():
    src = _algo()
    src.update(_batch())
    dst = _algo(seed=1)
    assert dst.load_pretrained(src.state_dict()) == []
    assert _same(dst.critic.parameters(), src.critic.parameters())
    assert _same(dst.actor.parameters(), src.actor.parameters())
    assert dst.state_dict()["residual"] == {"actor": False, "critic": False}


def test_load_pretrained_of_a_residual_source_makes_the_learner_residual():
    src = _algo()
    mid = _algo(seed=1)
    mid.load_pretrained(src.state_dict(), residual=True)
    mid.update(_batch())  # the heads now differ from the plain output layers
    dst = _algo(seed=2)
    dst.load_pretrained(mid.state_dict())
    assert dst.state_dict()["residual"] == {"actor": True, "critic": True}
    np.testing.assert_array_equal(dst.act(_obs()), mid.act(_obs()))
    assert _same(dst.critic.parameters(), mid.critic.parameters())


def test_load_pretrained_with_the_action_joining_a_hidden_layer():
    cfg = _cfg(critic_net=NET2, critic_action_layer=1)
    src = _algo(cfg)
    src.update(_batch())
    dst = _algo(cfg, seed=1)
    dst.load_pretrained(src.state_dict())
    assert _same(dst.critic.parameters(), src.critic.parameters())
    state = dict(src.state_dict(), critic=_algo(cfg, obs_dim=5).state_dict()["critic"])
    with pytest.raises(ValueError, match=CRITIC_SIZE_ERROR):
        dst.load_pretrained(state)
    # a critic of another action size (the actor's sizes match): named, not a torch size error
    state = dict(src.state_dict(), critic=_algo(cfg, act_dim=ACT + 1).state_dict()["critic"])
    with pytest.raises(ValueError, match=rf"^DDPG\.load_pretrained \(critic\): pretrained action size "
                                         rf"{ACT + 1} != this algorithm's action size {ACT}$"):
        dst.load_pretrained(state)


def test_load_pretrained_with_a_deep_observation_branch_reads_its_last_layer():
    """Six hidden layers of falling widths before the action joins: the observation branch's output is its
    last Linear (obs_net.10), which neither the first (obs_net.0) nor the lexicographic last (obs_net.8)
    is; taking another would turn a matching critic into a size error."""
    deep = NetConfig(hidden_sizes=(16, 15, 14, 13, 12, 11, 10), activation="relu", orthogonal_init=False)
    cfg = _cfg(critic_net=deep, critic_action_layer=6)
    src = _algo(cfg)
    assert "obs_net.10.weight" in src.state_dict()["critic"]
    dst = _algo(cfg, seed=1)
    dst.load_pretrained(src.state_dict())
    assert _same(dst.critic.parameters(), src.critic.parameters())


def test_load_pretrained_size_errors_name_the_network():
    dst = _algo()
    with pytest.raises(ValueError, match=r"^DDPG\.load_pretrained \(actor\): pretrained observation size 5 "):
        dst.load_pretrained(_algo(obs_dim=5).state_dict())
    state = dict(_algo().state_dict(), critic=_algo(obs_dim=5).state_dict()["critic"])
    with pytest.raises(ValueError, match=CRITIC_SIZE_ERROR):
        dst.load_pretrained(state)


def test_load_pretrained_from_a_source_without_observation_statistics_keeps_the_learners():
    plain = _algo()
    norm = _algo(_cfg(normalize_observations=True), seed=1)
    norm.add(_batch(seed=3))
    mean = norm.obs_norm.mean.copy()
    norm.load_pretrained(plain.state_dict())
    np.testing.assert_array_equal(norm.obs_norm.mean, mean)
    plain.load_pretrained(norm.state_dict())  # statistics the learner has no place for: ignored
    assert plain.obs_norm is None
