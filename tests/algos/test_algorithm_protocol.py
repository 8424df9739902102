"""TRPO and DDPG both satisfy ``algos.base.Algorithm``: the calls the cluster makes work the same on each."""

from __future__ import annotations

import copy
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from algos.base import Algorithm, WorkerPolicy
from algos.config import DDPGConfig, NetConfig, TRPOConfig
from algos.ddpg import DDPG
from algos.storage import TransitionBatch
from algos.trpo import TRPO

torch.set_num_threads(1)

OBS, ACT = 3, 2
LOW, HIGH = np.array([-1.0, -2.0], np.float32), np.array([1.0, 0.5], np.float32)
NET = NetConfig(hidden_sizes=(16, 16))
CONFIGS = {
    TRPO: TRPOConfig(policy_net=NET, value_net=NET, value_epochs=1),
    DDPG: DDPGConfig(actor_net=NET, critic_net=NET, batch_size=16, buffer_size=1000, learning_starts=0,
                     normalize_observations=True),
}
ALGOS = pytest.mark.parametrize("cls", [TRPO, DDPG], ids=["trpo", "ddpg"])


def _make(cls, seed: int = 0):
    return cls(OBS, ACT, LOW, HIGH, CONFIGS[cls], seed=seed)


def _batch(seed: int = 0, t: int = 16, n: int = 2) -> TransitionBatch:
    """Random (t, n) transitions whose executed actions are the clipped raw ones (on-policy for TRPO)."""
    rng = np.random.default_rng(seed)
    obs = rng.standard_normal((t, n, OBS)).astype(np.float32)
    raw = rng.standard_normal((t, n, ACT)).astype(np.float32)
    return TransitionBatch(
        obs=obs,
        actions=np.clip(raw, LOW, HIGH),
        rewards=rng.standard_normal((t, n)).astype(np.float32),
        next_obs=obs + 0.1 * rng.standard_normal((t, n, OBS)).astype(np.float32),
        terminated=rng.random((t, n)) < 0.1,
        truncated=rng.random((t, n)) < 0.05,
        exploratory=np.zeros((t, n), bool),
        raw_actions=raw,
    )


def _obs(seed: int = 1) -> np.ndarray:
    return np.random.default_rng(seed).standard_normal((5, OBS)).astype(np.float32)


@ALGOS
def test_satisfies_the_protocol_with_its_class_attributes(cls):
    algo = _make(cls)
    assert isinstance(algo, Algorithm)
    expected = {TRPO: ("pi", "vf", ("policy_net", "value_net"), True),
                DDPG: ("actor", "critic", ("actor_net", "critic_net"), False)}[cls]
    assert (cls.policy_root, cls.value_root, cls.net_fields, cls.on_policy) == expected
    assert set(algo.modules) == {cls.policy_root, cls.value_root}
    for field in cls.net_fields:
        assert hasattr(CONFIGS[cls], field)


@ALGOS
def test_update_with_defer_then_finish_update(cls):
    algo = _make(cls)
    metrics = algo.update(_batch(), defer=True)
    assert metrics and all(isinstance(v, float) for v in metrics.values())
    finished = algo.finish_update()
    if cls is TRPO:  # the deferred value fit
        assert "value_loss" not in metrics and set(finished) == {"value_loss"}
    else:  # nothing to defer
        assert finished == {}
    assert algo.finish_update() == {}


@ALGOS
def test_state_dict_without_replay_round_trips(cls):
    a = _make(cls)
    a.update(_batch())
    state = copy.deepcopy(a.state_dict(include_replay=False))
    assert cls.state_io_sizes(state) == (OBS, ACT)
    b = _make(cls, seed=7)
    b.load_state_dict(state)
    wa, wb = a.policy_weights(), b.policy_weights()
    assert set(wa) == set(wb) and all(np.array_equal(wa[k], wb[k]) for k in wa)
    np.testing.assert_array_equal(a.act(_obs(), deterministic=True), b.act(_obs(), deterministic=True))


@ALGOS
def test_load_pretrained_freezes_with_the_uniform_keywords(cls):
    src = _make(cls)
    src.update(_batch())
    dst = _make(cls, seed=3)
    layer = f"{cls.policy_root}.net.trunk.0"
    frozen = dst.load_pretrained(src.state_dict(), freeze=[layer], residual=True, load_critic=True,
                                 freeze_normalizer=None)
    assert frozen == sorted([f"{layer}.bias", f"{layer}.weight"])
    assert sorted(dst.frozen_parameters()) == frozen
    # the residual head starts as the pretrained output layer
    np.testing.assert_allclose(dst.act(_obs(), deterministic=True), src.act(_obs(), deterministic=True),
                               atol=1e-5)
    plain = _make(cls, seed=4)
    assert plain.load_pretrained(src.state_dict()) == [] and plain.frozen_parameters() == []


@ALGOS
def test_a_later_transfer_keeps_the_layers_frozen_already(cls):
    """load_state_dict restores the frozen names; a load_pretrained after it freezes more, never fewer."""
    src = _make(cls)
    policy_layer, value_layer = f"{cls.policy_root}.net.trunk.0", f"{cls.value_root}.net.trunk.0"
    first = _make(cls, seed=1)
    first.load_pretrained(src.state_dict(), freeze=[policy_layer])
    later = _make(cls, seed=2)
    later.load_state_dict(copy.deepcopy(first.state_dict()))
    assert later.frozen == first.frozen == [f"{policy_layer}.bias", f"{policy_layer}.weight"]
    frozen = later.load_pretrained(src.state_dict(), freeze=[value_layer])
    both = sorted(f"{layer}.{name}" for layer in (policy_layer, value_layer) for name in ("bias", "weight"))
    assert frozen == later.frozen == sorted(later.frozen_parameters()) == both


@ALGOS
@pytest.mark.parametrize("residual", [False, True])
def test_worker_policy_acts_like_the_learner(cls, residual):
    algo = _make(cls)
    if residual:
        algo.load_pretrained(_make(cls, seed=1).state_dict(), freeze=[f"{cls.policy_root}.net.trunk"],
                             residual=True)
        with torch.no_grad():  # make the residual input matter
            getattr(algo, cls.policy_root).net.head.weight[:, 16:] = 0.3
    algo.update(_batch())
    policy = cls.worker_policy(OBS, ACT, LOW, HIGH, CONFIGS[cls], residual=residual, seed=0)
    assert isinstance(policy, WorkerPolicy)
    policy.load_weights(algo.policy_weights())
    np.testing.assert_allclose(policy.act(_obs(), deterministic=True), algo.act(_obs(), deterministic=True),
                               atol=1e-6)
    executed, raw = policy.sample(_obs(), deterministic=True)
    assert executed.shape == raw.shape == (5, ACT)
    if residual:  # strict: a plain learner's weights lack the residual head
        with pytest.raises(RuntimeError):
            policy.load_weights(_make(cls).policy_weights())


def _exploration(kind: str = "none", warmup_steps: int = 0) -> SimpleNamespace:
    """Only the two attributes check_exploration reads."""
    return SimpleNamespace(kind=kind, warmup_steps=warmup_steps)


def test_trpo_refuses_exploration_and_warm_up():
    TRPO.check_exploration(CONFIGS[TRPO], _exploration())
    for kind in ("gaussian", "ou", "polyrl"):
        with pytest.raises(ValueError, match=rf"^exploration\.kind: '{kind}' does not work with TRPO"):
            TRPO.check_exploration(CONFIGS[TRPO], _exploration(kind))
    with pytest.raises(ValueError, match=r"^exploration\.warmup_steps: 100 does not work with TRPO"):
        TRPO.check_exploration(CONFIGS[TRPO], _exploration(warmup_steps=100))


def test_ddpg_refuses_a_separate_buffer_with_noise_that_flags_every_step():
    separate = DDPGConfig(exploration_buffer="separate")
    for kind in ("gaussian", "ou"):
        message = rf"^algo\.exploration_buffer: 'separate' with exploration\.kind: '{kind}'"
        with pytest.raises(ValueError, match=message):
            DDPG.check_exploration(separate, _exploration(kind))
    for cfg, kind in ((separate, "polyrl"), (separate, "none"), (DDPGConfig(), "gaussian"),
                      (DDPGConfig(), "ou")):
        DDPG.check_exploration(cfg, _exploration(kind, warmup_steps=1000))
