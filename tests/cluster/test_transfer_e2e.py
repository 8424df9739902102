"""Frozen-layer transfer through ``climb train`` (thesis 4.9): run A writes a checkpoint, run B starts
from it with ``transfer:`` (residual head, frozen trunk), and after B the frozen parameters are bitwise
A's. Real Ray (one ``ray.init(num_cpus=2)`` per module), real MuJoCo (Hopper-v5), real checkpoint files;
only the sizes are tiny. Also: the validation of ``transfer.checkpoint`` / ``transfer.freeze`` against a
real checkpoint, and the worker's policy copy built with the learner's residual structure."""

from __future__ import annotations

import copy
import os
from pathlib import Path

import numpy as np
import pytest
import yaml

os.environ.setdefault("OMP_NUM_THREADS", "1")

import torch  # noqa: E402

torch.set_num_threads(1)

from cluster.commands.cli import main  # noqa: E402
from cluster.config.loader import ConfigError, config_from_dict  # noqa: E402
from cluster.outputs.checkpoint import list_checkpoints, load_checkpoint  # noqa: E402
from cluster.runtime.transfer import prepare_transfer  # noqa: E402

RUN_A = {
    "name": "source",
    "env": {"id": "Hopper-v5", "max_episode_steps": 100},
    "algo": {"name": "trpo", "policy_net": {"hidden_sizes": [16, 16]}, "value_net": {"hidden_sizes": [16]},
             "value_epochs": 1},
    "exploration": {"kind": "none"},
    "workers": {"num_workers": 2, "envs_per_worker": 1, "cpus_per_worker": 0.5},
    "train": {"total_steps": 256, "steps_per_iteration": 128, "seed": 3},
    "checkpoint": {"every": 1, "keep": 2},
}

FROZEN = ["pi.net.trunk", "vf.net.trunk.0"]


def run_b_config(source: Path, **transfer) -> dict:
    cfg = copy.deepcopy(RUN_A)
    cfg["name"] = "target"
    cfg["train"]["seed"] = 11
    cfg["transfer"] = {"checkpoint": str(source), "freeze": FROZEN, "residual": True, "critic": True,
                       **transfer}
    return cfg


def write(tmp: Path, name: str, data: dict) -> Path:
    path = tmp / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def train(cfg_path: Path, logdir: Path, run_name: str, *extra: str) -> int:
    return main(["train", str(cfg_path), "--logdir", str(logdir), "--no-progress",
                 "--set", f"logging.run_name={run_name}", *extra])


@pytest.fixture(scope="module")
def ray_session():
    import ray

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


@pytest.fixture(scope="module")
def run_a(ray_session, tmp_path_factory) -> Path:
    """A short TRPO run on Hopper-v5; returns its run folder (two checkpoints)."""
    tmp = tmp_path_factory.mktemp("run_a")
    assert train(write(tmp, "a", RUN_A), tmp / "runs", "a") == 0
    run_dir = tmp / "runs" / "a"
    assert [p.name for p in list_checkpoints(run_dir)] == ["ckpt_000001.pt", "ckpt_000002.pt"]
    return run_dir


def _pi_vf(run_dir: Path) -> tuple[dict, dict, dict]:
    state = load_checkpoint(run_dir)
    algo = state["learner"]["algo"]
    return algo["pi"], algo["vf"], state


@pytest.mark.slow
def test_run_b_starts_from_a_and_keeps_the_frozen_layers_bitwise(run_a, tmp_path):
    pi_a, vf_a, _ = _pi_vf(run_a)
    cfg_b = write(tmp_path, "b", run_b_config(run_a))
    assert train(cfg_b, tmp_path / "runs", "b") == 0
    run_b = tmp_path / "runs" / "b"
    pi_b, vf_b, state_b = _pi_vf(run_b)
    algo_b = state_b["learner"]["algo"]
    assert state_b["counters"]["total_steps"] == 256 and algo_b["iterations"] == 2  # B really trained

    frozen = sorted(f"pi.net.trunk.{i}.{k}" for i in (0, 2) for k in ("weight", "bias"))
    frozen += ["vf.net.trunk.0.bias", "vf.net.trunk.0.weight"]
    assert sorted(algo_b["frozen"]) == sorted(frozen)
    for name in frozen:
        net, key = name.split(".", 1)
        a, b = (pi_a, pi_b) if net == "pi" else (vf_a, vf_b)
        assert torch.equal(torch.as_tensor(a[key]), torch.as_tensor(b[key])), f"{name} changed"
    # the residual head exists (thesis 4.9: head([trunk(obs), obs])) and was trained; A had a plain output
    assert algo_b["residual"] is True and "net.head.weight" in pi_b and "net.out.weight" in pi_a
    head = torch.as_tensor(pi_b["net.head.weight"])
    assert head.shape == (3, 16 + 11)
    assert not torch.equal(head[:, :16], torch.as_tensor(pi_a["net.out.weight"]))  # trainable part moved
    assert not torch.equal(torch.as_tensor(vf_b["net.out.weight"]), torch.as_tensor(vf_a["net.out.weight"]))
    # the observation statistics stayed A's (the trunk is frozen), so the trunk's features did not move
    norm_a = load_checkpoint(run_a)["learner"]["algo"]["obs_norm"]
    assert all(torch.equal(torch.as_tensor(norm_a[k]), torch.as_tensor(algo_b["obs_norm"][k]))
               for k in ("mean", "var", "count"))
    assert bool(algo_b["obs_norm"]["frozen"])
    # the config stored in B's checkpoint records where it came from
    assert state_b["config"]["transfer"]["checkpoint"] == str(run_a)
    assert state_b["config"]["transfer"]["freeze"] == FROZEN

    # resume B: the transferred structure and freezing come back from B's own checkpoint, not from A
    assert main(["train", str(cfg_b), "--resume", str(run_b), "--no-progress",
                 "--set", "train.total_steps=384", "--set", "transfer.checkpoint=/nonexistent/source"]) == 0
    pi_c, _, state_c = _pi_vf(run_b)
    assert state_c["counters"]["total_steps"] == 384 and state_c["learner"]["algo"]["iterations"] == 3
    assert sorted(state_c["learner"]["algo"]["frozen"]) == sorted(frozen)
    for key in ("net.trunk.0.weight", "net.trunk.0.bias", "net.trunk.2.weight", "net.trunk.2.bias"):
        assert torch.equal(torch.as_tensor(pi_a[key]), torch.as_tensor(pi_c[key]))
    assert not torch.equal(torch.as_tensor(pi_c["net.head.weight"]), head)


@pytest.mark.slow
def test_mismatched_observation_size_is_one_line_before_ray_actors(run_a, tmp_path, capsys, monkeypatch):
    bad = run_b_config(run_a)
    bad["env"]["kwargs"] = {"exclude_current_positions_from_observation": False}  # Hopper obs 11 -> 12
    code = train(write(tmp_path, "bad", bad), tmp_path / "runs", "bad")
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1
    assert err.startswith("climb: error: transfer.checkpoint:")
    assert "observation size 11" in err and "observation size 12" in err
    assert not list_checkpoints(tmp_path / "runs" / "bad")

    # the driver itself refuses the same config before it creates any actor (no CLI in front of it)
    from cluster.runtime import driver

    def no_actors(*args, **kwargs):
        raise AssertionError("an actor was created before the transfer was validated")

    monkeypatch.setattr(driver, "Run", no_actors)  # what starts the learner and the workers
    with pytest.raises(ConfigError, match="observation size 11 .* observation size 12"):
        driver.train(config_from_dict(bad), tmp_path / "direct", progress=False)


def _cfg(source, **transfer):
    return config_from_dict(run_b_config(source, **transfer))


@pytest.mark.slow
def test_checkpoint_dependent_validation(run_a, tmp_path):
    with pytest.raises(ConfigError, match=r"^transfer\.checkpoint: .*does not exist"):
        prepare_transfer(_cfg(tmp_path / "missing"))
    (tmp_path / "empty").mkdir()
    with pytest.raises(ConfigError, match=r"^transfer\.checkpoint: .*holds no checkpoint"):
        prepare_transfer(_cfg(tmp_path / "empty"))
    foreign = tmp_path / "foreign.pt"
    torch.save({"weights": torch.zeros(3)}, foreign)
    with pytest.raises(ConfigError, match=r"^transfer\.checkpoint: .*foreign file"):
        prepare_transfer(_cfg(foreign))
    # unknown layer: the message lists the layers that exist
    with pytest.raises(ConfigError, match=r"^transfer\.freeze: .*'pi\.net\.trunk\.4'.*available: .*head"):
        prepare_transfer(_cfg(run_a, freeze=["pi.net.trunk.4"]))
    # without the residual head there is no head layer, but there is the plain output layer
    prepare_transfer(_cfg(run_a, freeze=["pi.net.out"], residual=False))
    with pytest.raises(ConfigError, match=r"^transfer\.freeze: .*'pi\.net\.head'"):
        prepare_transfer(_cfg(run_a, freeze=["pi.net.head"], residual=False))
    # hidden sizes differ from the source run
    wide = run_b_config(run_a)
    wide["algo"]["policy_net"] = {"hidden_sizes": [32, 32]}
    with pytest.raises(ConfigError, match=r"^transfer\.checkpoint: the network shapes .* algo\.policy_net"):
        prepare_transfer(config_from_dict(wide))
    # another algorithm
    ddpg = run_b_config(run_a, freeze=["actor.net.trunk"])
    ddpg["algo"] = {"name": "ddpg", "actor_net": {"hidden_sizes": [16, 16]}, "buffer_size": 1000,
                    "batch_size": 16, "learning_starts": 16}
    with pytest.raises(ConfigError, match=r"^transfer\.checkpoint: .* is a trpo run but algo\.name is 'ddp"):
        prepare_transfer(config_from_dict(ddpg))
    # a single checkpoint file works as well as the run folder
    prepare_transfer(_cfg(list_checkpoints(run_a)[0]))


@pytest.mark.slow
def test_worker_policy_copy_has_the_learner_structure(run_a):
    """The residual head changes the policy's structure: a worker built from the spec matches the learner
    (strict load of the broadcast weights), and acts exactly like the learner's policy."""
    from algos.transfer import TrunkResidual
    from cluster.runtime.actors import Learner, RolloutWorker
    from cluster.runtime.factory import LearnerSpec, WorkerSpec, env_spaces

    cfg = _cfg(run_a)
    source = prepare_transfer(cfg)
    assert source.residual and source.path == list_checkpoints(run_a)[-1]
    obs_dim, act_dim, low, high = env_spaces("Hopper-v5", {})
    learner = Learner(LearnerSpec(algo="trpo", algo_config=cfg.algo.config, obs_dim=obs_dim, act_dim=act_dim,
                                  action_low=tuple(low), action_high=tuple(high), seed=5))
    frozen = learner.load_pretrained(source.algo_state, FROZEN, residual=True, load_critic=True)
    assert frozen == list(source.frozen) and learner.frozen_parameters() == sorted(frozen)
    worker = RolloutWorker(WorkerSpec(env_id="Hopper-v5", algo="trpo", algo_config=cfg.algo.config,
                                      residual=True, max_episode_steps=50), 0)
    assert isinstance(worker.policy.actor.net, TrunkResidual)  # built so, before any weights arrive
    _, weights = learner.get_weights()
    # read-only arrays, as Ray hands them over
    ro = {k: np.array(v) for k, v in weights.items()}
    for v in ro.values():
        v.setflags(write=False)
    worker.set_weights(ro, 1)
    obs = np.random.default_rng(0).normal(size=(6, obs_dim))
    assert np.allclose(worker.policy.act(obs, deterministic=True), learner.algo.act(obs, deterministic=True),
                       atol=1e-6)
    plain = RolloutWorker(WorkerSpec(env_id="Hopper-v5", algo="trpo", algo_config=cfg.algo.config), 1)
    assert not isinstance(plain.policy.actor.net, TrunkResidual)
    worker.close()
    plain.close()


def test_ddpg_transfer_residual_actor_and_critic_and_worker_copy(tmp_path):
    """DDPG through the same path (no Ray; a checkpoint in the driver's layout, from save_checkpoint)."""
    from algos.transfer import TrunkResidual
    from cluster.config.loader import config_to_dict
    from cluster.outputs.checkpoint import save_checkpoint
    from cluster.runtime.actors import Learner, RolloutWorker
    from cluster.runtime.factory import LearnerSpec, WorkerSpec, env_spaces

    data = {"env": {"id": "Hopper-v5"}, "exploration": {"kind": "none"},
            "algo": {"name": "ddpg", "actor_net": {"hidden_sizes": [8, 8]},
                     "critic_net": {"hidden_sizes": [8]}, "buffer_size": 1000, "batch_size": 16,
                     "learning_starts": 16},
            "train": {"total_steps": 64, "steps_per_iteration": 32}}
    src_cfg = config_from_dict(data)
    obs_dim, act_dim, low, high = env_spaces("Hopper-v5", {})
    spec = LearnerSpec(algo="ddpg", algo_config=src_cfg.algo.config, obs_dim=obs_dim, act_dim=act_dim,
                       action_low=tuple(low), action_high=tuple(high), seed=1)
    source = Learner(spec)
    save_checkpoint(tmp_path / "a", 1, {"config": config_to_dict(src_cfg), "learner": source.state_dict()})

    data["transfer"] = {"checkpoint": str(tmp_path / "a"), "residual": True,
                        "freeze": ["actor.net.trunk", "critic.net.trunk.0"]}
    cfg = config_from_dict(data)
    prepared = prepare_transfer(cfg)
    assert prepared.residual and "replay" not in prepared.algo_state
    assert {n.rsplit(".", 1)[0] for n in prepared.frozen} == {
        "actor.net.trunk.0", "actor.net.trunk.2", "critic.net.trunk.0"}
    learner = Learner(spec)
    learner.load_pretrained(prepared.algo_state, cfg.transfer.freeze, residual=True, load_critic=True)
    assert isinstance(learner.algo.actor.net, TrunkResidual)
    assert isinstance(learner.algo.critic.net, TrunkResidual)
    worker = RolloutWorker(WorkerSpec(env_id="Hopper-v5", algo="ddpg", algo_config=cfg.algo.config,
                                      residual=prepared.residual), 0)
    worker.set_weights(learner.get_weights()[1], 1)
    obs = np.random.default_rng(1).normal(size=(4, obs_dim))
    assert np.allclose(worker.policy.act(obs), source.algo.act(obs, deterministic=True), atol=1e-6)
    worker.close()
