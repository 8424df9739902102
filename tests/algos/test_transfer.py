"""Frozen-layer transfer with the thesis' residual observation input (section 4.9)."""

from __future__ import annotations

import copy
import pickle
import re

import gymnasium as gym
import numpy as np
import pytest
import torch

from algos import transfer
from algos.collector import Collector
from algos.config import NetConfig, TRPOConfig
from algos.maths import polyak_update
from algos.networks import MLP, QCritic, build_deterministic_actor, build_gaussian_policy
from algos.normalizer import RunningMeanStd
from algos.policy import GaussianActorPolicy
from algos.trpo import TRPO

torch.set_num_threads(1)

CFG = TRPOConfig(policy_net=NetConfig((32, 32)), value_net=NetConfig((32, 32)), value_epochs=2)
LOW, HIGH = np.array([-2.0], np.float32), np.array([2.0], np.float32)


def _pendulum_run(seed: int = 0, iters: int = 2) -> tuple[TRPO, Collector]:
    algo = TRPO(3, 1, LOW, HIGH, CFG, seed=seed)
    col = Collector([lambda: gym.make("Pendulum-v1")] * 2, algo.make_policy(), seed=seed)
    for _ in range(iters):
        col.set_weights(algo.policy_weights())
        algo.update(col.collect(128)[0])
    return algo, col


def _train(algo: TRPO, col: Collector, iters: int) -> None:
    for _ in range(iters):
        col.set_weights(algo.policy_weights())
        algo.update(col.collect(128)[0])


def _snapshot(module: torch.nn.Module) -> dict[str, torch.Tensor]:
    return {n: p.detach().clone() for n, p in module.named_parameters()}


@pytest.fixture(scope="module")
def pretrained(tmp_path_factory):
    algo, _ = _pendulum_run(seed=0, iters=2)
    path = tmp_path_factory.mktemp("pre") / "pretrained.pt"
    torch.save({"learner": {"algo": algo.state_dict(), "version": 2}}, path)
    return algo, path


def test_residualize_reproduces_the_mlp_exactly():
    m = MLP(5, 3, (16, 16))
    with torch.no_grad():
        m.out.weight.normal_(generator=torch.Generator().manual_seed(0))
    r = transfer.residualize(m)
    x = torch.randn(10, 5, generator=torch.Generator().manual_seed(1))
    assert torch.allclose(r(x), m(x), atol=1e-6)
    assert r.head.in_features == 16 + 5 and torch.all(r.head.weight[:, 16:] == 0)
    assert transfer.residualize(r) is r
    with pytest.raises(ValueError, match="MLP"):
        transfer.residualize(torch.nn.Linear(2, 2))


def test_residual_transfer_starts_at_the_pretrained_policy_and_freezes_the_trunk(pretrained):
    src, path = pretrained
    algo = TRPO(3, 1, LOW, HIGH, CFG, seed=7)
    frozen = algo.load_pretrained(path, freeze=["pi.net.trunk"], residual=True)
    assert frozen == sorted(f"pi.net.trunk.{i}.{k}" for i in (0, 2) for k in ("weight", "bias"))
    obs = np.random.default_rng(0).normal(size=(20, 3)).astype(np.float32)
    assert np.allclose(algo.act(obs, deterministic=True), src.act(obs, deterministic=True), atol=1e-5)
    assert np.allclose(algo.obs_norm.mean, src.obs_norm.mean)
    # Trainable vector of the FVP/CG: head + log_std only.
    n_trainable = sum(p.numel() for p in transfer.trainable_parameters(algo.pi))
    assert n_trainable == (32 + 3) * 1 + 1 + 1


def test_frozen_parameters_bitwise_unchanged_after_many_trpo_updates(pretrained):
    _, path = pretrained
    algo = TRPO(3, 1, LOW, HIGH, CFG, seed=1)
    algo.load_pretrained(path, freeze=["pi.net.trunk", "vf.net.trunk.0"], residual=True)
    frozen_names = set(algo.frozen_parameters())
    assert "vf.net.trunk.0.weight" in frozen_names and "vf.net.trunk.2.weight" not in frozen_names
    vf_opt_params = {id(p) for g in algo.vf_opt.param_groups for p in g["params"]}
    named = dict(algo.modules.named_parameters())
    assert all(id(named[n]) not in vf_opt_params for n in frozen_names)  # excluded from the optimizer
    before = _snapshot(algo.modules)
    col = Collector([lambda: gym.make("Pendulum-v1")] * 2, algo.make_policy(), seed=3)
    _train(algo, col, 6)
    after = _snapshot(algo.modules)
    for n in before:
        if n in frozen_names:
            assert torch.equal(before[n], after[n]), n
    assert not torch.equal(before["pi.net.head.weight"], after["pi.net.head.weight"])
    assert not torch.equal(before["vf.net.trunk.2.weight"], after["vf.net.trunk.2.weight"])


def test_plain_freeze_without_residual_head(pretrained):
    src, path = pretrained
    algo = TRPO(3, 1, LOW, HIGH, CFG, seed=2)
    algo.load_pretrained(path, freeze=["pi.net.trunk.0", "pi.log_std"], load_critic=False)
    before = _snapshot(algo.pi)
    assert torch.equal(before["net.trunk.0.weight"], src.pi.net.trunk[0].weight)
    col = Collector([lambda: gym.make("Pendulum-v1")] * 2, algo.make_policy(), seed=4)
    _train(algo, col, 3)
    after = _snapshot(algo.pi)
    for n in ("net.trunk.0.weight", "net.trunk.0.bias", "log_std"):
        assert torch.equal(before[n], after[n]), n
    assert not torch.equal(before["net.out.weight"], after["net.out.weight"])


def test_normalizer_stays_fixed_under_frozen_layers_unless_asked(pretrained):
    src, path = pretrained
    mean0 = src.obs_norm.mean.copy()

    def after_training(**kw) -> TRPO:
        algo = TRPO(3, 1, LOW, HIGH, CFG, seed=2)
        algo.load_pretrained(path, **kw)
        _train(algo, Collector([lambda: gym.make("Pendulum-v1")] * 2, algo.make_policy(), seed=8), 2)
        return algo

    frozen = after_training(freeze=["pi.net.trunk"])  # default: fixed, since a layer is frozen
    assert frozen.obs_norm.frozen and np.array_equal(frozen.obs_norm.mean, mean0)
    # the frozen trunk therefore still computes what it computed in the source run
    obs = torch.as_tensor(frozen.obs_norm.normalize(np.ones((1, 3))))
    assert torch.equal(frozen.pi.net.trunk(obs), src.pi.net.trunk(obs))
    # kept through a checkpoint (a resumed transfer stays fixed)
    again = TRPO(3, 1, LOW, HIGH, CFG, seed=3)
    again.load_state_dict(copy.deepcopy(frozen.state_dict()))
    assert again.obs_norm.frozen
    adapting = after_training(freeze=["pi.net.trunk"], freeze_normalizer=False)
    assert not adapting.obs_norm.frozen and not np.array_equal(adapting.obs_norm.mean, mean0)
    finetuned = after_training()  # nothing frozen: the statistics keep adapting
    assert not finetuned.obs_norm.frozen and not np.array_equal(finetuned.obs_norm.mean, mean0)


def test_mismatched_sizes_and_unknown_layers_raise_value_error(pretrained):
    _, path = pretrained
    with pytest.raises(ValueError, match=r"observation size 3 .* observation size 4"):
        TRPO(4, 1, LOW, HIGH, CFG).load_pretrained(path)
    with pytest.raises(ValueError, match=r"action size 1 .* action size 2"):
        TRPO(3, 2, np.full(2, -2.0), np.full(2, 2.0), CFG).load_pretrained(path)
    with pytest.raises(ValueError, match="matches no parameter"):
        TRPO(3, 1, LOW, HIGH, CFG).load_pretrained(path, freeze=["pi.net.trunk.7"])
    with pytest.raises(ValueError, match="shapes differ"):
        TRPO(3, 1, LOW, HIGH, TRPOConfig()).load_pretrained(path)  # 64-64 vs the pretrained 32-32
    with pytest.raises(ValueError, match="does not exist"):
        TRPO(3, 1, LOW, HIGH, CFG).load_pretrained(path.parent / "missing.pt")


def test_worker_built_from_config_follows_the_residual_learner(pretrained):
    _, path = pretrained
    algo = TRPO(3, 1, LOW, HIGH, CFG, seed=5)
    algo.load_pretrained(path, freeze=["pi.net.trunk"], residual=True)
    with torch.no_grad():
        algo.pi.net.head.weight[:, 32:] = 0.3  # the residual part now matters
    # The cluster builds workers from the config (plain MLP) and only ships weights.
    worker = GaussianActorPolicy(build_gaussian_policy(3, 1, CFG.policy_net), RunningMeanStd((3,)), LOW, HIGH)
    worker.load_weights(algo.policy_weights())
    obs = np.random.default_rng(1).normal(size=(8, 3)).astype(np.float32)
    assert np.allclose(worker.act(obs, deterministic=True), algo.act(obs, deterministic=True), atol=1e-6)


def test_transferred_run_resumes_with_structure_and_freezing(pretrained):
    _, path = pretrained
    a = TRPO(3, 1, LOW, HIGH, CFG, seed=5)
    a.load_pretrained(path, freeze=["pi.net.trunk"], residual=True)
    col = Collector([lambda: gym.make("Pendulum-v1")] * 2, a.make_policy(), seed=6)
    _train(a, col, 1)
    b = TRPO(3, 1, LOW, HIGH, CFG, seed=9)
    b.load_state_dict(copy.deepcopy(a.state_dict()))
    assert b.frozen_parameters() == a.frozen_parameters() and isinstance(b.pi.net, transfer.TrunkResidual)
    col.set_weights(a.policy_weights())
    batch = col.collect(64)[0]
    assert a.update(batch) == b.update(batch)
    assert all(torch.equal(p, q) for p, q in zip(a.modules.parameters(), b.modules.parameters(), strict=True))


def test_reads_tagged_numpy_checkpoint_layout(pretrained):
    src, _ = pretrained
    state = src.state_dict()
    tagged = {
        "algo": {
            **state,
            "obs_norm": {k: {"__climb_ndarray__": torch.as_tensor(v)} for k, v in state["obs_norm"].items()},
        }
    }
    algo = TRPO(3, 1, LOW, HIGH, CFG, seed=3)
    algo.load_pretrained(tagged)
    assert np.allclose(algo.obs_norm.mean, src.obs_norm.mean)


def test_generic_freeze_for_actor_critic_modules_with_adam_and_polyak():
    """The DDPG path: freeze an actor/critic trunk, optimize the rest, polyak to targets."""
    low, high = np.full(2, -1.0), np.full(2, 1.0)
    modules = torch.nn.ModuleDict(
        {
            "actor": build_deterministic_actor(4, low, high, NetConfig((16, 16))),
            "critic": QCritic(4, 2, NetConfig((16, 16))),
        }
    )
    modules["actor"].net = transfer.residualize(modules["actor"].net)
    transfer.freeze(modules, ["actor.net.trunk", "critic.net.trunk.0"])
    targets = copy.deepcopy(modules)
    opt = torch.optim.Adam(transfer.trainable_parameters(modules), lr=1e-2, weight_decay=1e-2)
    before = _snapshot(modules)
    gen = torch.Generator().manual_seed(0)
    for _ in range(50):
        obs = torch.randn(32, 4, generator=gen)
        a = modules["actor"](obs)
        loss = (
            -modules["critic"](obs, a).mean()
            + modules["critic"](obs, torch.randn(32, 2, generator=gen)).pow(2).mean()
        )
        opt.zero_grad()
        loss.backward()
        opt.step()
        polyak_update(targets.parameters(), modules.parameters(), 0.05)
    after = _snapshot(modules)
    for n in transfer.frozen_parameter_names(modules):
        assert torch.equal(before[n], after[n]), n
        assert torch.equal(dict(targets.named_parameters())[n], after[n]), n
    assert not torch.equal(before["actor.net.head.weight"], after["actor.net.head.weight"])


# --- the helpers on their own (gaps found by mutation testing)
def test_residual_network_reproduces_the_mlp_for_any_batch_shape():
    m = MLP(5, 3, (8, 8))
    r = transfer.residualize(copy.deepcopy(m))
    with torch.no_grad():
        for shape in ((5,), (4, 5), (2, 3, 5)):
            x = torch.randn(*shape, generator=torch.Generator().manual_seed(len(shape)))
            assert torch.allclose(r(x), m(x), atol=1e-6), shape


def test_is_residual_state_reads_the_default_net_prefix():
    policy = build_gaussian_policy(3, 1, NetConfig((8, 8)))
    assert not transfer.is_residual_state(policy.state_dict())
    policy.net = transfer.residualize(policy.net)
    assert transfer.is_residual_state(policy.state_dict())
    assert transfer.is_residual_state({"pi.net.head.weight": 0}, prefix="pi.net.")


def test_layer_names_and_the_freeze_message_list_the_layers_that_own_parameters():
    policy = build_gaussian_policy(3, 1, NetConfig((8, 8)))
    assert transfer.layer_names(policy) == ["net.trunk.0", "net.trunk.2", "net.out", "log_std"]
    policy.net = transfer.residualize(policy.net)
    expected = ["net.trunk.0", "net.trunk.2", "net.head", "log_std"]
    assert transfer.layer_names(policy) == expected
    message = r"^freeze: layer name 'net.trunk.1' matches no parameter; available: "
    with pytest.raises(ValueError, match=message + re.escape(str(expected)) + "$"):
        transfer.freeze(policy, ["net.trunk.1"])


def test_fix_normalizer_follows_an_explicit_request_or_the_frozen_layers():
    norm = RunningMeanStd((3,))
    for frozen, requested, expected in (([], True, True), (["pi.net.trunk.0.weight"], False, False),
                                        (["pi.net.trunk.0.weight"], None, True), ([], None, False)):
        transfer.fix_normalizer(norm, frozen, requested)
        assert norm.frozen is expected, (frozen, requested)
    transfer.fix_normalizer(None, ["x"], True)  # no normalizer: nothing to do


def test_input_size_names_the_missing_key():
    assert transfer.input_size({"net.trunk.0.weight": np.zeros((8, 3))}, "net.trunk.0.") == 3
    message = r"^state has no 'net.trunk.0.weight'; keys: \['log_std', 'net.out.bias'\]$"
    with pytest.raises(ValueError, match=message):
        transfer.input_size({"net.out.bias": 0, "log_std": 0}, "net.trunk.0.")


def test_to_tensor_state_converts_numpy_values_and_keeps_tensors():
    t = torch.arange(3.0)
    out = transfer.to_tensor_state({"w": np.ones((2, 2), np.float32), "b": t, "n": [1, 2]})
    assert torch.equal(out["w"], torch.ones(2, 2)) and out["w"].dtype == torch.float32
    assert out["b"] is t
    assert torch.equal(out["n"], torch.tensor([1, 2]))


def test_unwrap_undoes_only_dunder_tags_of_one_tensor():
    t = torch.arange(2.0)
    state = transfer.read_state({
        "tagged": {"__climb_ndarray__": t},
        "plain": {"weight": t},  # a one-parameter state dict stays a dict
        "half": {"__weight": t},
        "other": {"__tag__": 3},  # a tag of something else than a tensor stays as it is
        "nested": [{"__x__": t}],
    })
    assert isinstance(state["tagged"], np.ndarray) and np.array_equal(state["tagged"], [0.0, 1.0])
    assert set(state["plain"]) == {"weight"} and state["plain"]["weight"] is t
    assert set(state["half"]) == {"__weight"} and state["other"] == {"__tag__": 3}
    assert isinstance(state["nested"], list) and isinstance(state["nested"][0], np.ndarray)


def test_read_state_takes_the_newest_checkpoint_of_a_run_directory(tmp_path):
    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    for step in (100, 2000, 300):
        torch.save({"step": step}, run / "checkpoints" / f"ckpt_{step:08d}.pt")
    torch.save({"step": -1}, run / "ckpt_99999999.pt")  # the cluster layout wins over files beside it
    assert transfer.read_state(run)["step"] == 2000
    flat = tmp_path / "flat"
    flat.mkdir()
    for step in (5, 7, 6):
        torch.save({"step": step}, flat / f"ckpt_{step:04d}.pt")
    assert transfer.read_state(flat)["step"] == 7
    empty = tmp_path / "empty"
    (empty / "checkpoints").mkdir(parents=True)
    message = f"^pretrained path {re.escape(repr(str(empty)))} is a directory without"
    with pytest.raises(ValueError, match=message):
        transfer.read_state(empty)
    missing = tmp_path / "missing.pt"
    with pytest.raises(ValueError, match=f"^pretrained path {re.escape(repr(str(missing)))} does not exist$"):
        transfer.read_state(missing)


class _Payload:
    """Any class: unpickling it would run its module's code."""


def test_read_state_refuses_pickled_objects(tmp_path):
    path = tmp_path / "ckpt_1.pt"
    torch.save({"algo": _Payload()}, path)
    with pytest.raises(pickle.UnpicklingError):
        transfer.read_state(path)
