"""Experiment configuration: one YAML file per experiment -> typed, frozen, documented dataclasses.

A config file has up to ten top-level keys; every one is optional and falls back to the defaults
documented on the section dataclasses (``cluster.config.sections``; the algorithms' own in ``algos.config``;
all of them listed in docs/config.md)::

    name: ant_slope9_trpo          # free text, used in the run folder name
    env:        {id: climb/AntSlope-v0, kwargs: {slope_deg: 9.0}, max_episode_steps: 1000}
    algo:       {name: trpo, max_kl: 0.01}   # name + fields of that algorithm's config class
    exploration: {kind: polyrl, polyrl: {bond_length: 0.2}}   # kind + one sub-section per kind
    workers:    {num_workers: 2, envs_per_worker: 4}
    train:      {total_steps: 1000000, steps_per_iteration: 8192, seed: 0}
    checkpoint: {every: 10, keep: 3}
    logging:    {logdir: runs, video_every: 0}
    curriculum: {kind: fixed, options: {slope_deg: 9.0}}
    transfer:   {checkpoint: runs/multi_slope, freeze: [pi.net.trunk], residual: true}   # thesis 4.9

Every value is checked when the file is loaded, before any Ray actor starts: an unknown key, a wrong
type or an out-of-range value raises :class:`ConfigError` naming the dotted field, the value and what
is allowed, e.g. ``algo.max_kl: 0.0 is outside (0, 1]`` (types by ``cluster.config.typed``, values by the
dataclasses themselves). This module adds what involves more than one section: the algorithm's own
rules (``algos.base.Algorithm.check_exploration``), its driver loop's (``check_config``) and the
transfer layer names.

Command-line overrides (``--set algo.max_kl=0.02``) are applied to the raw mapping before it is
built; the value is parsed with ``yaml.safe_load`` so ``--set workers.num_workers=4`` gives an int,
``--set net.hidden=[128,128]`` a list and ``--set env.kwargs.slope_deg=18`` a float-compatible int.
"""

from __future__ import annotations

import difflib
import logging
import os
import typing
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import yaml

from cluster.config import registry, shipped
from cluster.config.sections import AlgoSection, ExperimentConfig
from cluster.config.typed import build_dataclass, coerce, to_plain
from cluster.errors import ConfigError

__all__ = [
    "ConfigError",
    "apply_overrides",
    "config_from_dict",
    "config_to_dict",
    "load_config",
    "parse_override",
]

log = logging.getLogger(__name__)

_SECTIONS = ("name", "env", "algo", "exploration", "workers", "train", "checkpoint", "logging", "curriculum",
             "transfer")
#: Sections built straight from their dataclass (``algo`` is built by :func:`_build_algo`).
_PLAIN_SECTIONS = ("env", "exploration", "workers", "train", "checkpoint", "logging", "curriculum",
                   "transfer")


# --------------------------------------------------------------------------------------------------
# --set overrides
# --------------------------------------------------------------------------------------------------


def parse_override(text: str) -> tuple[list[str], Any]:
    """``"algo.max_kl=0.02"`` -> (["algo", "max_kl"], 0.02); the value is parsed with yaml.safe_load."""
    if "=" not in text:
        raise ConfigError(f"--set {text!r}: expected KEY=VALUE, e.g. --set algo.max_kl=0.02")
    key, raw = text.split("=", 1)
    path = key.strip().split(".")
    if not all(path):
        raise ConfigError(f"--set {text!r}: {key!r} is not a dotted key such as train.seed")
    try:
        value = yaml.safe_load(raw) if raw.strip() else None
    except yaml.YAMLError as err:
        raise ConfigError(f"--set {text!r}: value {raw!r} is not valid YAML ({err})") from None
    return path, value


def apply_overrides(data: Mapping[str, Any], overrides: Iterable[str]) -> dict[str, Any]:
    """Return a deep copy of the raw config mapping with ``KEY=VALUE`` overrides applied in order."""
    out = _deep_copy(dict(data))
    for text in overrides:
        path, value = parse_override(text)
        node = out
        for depth, part in enumerate(path[:-1]):
            child = node.get(part)
            if child is None:
                child = node[part] = {}
            elif not isinstance(child, dict):
                prefix = ".".join(path[: depth + 1])
                raise ConfigError(f"--set {text!r}: {prefix} is {child!r}, not a section")
            node = child
        node[path[-1]] = value
    return out


def _deep_copy(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {k: _deep_copy(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_deep_copy(v) for v in value]
    return value




# --------------------------------------------------------------------------------------------------
# Loading and the rules across sections
# --------------------------------------------------------------------------------------------------


def _build_algo(data: Any) -> AlgoSection:
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"algo: expected a mapping of fields, got {data!r}")
    name = data.get("name", registry.DEFAULT)
    if not isinstance(name, str):
        raise ConfigError(f"algo.name: {name!r} is not a string")
    try:
        entry = registry.entry(name)
    except ValueError as err:
        raise ConfigError(str(err)) from None
    config = build_dataclass(entry.config_class, data, "algo", exclude=("name",))
    return AlgoSection(name=name, config=config)


def config_from_dict(data: Mapping[str, Any] | None, overrides: Iterable[str] = ()) -> ExperimentConfig:
    """Build and validate an :class:`ExperimentConfig` from a raw mapping (e.g. a parsed YAML file).

    Raises:
        ConfigError: naming the first offending dotted field.
    """
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"config: the top level must be a mapping of sections, got {data!r}")
    data = apply_overrides(data, overrides)
    for key in data:
        if key not in _SECTIONS:
            close = difflib.get_close_matches(str(key), _SECTIONS, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ConfigError(f"{key}: unknown section{hint}; allowed: {', '.join(_SECTIONS)}")
    hints = typing.get_type_hints(ExperimentConfig)
    sections = {key: build_dataclass(hints[key], data.get(key), key) for key in _PLAIN_SECTIONS}
    cfg = ExperimentConfig(name=coerce(data.get("name", "experiment"), str, "name"),
                           algo=_build_algo(data.get("algo")), **sections)
    _check_across_sections(cfg)
    unused = cfg.exploration.unused_sections()
    if unused:
        log.warning("exploration: %s %s no effect with exploration.kind: %r", ", ".join(unused),
                    "has" if len(unused) == 1 else "have", cfg.exploration.kind)
    return cfg


def _check_across_sections(cfg: ExperimentConfig) -> None:
    """Constraints that involve more than one section."""
    if cfg.train.steps_per_iteration > cfg.train.total_steps:
        raise ConfigError(
            f"train.steps_per_iteration: {cfg.train.steps_per_iteration} is larger than "
            f"train.total_steps = {cfg.train.total_steps}"
        )
    entry = registry.entry(cfg.algo.name)
    entry.loop_class.check_config(cfg)
    try:
        entry.algorithm_class.check_exploration(cfg.algo.config, cfg.exploration)
    except ValueError as err:
        raise ConfigError(str(err)) from None
    _check_transfer_names(cfg)


def _check_transfer_names(cfg: ExperimentConfig) -> None:
    """Layer names must live under the algorithm's networks (the full check needs the checkpoint)."""
    tr = cfg.transfer
    policy_root, value_root = registry.entry(cfg.algo.name).roots
    for i, name in enumerate(tr.freeze):
        root = name.split(".", 1)[0]
        if root not in (policy_root, value_root):
            raise ConfigError(
                f"transfer.freeze[{i}]: {name!r} is not a layer of {cfg.algo.name.upper()}; names start with "
                f"{policy_root!r} (policy) or {value_root!r} (value/critic), e.g. {policy_root}.net.trunk"
            )
        if root == value_root and not tr.critic:
            raise ConfigError(
                f"transfer.freeze[{i}]: {name!r} freezes the {value_root} network, but transfer.critic is "
                "false (it would stay at its random initialisation); set transfer.critic: true or drop it"
            )


def load_config(path: str | Path, overrides: Iterable[str] = ()) -> ExperimentConfig:
    """Read a YAML experiment file, apply ``--set`` overrides, build and validate the config.

    Args:
        path: YAML file, the name of a shipped experiment (``default``; see :mod:`cluster.config.shipped`), or
            ``env:NAME``: the YAML text in the environment variable NAME (what ``climb submit`` ships).
        overrides: ``"dotted.key=value"`` strings, applied in order after the file is read.

    Raises:
        ConfigError: neither a file nor a shipped name, not YAML, or any invalid field (named with its
            dotted path).
    """
    text, where = _config_text(path)
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise ConfigError(f"config: {where} is not valid YAML: {' '.join(str(err).split())}") from None
    return config_from_dict(data, overrides)


#: ``climb train env:NAME`` reads the experiment's YAML from the environment variable NAME: how ``climb
#: submit`` ships a config that is not inside the uploaded folder (a pip-installed climb has none).
ENV_PREFIX = "env:"


def _config_text(path: str | Path) -> tuple[str, str]:
    """(YAML text, how to name it in errors) of a file, a shipped name or ``env:NAME``."""
    name = str(path)
    if name.startswith(ENV_PREFIX) and not Path(name).is_file():
        var = name[len(ENV_PREFIX):]
        if var not in os.environ:
            raise ConfigError(f"config: {name!r}: the environment variable {var} is not set")
        return os.environ[var], f"the YAML of ${var}"
    resolved = shipped.resolve(path)
    return resolved.read_text(), repr(str(resolved))


def config_to_dict(cfg: ExperimentConfig) -> dict[str, Any]:
    """Plain nested dict (lists, not tuples) that :func:`config_from_dict` turns back into ``cfg``.

    The ``algo`` section is flattened back to ``{name: ..., <algo fields>}`` as in the YAML file.
    """
    out: dict[str, Any] = {"name": cfg.name, "env": to_plain(cfg.env)}
    out["algo"] = {"name": cfg.algo.name, **to_plain(cfg.algo.config)}
    for key in _PLAIN_SECTIONS[1:]:
        out[key] = to_plain(getattr(cfg, key))
    return out


def _flat(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, Mapping) and v:
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def config_differences(cfg: ExperimentConfig) -> dict[str, Any]:
    """The dotted keys whose values differ from the defaults (those of the run's algorithm for ``algo.*``)
    with their values, plus ``name``, ``env.id``, ``algo.name`` and ``train.seed`` always: what tells a run
    apart from the others (TensorBoard's HParams columns). Lists and mappings become their YAML text."""
    base = config_from_dict({"algo": {"name": cfg.algo.name}})
    mine, default = _flat(config_to_dict(cfg)), _flat(config_to_dict(base))
    keys = ["name", "env.id", "algo.name", "train.seed"]
    keys += [k for k in mine if k not in keys and mine[k] != default.get(k, object())]
    out = {}
    for k in keys:
        v = mine[k]
        out[k] = v if isinstance(v, bool | int | float | str) or v is None else \
            yaml.safe_dump(v, default_flow_style=True, width=1000).strip()
    return out
