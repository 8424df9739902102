"""cluster.config.loader: the generic builder, the shipped configs, overrides, and every kind of bad
config."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
import pytest
import yaml

from algos.config import DDPGConfig, ExplorationConfig, NetConfig, PPOConfig, TRPOConfig
from cluster.config.loader import (
    ConfigError,
    apply_overrides,
    config_from_dict,
    config_to_dict,
    load_config,
    parse_override,
)
from cluster.config.sections import AlgoSection, EnvConfig, ExperimentConfig, TransferConfig
from cluster.config.typed import build_dataclass
from cluster.runtime.factory import check_env, make_env
from cluster.runtime.transfer import prepare_transfer

REPO = Path(__file__).resolve().parents[2]
SHIPPED = sorted((REPO / "configs").glob("*.yaml"))


# ------------------------------------------------------------------------------------------------
# the generic builder, on dataclasses of the test's own
# ------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Inner:
    width: int = 4
    """Test field."""

    def __post_init__(self):
        if self.width < 1:
            raise ValueError(f"width: {self.width} is outside [1, inf)")


@dataclass(frozen=True)
class Outer:
    rate: float
    """Required (no default)."""
    name: str = "x"
    flag: bool = False
    count: int = 1
    sizes: tuple[int, ...] = (1, 2)
    pair: tuple[int, str] = (0, "a")
    names: list[str] = field(default_factory=list)
    extra: dict[str, float] = field(default_factory=dict)
    maybe: int | None = None
    mode: Literal["a", "b"] = "a"
    inner: Inner = field(default_factory=Inner)


def test_builder_converts_yaml_shapes_to_the_declared_types():
    out = build_dataclass(
        Outer,
        {"rate": 1, "sizes": [3, 4, 5], "pair": [7, "z"], "names": ["p"], "extra": {"k": 2},
         "maybe": 5, "mode": "b", "inner": {"width": 8}, "count": 2.0},
        "sec",
    )
    assert out.rate == 1.0 and isinstance(out.rate, float)
    assert out.sizes == (3, 4, 5) and out.pair == (7, "z") and out.names == ["p"]
    assert out.extra == {"k": 2.0} and isinstance(out.extra["k"], float)
    assert out.maybe == 5 and out.mode == "b" and out.inner == Inner(8)
    assert out.count == 2 and isinstance(out.count, int)
    assert build_dataclass(Outer, {"rate": 0.5, "maybe": None}).maybe is None


def test_builder_accepts_exponent_strings_that_yaml_1_1_leaves_as_strings():
    # yaml.safe_load("1e6") is the string "1e6": accept it for numeric fields
    assert yaml.safe_load("x: 1e6")["x"] == "1e6"
    out = build_dataclass(Outer, {"rate": "1e-3", "count": "1e6"})
    assert out.rate == 1e-3 and out.count == 1_000_000


@pytest.mark.parametrize(
    "data, message",
    [
        ({"rate": 1.0, "rat": 2}, "sec.rat: unknown key (did you mean 'rate'?); allowed keys: count, extra,"),
        ({}, "sec.rate: required field is missing"),
        ({"rate": "fast"}, "sec.rate: 'fast' is not a float"),
        ({"rate": True}, "sec.rate: True is not a float"),
        ({"rate": 1.0, "count": 1.5}, "sec.count: 1.5 is not an int"),
        ({"rate": 1.0, "count": False}, "sec.count: False is not an int"),
        ({"rate": 1.0, "flag": 1}, "sec.flag: 1 is not a bool"),
        ({"rate": 1.0, "name": 3}, "sec.name: 3 is not a string"),
        ({"rate": 1.0, "sizes": 3}, "sec.sizes: 3 is not a list"),
        ({"rate": 1.0, "sizes": [1, "a"]}, "sec.sizes[1]: 'a' is not an int"),
        ({"rate": 1.0, "pair": [1]}, "sec.pair: [1] must have exactly 2 items"),
        ({"rate": 1.0, "extra": [1]}, "sec.extra: [1] is not a mapping"),
        ({"rate": 1.0, "extra": {"k": "v"}}, "sec.extra.k: 'v' is not a float"),
        ({"rate": 1.0, "mode": "c"}, "sec.mode: 'c' is not one of 'a', 'b'"),
        ({"rate": 1.0, "inner": 3}, "sec.inner: expected a mapping of fields, got 3"),
        ({"rate": 1.0, "inner": {"width": 0}}, "sec.inner.width: 0 is outside [1, inf)"),
        ({"rate": 1.0, "inner": {"depth": 0}}, "sec.inner.depth: unknown key"),
    ],
)
def test_builder_errors_name_the_dotted_field(data, message):
    with pytest.raises(ConfigError) as err:
        build_dataclass(Outer, data, "sec")
    assert str(err.value).startswith(message), str(err.value)


def test_config_error_is_a_value_error():
    assert issubclass(ConfigError, ValueError)


# ------------------------------------------------------------------------------------------------
# the shipped configs
# ------------------------------------------------------------------------------------------------


def test_the_four_documented_experiments_are_shipped():
    names = {p.name for p in SHIPPED}
    assert {"default.yaml", "hopper_trpo.yaml", "hopper_ddpg.yaml", "ant_slope9_trpo.yaml"} <= names


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_shipped_config_loads_and_round_trips(path):
    cfg = load_config(path)
    assert isinstance(cfg, ExperimentConfig)
    plain = config_to_dict(cfg)
    # through YAML text and back: what the CLI writes to run_dir/config.yaml and checkpoints store
    again = config_from_dict(yaml.safe_load(yaml.safe_dump(plain)))
    assert again == cfg
    expected = {"trpo": TRPOConfig, "ddpg": DDPGConfig, "ppo": PPOConfig}[cfg.algo.name]
    assert isinstance(cfg.algo.config, expected)
    assert isinstance(cfg.exploration, ExplorationConfig)


def test_default_config_is_the_climbing_experiment():
    cfg = load_config(REPO / "configs" / "default.yaml")
    assert cfg.env.id == "climb/AntGroovedSlope-v0" and cfg.algo.name == "ppo"
    assert cfg.env.kwargs.get("reward_mode") == "climb"
    assert cfg.train.steps_per_iteration % cfg.num_envs == 0
    assert cfg.steps_per_env * cfg.num_envs == cfg.train.steps_per_iteration
    # a curriculum that starts flat and raises the slope past 20 degrees, on terrain drawn within each level
    assert cfg.curriculum.kind == "terrain_levels" and cfg.curriculum.params.replay_fraction > 0
    levels = cfg.curriculum.params.levels
    slopes = [level["slope_deg"] for level in levels]
    assert slopes[0] == 0.0 and slopes == sorted(slopes) and slopes[-1] > 20.0
    assert all(isinstance(level["groove_depth"], list) for level in levels)
    # a budget of about an hour here (10M steps of this layout took 67 min)
    assert cfg.train.total_steps <= 8_000_000


def test_specific_values_of_the_shipped_configs():
    slope9 = load_config(REPO / "configs" / "ant_slope9_trpo.yaml")
    assert slope9.env.kwargs["slope_deg"] == 9.0 and slope9.curriculum.params.level == {"slope_deg": 9.0}
    ddpg = load_config(REPO / "configs" / "hopper_ddpg.yaml")
    assert ddpg.env.id == "Hopper-v5" and ddpg.exploration.kind == "gaussian"
    assert ddpg.algo.config.actor_net == NetConfig((400, 300), "relu", False)


def test_partial_network_mapping_overlays_the_fields_own_default():
    """``actor_net: {hidden_sizes: [...]}`` keeps DDPG's relu / default init (not NetConfig's tanh)."""
    cfg = config_from_dict({"algo": {"name": "ddpg", "actor_net": {"hidden_sizes": [64, 64]},
                                     "critic_net": {"activation": "tanh"}}})
    assert cfg.algo.config.actor_net == NetConfig((64, 64), "relu", False)
    assert cfg.algo.config.critic_net == NetConfig((400, 300), "tanh", False)
    trpo = config_from_dict({"algo": {"name": "trpo", "policy_net": {"hidden_sizes": [32]}}})
    assert trpo.algo.config.policy_net == NetConfig((32,), "tanh", True)
    with pytest.raises(ConfigError, match="algo.actor_net.widths: unknown key"):
        config_from_dict({"algo": {"name": "ddpg", "actor_net": {"widths": [64]}}})


def test_empty_config_uses_documented_defaults(tmp_path):
    path = tmp_path / "empty.yaml"
    path.write_text("")
    cfg = load_config(path)
    assert cfg == config_from_dict({})
    assert cfg.algo.name == "trpo" and cfg.algo.config == TRPOConfig()
    assert cfg.exploration == ExplorationConfig()
    assert cfg.workers.torch_threads == 1


def test_every_config_field_is_documented_where_it_is_declared():
    """Every field of every section (ours and the algorithms', nested ones too) has a docstring."""
    from cluster.config import registry, sections
    from cluster.config.reference import field_docs

    todo = [sections.EnvConfig, sections.AlgoSection, sections.WorkersConfig, sections.TrainConfig,
            sections.CheckpointConfig, sections.LoggingConfig, sections.CurriculumConfig,
            sections.TransferConfig, sections.ExperimentConfig, ExplorationConfig]
    todo += [e.config_class for e in registry.ALGORITHMS.values()]
    seen = set()
    while todo:
        cls = todo.pop()
        if cls in seen:
            continue
        seen.add(cls)
        for name, (_type, default, doc) in field_docs(cls).items():
            assert doc, f"{cls.__name__}.{name} has no docstring"
            if dataclasses.is_dataclass(default):
                todo.append(type(default))
    assert NetConfig in seen and len(seen) >= 15


def test_curriculum_section_has_one_field_per_registered_kind():
    """A curriculum kind is registered once, in curricula.factory; its typed sub-section of
    CurriculumConfig is the one other place it is named. This fails while the two differ: a kind without a
    field (or a field of another class), or a field of no registered kind."""
    import typing

    from cluster.config.reference import field_docs
    from cluster.config.sections import CurriculumConfig
    from curricula.factory import KINDS

    hints = typing.get_type_hints(CurriculumConfig)
    sub_sections = {f.name: hints[f.name] for f in dataclasses.fields(CurriculumConfig)
                    if dataclasses.is_dataclass(hints[f.name])}
    assert list(sub_sections.items()) == [(kind, cls.config_class) for kind, cls in KINDS.items()]
    kind_doc = field_docs(CurriculumConfig)["kind"][2]
    for kind, cls in KINDS.items():
        assert f"``{kind}``" in kind_doc, f"curriculum.kind's docstring does not name {kind!r}"
        section = CurriculumConfig(kind=kind)
        assert isinstance(section.params, cls.config_class) and section.params == cls.config_class()


# ------------------------------------------------------------------------------------------------
# overrides
# ------------------------------------------------------------------------------------------------


def test_overrides_are_parsed_as_yaml_and_applied_in_order(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("algo: {name: trpo}\nworkers: {num_workers: 1}\n")
    cfg = load_config(path, [
        "algo.max_kl=0.02",
        "algo.policy_net.hidden_sizes=[32, 16]",
        "env.kwargs.slope_deg=18",
        "env.kwargs.course=grooved-18",
        "workers.num_workers=4",
        "workers.num_workers=2",
        "logging.run_name=my_run",
        "env.max_episode_steps=null",
    ])
    assert cfg.algo.config.max_kl == 0.02
    assert cfg.algo.config.policy_net.hidden_sizes == (32, 16)
    assert cfg.env.kwargs == {"slope_deg": 18, "course": "grooved-18"}
    assert cfg.workers.num_workers == 2 and cfg.logging.run_name == "my_run"
    assert cfg.env.max_episode_steps is None


def test_override_switches_the_algorithm():
    cfg = config_from_dict({"algo": {"name": "trpo"}}, ["algo.name=ddpg", "algo.utd_ratio=0.5"])
    assert cfg.algo.name == "ddpg" and cfg.algo.config.utd_ratio == 0.5


def test_apply_overrides_does_not_mutate_its_input():
    raw = {"algo": {"name": "trpo"}}
    out = apply_overrides(raw, ["algo.max_kl=0.1"])
    assert raw == {"algo": {"name": "trpo"}} and out["algo"]["max_kl"] == 0.1


@pytest.mark.parametrize(
    "override, message",
    [
        ("algo.max_kl", "--set 'algo.max_kl': expected KEY=VALUE"),
        ("=3", "is not a dotted key"),
        ("algo..max_kl=1", "is not a dotted key"),
        ("algo.max_kl=[1, 2", "is not valid YAML"),
        ("algo.max_kl=0", "algo.max_kl: 0.0 is outside (0, 1]"),
        ("algo.max_kll=0.1", "algo.max_kll: unknown key (did you mean 'max_kl'?)"),
        ("name.sub=1", "--set 'name.sub=1': name is 'experiment'"),
        ("train.total_steps=many", "train.total_steps: 'many' is not an int"),
    ],
)
def test_bad_overrides(override, message):
    raw = {"name": "experiment"}
    with pytest.raises(ConfigError) as err:
        config_from_dict(raw, [override])
    assert message in str(err.value), str(err.value)


def test_parse_override_keeps_strings_and_numbers_apart():
    assert parse_override("logging.logdir=runs") == (["logging", "logdir"], "runs")
    assert parse_override("train.seed=7") == (["train", "seed"], 7)
    assert parse_override("env.kwargs.course=a=b") == (["env", "kwargs", "course"], "a=b")


# ------------------------------------------------------------------------------------------------
# bad configs: every section, types, ranges, cross-field constraints, files
# ------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "raw, message",
    [
        ([1, 2], "config: the top level must be a mapping"),
        ({"trian": {}}, "trian: unknown section (did you mean 'train'?)"),
        ({"env": {"id": ""}}, "env.id: '' is empty"),
        ({"env": {"kwargs": [1]}}, "env.kwargs: [1] is not a mapping"),
        ({"env": {"max_episode_steps": 0}}, "env.max_episode_steps: 0 is outside [1, inf)"),
        ({"algo": {"name": "sac"}}, "algo.name: 'sac' is not one of 'trpo', 'ddpg', 'ppo'"),
        ({"algo": {"name": 3}}, "algo.name: 3 is not a string"),
        ({"algo": "trpo"}, "algo: expected a mapping of fields"),
        ({"algo": {"gamma": 1.5}}, "algo.gamma: 1.5 is outside [0, 1]"),
        ({"algo": {"policy_net": {"hidden_sizes": []}}},
         "algo.policy_net.hidden_sizes: () is not a non-empty list"),
        ({"algo": {"policy_net": {"activation": "sig"}}}, "algo.policy_net.activation: 'sig' is not one"),
        ({"algo": {"name": "ddpg", "tau": 0}}, "algo.tau: 0.0 is outside (0, 1]"),
        ({"algo": {"name": "ddpg", "max_kl": 0.01}}, "algo.max_kl: unknown key"),
        ({"exploration": {"kind": "noisy"}}, "exploration.kind: 'noisy' is not one of"),
        ({"exploration": {"ou": {"sigma": -1}}}, "exploration.ou.sigma: -1.0 is outside [0, 10]"),
        ({"exploration": {"ou_sigma": 0.3}}, "exploration.ou_sigma: this key is now exploration.ou.sigma"),
        ({"exploration": {"polyrl_bond_length": 0.3}},
         "exploration.polyrl_bond_length: this key is now exploration.polyrl.bond_length"),
        ({"exploration": {"kind": "gaussian"}}, "exploration.kind: 'gaussian' does not work with TRPO"),
        ({"exploration": {"warmup_steps": 100}}, "exploration.warmup_steps: 100 does not work with TRPO"),
        ({"algo": {"name": "ddpg", "exploration_buffer": "separate"}, "exploration": {"kind": "ou"}},
         "algo.exploration_buffer: 'separate' with exploration.kind: 'ou' would never train the actor"),
        ({"exploration": {"kind": "ou", "ou": {"theta": 5, "dt": 1}}},
         "exploration.ou.dt: theta * dt = 5 * 1 = 5 must be <= 1"),
        ({"workers": {"num_workers": 0}}, "workers.num_workers: 0 is outside [1, 1024]"),
        ({"workers": {"envs_per_worker": -2}}, "workers.envs_per_worker: -2 is outside"),
        ({"workers": {"cpus_per_worker": 0}}, "workers.cpus_per_worker: 0.0 is outside (0, 256]"),
        ({"workers": {"max_restarts": -2}}, "workers.max_restarts: -2 is outside [-1, inf)"),
        ({"workers": {"num_workers": "two"}}, "workers.num_workers: 'two' is not an int"),
        ({"train": {"total_steps": 0}}, "train.total_steps: 0 is outside [1, inf)"),
        ({"train": {"seed": -1}}, "train.seed: -1 is outside [0, 2147483647]"),
        ({"train": {"device": "tpu"}}, "train.device: 'tpu' is not one of 'cpu', 'cuda'"),
        ({"train": {"chunk_steps": 0}}, "train.chunk_steps: 0 is outside"),
        ({"train": {"steps_per_iteration": 1001}, "workers": {"num_workers": 2}},
         "train.steps_per_iteration: 1001 is not a multiple of workers.num_workers * "
         "workers.envs_per_worker = 2"),
        ({"train": {"total_steps": 100, "steps_per_iteration": 200}},
         "train.steps_per_iteration: 200 is larger than train.total_steps = 100"),
        ({"checkpoint": {"keep": 0}}, "checkpoint.keep: 0 is outside [1, inf)"),
        ({"checkpoint": {"save_replay_buffer": "yes"}}, "checkpoint.save_replay_buffer: 'yes' is not a bool"),
        ({"logging": {"run_name": "a/b"}}, "logging.run_name: 'a/b' must be a non-empty name without '/'"),
        ({"logging": {"video_every": -1}}, "logging.video_every: -1 is outside"),
        ({"logging": {"eval_every": -2}}, "logging.eval_every: -2 is outside"),
        ({"logging": {"eval_episodes": 0}}, "logging.eval_episodes: 0 is outside [1, 10000]"),
        ({"train": {"learner_threads": 0}}, "train.learner_threads: 0 is outside [1, 256]"),
        ({"curriculum": {"kind": "linear"}}, "curriculum.kind: 'linear' is not one of 'fixed'"),
        ({"curriculum": {"fixed": {"level": "steep"}}}, "curriculum.fixed.level: 'steep' is not a mapping"),
        ({"curriculum": {"options": {}}}, "curriculum.options: this key is now curriculum.fixed.level"),
        ({"curriculum": {"kind": "threshold", "threshold": {"window": 0}}},
         "curriculum.threshold.window: 0 is outside [1, inf)"),
        ({"curriculum": {"threshold": {"levels": []}}},
         "curriculum.threshold.levels: () must be a non-empty"),
        ({"curriculum": {"threshold": {"promote": 1.5}}},
         "curriculum.threshold.promote: 1.5 is outside [0, 1]"),
    ],
)
def test_bad_config_raises_config_error_naming_the_field(raw, message):
    with pytest.raises(ConfigError) as err:
        config_from_dict(raw)
    assert str(err.value).startswith(message), str(err.value)


def test_parameters_of_another_exploration_kind_are_flagged(caplog):
    with caplog.at_level("WARNING", logger="cluster.config.loader"):
        config_from_dict({"algo": {"name": "ddpg"}, "exploration": {"kind": "gaussian", "ou": {"sigma": 0.5},
                                                                     "polyrl": {"bond_length": 0.2},
                                                                     "gaussian": {"sigma": 0.2}}})
    assert "ou, polyrl have no effect with exploration.kind: 'gaussian'" in caplog.text
    caplog.clear()
    with caplog.at_level("WARNING", logger="cluster.config.loader"):
        config_from_dict({"algo": {"name": "ddpg"}, "exploration": {"kind": "ou", "ou": {"sigma": 0.5}}})
        # a saved config lists every field at its value: the defaults of other kinds are not flagged
        saved = config_to_dict(config_from_dict({"algo": {"name": "ddpg"}, "exploration": {"kind": "ou"}}))
        config_from_dict(saved)
    assert caplog.text == ""


def test_ddpg_batch_need_not_divide_by_the_env_count():
    cfg = config_from_dict({"algo": {"name": "ddpg"}, "train": {"steps_per_iteration": 1001}})
    assert cfg.train.steps_per_iteration == 1001


def test_missing_file_and_invalid_yaml(tmp_path):
    with pytest.raises(ConfigError, match="config: file '.*nope.yaml' does not exist"):
        load_config(tmp_path / "nope.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("train: {total_steps: 10\nworkers: [\n")
    with pytest.raises(ConfigError, match="is not valid YAML"):
        load_config(bad)
    scalar = tmp_path / "scalar.yaml"
    scalar.write_text("just text\n")
    with pytest.raises(ConfigError, match="the top level must be a mapping"):
        load_config(scalar)


# ------------------------------------------------------------------------------------------------
# make_env: real Gymnasium / MuJoCo
# ------------------------------------------------------------------------------------------------


def test_make_env_builds_the_configured_env_with_its_time_limit():
    env = make_env(EnvConfig(id="Hopper-v5", kwargs={"forward_reward_weight": 2.0}, max_episode_steps=7))
    try:
        env.reset(seed=0)
        for _ in range(7):
            _, _, terminated, truncated, _ = env.step(np.zeros(env.action_space.shape))
            if terminated:
                break
        assert truncated or terminated
        assert env.spec.max_episode_steps == 7
    finally:
        env.close()


def test_make_env_rejects_unknown_ids_and_kwargs():
    with pytest.raises(ConfigError, match=r"env.id: 'Hoper-v5' is not a registered Gymnasium id \(close"):
        make_env(EnvConfig(id="Hoper-v5"))
    with pytest.raises(ConfigError, match="env.kwargs: Hopper-v5 rejected"):
        make_env(EnvConfig(id="Hopper-v5", kwargs={"no_such_argument": 1}))


def test_check_env_catches_bad_env_kwargs_and_bad_levels_before_any_actor():
    base = {"env": {"id": "climb/AntSlope-v0", "kwargs": {"slope_deg": 9.0}}, "curriculum": {"kind": "fixed"}}
    check_env(config_from_dict(base))  # builds, resets, closes: no error
    check_env(config_from_dict(base, ["curriculum.fixed.level.slope_deg=18"]))
    cases = [
        (["env.kwargs.slop_deg=9"], "env.kwargs: climb/AntSlope-v0 rejected"),
        (["env.id=climb/AntSlop-v0"], "env.id: 'climb/AntSlop-v0' is not a registered Gymnasium id"),
        (["curriculum.fixed.level.slop_deg=18"], "curriculum.fixed: climb/AntSlope-v0 rejected the level"),
        (["curriculum.fixed.level.slope_deg=95"], "slope_deg: 95 is outside (-90, 90)"),
        (["curriculum.kind=threshold", "curriculum.threshold.levels=[{slope_deg: 9}, {slope_deg: 95}]"],
         "curriculum.threshold: climb/AntSlope-v0 rejected the level {'slope_deg': 95}"),
    ]
    for overrides, message in cases:
        with pytest.raises(ConfigError) as err:
            check_env(config_from_dict(base, overrides))
        assert message in str(err.value), str(err.value)


def test_sections_built_in_code_get_the_algorithm_defaults():
    cfg = ExperimentConfig()
    assert cfg.algo.config == TRPOConfig() and cfg.exploration == ExplorationConfig()
    assert AlgoSection(name="ddpg").config == DDPGConfig()
    with pytest.raises(ValueError, match="name: 'sac' is not one of"):  # built in code: no section path
        AlgoSection(name="sac")


# ------------------------------------------------------------------------------------------------
# transfer: (thesis 4.9). What needs the checkpoint is tested in test_transfer_e2e.py.
# ------------------------------------------------------------------------------------------------


def test_transfer_section_defaults_off_and_round_trips():
    cfg = config_from_dict({})
    assert cfg.transfer == TransferConfig() and not cfg.transfer.enabled
    prepare_transfer(cfg)  # no checkpoint: nothing to check, no file read
    data = {"transfer": {"checkpoint": "runs/a", "freeze": ["pi.net.trunk", "vf.net.trunk.0"],
                         "residual": True, "critic": False}}
    with pytest.raises(ConfigError, match="transfer.critic is false"):
        config_from_dict(data)
    data["transfer"]["critic"] = True
    cfg = config_from_dict(data)
    assert cfg.transfer.freeze == ("pi.net.trunk", "vf.net.trunk.0") and cfg.transfer.enabled
    assert config_to_dict(cfg)["transfer"] == {
        "checkpoint": "runs/a", "freeze": ["pi.net.trunk", "vf.net.trunk.0"], "residual": True,
        "critic": True, "freeze_normalizer": None}
    assert config_from_dict(yaml.safe_load(yaml.safe_dump(config_to_dict(cfg)))) == cfg
    # --set reaches it like any other field
    cfg = config_from_dict({}, ["transfer.checkpoint=runs/b", "transfer.freeze=[pi.net.trunk.0]"])
    assert cfg.transfer.checkpoint == "runs/b" and cfg.transfer.freeze == ("pi.net.trunk.0",)


@pytest.mark.parametrize(("transfer", "algo", "fragment"), [
    ({"freeze": ["pi.net.trunk"]}, "trpo",
     "transfer.freeze: ['pi.net.trunk'] / transfer.residual: False need transfer.checkpoint"),
    ({"residual": True}, "trpo", "need transfer.checkpoint"),
    ({"checkpoint": ""}, "trpo", "transfer.checkpoint: '' is empty"),
    ({"checkpoint": "r", "freeze": "pi.net.trunk"}, "trpo", "transfer.freeze: 'pi.net.trunk' is not a list"),
    ({"checkpoint": "r", "freeze": ["pi.net."]}, "trpo", "transfer.freeze[0]: 'pi.net.' is not a layer name"),
    ({"checkpoint": "r", "freeze": ["pi.net", "pi.net"]}, "trpo", "names a layer twice"),
    ({"checkpoint": "r", "freeze": ["actor.net.trunk"]}, "trpo",
     "transfer.freeze[0]: 'actor.net.trunk' is not a layer of TRPO; names start with 'pi'"),
    ({"checkpoint": "r", "freeze": ["pi.net.trunk"]}, "ddpg",
     "is not a layer of DDPG; names start with 'actor'"),
    ({"checkpoint": "r", "freeze": ["critic.net"], "critic": False}, "ddpg", "freezes the critic network"),
    ({"checkpoint": "r", "residul": True}, "trpo",
     "transfer.residul: unknown key (did you mean 'residual'?)"),
    ({"checkpoint": "r", "critic": "yes"}, "trpo", "transfer.critic: 'yes' is not a bool"),
    ({"freeze_normalizer": True}, "trpo", "transfer.freeze_normalizer: True needs transfer.checkpoint"),
    ({"checkpoint": "r", "freeze_normalizer": "no"}, "ddpg",
     "transfer.freeze_normalizer: 'no' is not a bool"),
])
def test_transfer_fields_are_validated_at_load_time(transfer, algo, fragment):
    with pytest.raises(ConfigError) as err:
        config_from_dict({"algo": {"name": algo}, "transfer": transfer})
    assert fragment in str(err.value) and "\n" not in str(err.value), str(err.value)


def test_shipped_transfer_config_is_thesis_4_9():
    cfg = load_config(REPO / "configs" / "ant_potholes_transfer.yaml")
    source = load_config(REPO / "configs" / "ant_multislope_trpo.yaml")
    assert cfg.env.id == "climb/AntPotholes-v0" and cfg.algo.name == "trpo"
    assert cfg.transfer.freeze == ("pi.net.trunk",) and cfg.transfer.residual and cfg.transfer.critic
    # the source run (configs/ant_multislope_trpo.yaml, the comments' step 1) must have the same networks
    assert cfg.algo.config.policy_net == source.algo.config.policy_net
    assert cfg.algo.config.value_net == source.algo.config.value_net
    assert cfg.transfer.checkpoint == "runs/multi_slope_source"  # the run name its comments tell you to use
