"""Frozen-layer transfer between runs: the cluster side of ``transfer:`` in the experiment config.

The learning side lives in :mod:`algos.transfer` and the algorithms' ``load_pretrained``; this module
connects it to run folders and checkpoints (thesis section 4.9: start from the multi-slope policy,
freeze its trunk, train a residual head on the course with potholes).

Flow of a transferred run (``climb train`` with ``transfer.checkpoint`` set, not resuming):

1. :func:`prepare_transfer` (the CLI before Ray starts, the driver again before any actor starts) reads
   the source checkpoint with :func:`cluster.outputs.checkpoint.load_checkpoint` (``weights_only=True``),
   checks the algorithm and the observation/action sizes against this run's env, and performs a *dry run*: it
   builds this run's algorithm on the CPU and applies the transfer to it, so unknown layer names and
   hidden-size mismatches fail here, as a one-line :class:`~cluster.errors.ConfigError`.
2. The driver sends the source's algorithm state (replay data dropped) to the Learner actor through
   the object store (so the learner need not see the driver's file system), which hands it to its
   algorithm's ``load_pretrained`` (``algos.base.Algorithm``).
3. Rollout workers build their policy copy with the same structure (``WorkerSpec.residual``); the
   strict ``load_weights`` of the first broadcast checks that it matches.

A resumed transferred run does none of this: its own checkpoint already carries the residual head and
the frozen names, which ``load_state_dict`` restores.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from algos.policy import ACTOR_PREFIX
from cluster.config import registry
from cluster.config.sections import ExperimentConfig
from cluster.errors import ConfigError
from cluster.outputs.checkpoint import CheckpointError, latest_checkpoint, load_checkpoint
from cluster.runtime.factory import env_spaces, learner_spec, make_algorithm

__all__ = ["TransferSource", "prepare_transfer"]

#: Parts of an algorithm state (DDPG's replay buffers) the transfer never uses, and that can be very large.
_REPLAY_KEYS = ("replay", "replay_explore")


@dataclass(frozen=True)
class TransferSource:
    """A validated transfer source.

    Attributes:
        path: the checkpoint file read (a run folder resolves to its newest checkpoint).
        algo_state: the source's algorithm state (``state["learner"]["algo"]``, without replay data).
        source_env: the source run's ``env.id`` (from its stored config; ``"?"`` when absent).
        frozen: full names of the parameters the dry run froze, e.g. ``("pi.net.trunk.0.bias", ...)``.
        residual: whether the transferred policy has the residual head (``actor/net.head.*`` weights);
            the rollout workers must build the same structure.
    """

    path: Path
    algo_state: dict[str, Any]
    source_env: str
    frozen: tuple[str, ...]
    residual: bool


def _same_networks(source: str | None, target: str) -> bool:
    """Whether a ``source`` run's networks can start a ``target`` run: the same algorithm, or two whose
    networks are the same modules (TRPO's and PPO's Gaussian policy and value function)."""
    if source == target:
        return True
    if source not in registry.ALGORITHMS:
        return False
    a, b = registry.entry(source), registry.entry(target)
    return a.roots == b.roots and a.algorithm_class.net_fields == b.algorithm_class.net_fields


def _env_text(env_id: Any, kwargs: Any) -> str:
    """``"climb/AntSlope-v0 {'slope_deg': 9.0}"``: which env a size belongs to, for error messages."""
    return f"{env_id} {dict(kwargs)}" if isinstance(kwargs, dict) and kwargs else str(env_id)


def _read_source(cfg: ExperimentConfig) -> tuple[Path, dict[str, Any]]:
    """The checkpoint file ``transfer.checkpoint`` names (a run folder: its newest) and its state."""
    path = Path(cfg.transfer.checkpoint)
    if not path.exists():
        raise ConfigError(
            f"transfer.checkpoint: {str(path)!r} does not exist; give another run's folder or one of its "
            "checkpoints/ckpt_*.pt files"
        )
    if path.is_dir():
        found = latest_checkpoint(path)
        if found is None:
            raise ConfigError(
                f"transfer.checkpoint: {str(path)!r} holds no checkpoint (ckpt_*.pt) here or in checkpoints/"
            )
        path = found
    try:
        return path, load_checkpoint(path)
    except CheckpointError as err:
        raise ConfigError(f"transfer.checkpoint: {err}") from None


def _source_algo_name(state: dict[str, Any], algo_state: dict[str, Any]) -> str | None:
    """The source run's ``algo.name``: from its stored config, else from its networks' names."""
    config = state.get("config")
    name = (config.get("algo") or {}).get("name") if isinstance(config, dict) else None
    return name if isinstance(name, str) else registry.name_of_state(algo_state)


def _check_sizes(cfg: ExperimentConfig, path: Path, algo_state: dict[str, Any], source_env: str,
                 spaces: tuple[int, int, np.ndarray, np.ndarray]) -> None:
    """The source networks were built for this run's observation and action sizes."""
    cls = registry.entry(cfg.algo.name).algorithm_class
    try:
        pre_obs, pre_act = cls.state_io_sizes(algo_state)
    except (KeyError, ValueError) as err:
        raise ConfigError(f"transfer.checkpoint: {path}: cannot read the network sizes ({err})") from None
    for what, pre, now in (("observation", pre_obs, spaces[0]), ("action", pre_act, spaces[1])):
        if pre != now:
            raise ConfigError(
                f"transfer.checkpoint: pretrained {what} size {pre} ({source_env}) != this run's {what} size "
                f"{now} ({_env_text(cfg.env.id, cfg.env.kwargs)}); transfer needs equal sizes"
            )


def _dry_run(cfg: ExperimentConfig, path: Path, algo_state: dict[str, Any],
             spaces: tuple[int, int, np.ndarray, np.ndarray]) -> tuple[list[str], bool]:
    """Exactly what the learner will do, on a throw-away CPU copy of this run's algorithm; returns the
    frozen names and whether the policy has the residual head."""
    tr = cfg.transfer
    algo = make_algorithm(learner_spec(cfg, spaces), device="cpu")
    try:
        frozen = algo.load_pretrained(algo_state, freeze=list(tr.freeze), residual=tr.residual,
                                      load_critic=tr.critic, freeze_normalizer=tr.freeze_normalizer)
    except (ValueError, RuntimeError) as err:  # torch's RuntimeError for shape mismatches may come through
        text = " ".join(str(err).split())
        if "matches no parameter" in text:
            raise ConfigError(f"transfer.freeze: {text}") from None
        if "size mismatch" in text or "shapes differ" in text:
            nets = "/".join(type(algo).net_fields)
            text = (f"the network shapes of {path} differ from this config's algo.{nets} (they must equal "
                    f"the source run's): {text[:300]}")
        raise ConfigError(f"transfer.checkpoint: {text}") from None
    return list(frozen), f"{ACTOR_PREFIX}net.head.weight" in algo.policy_weights()


def prepare_transfer(cfg: ExperimentConfig, spaces: tuple[int, int, np.ndarray, np.ndarray] | None = None,
                     ) -> TransferSource | None:
    """Read and fully validate ``cfg.transfer``; None when the config asks for no transfer.

    Args:
        cfg: a :class:`cluster.config.sections.ExperimentConfig`.
        spaces: ``(obs_dim, act_dim, action_low, action_high)`` of this run's env when already known
            (the driver has them); otherwise one env is built to read them.

    Raises:
        ConfigError: one line naming ``transfer.checkpoint`` (missing/truncated/foreign file, another
            algorithm, observation or action sizes differ - both sizes named - or hidden sizes differ)
            or ``transfer.freeze`` (a layer name that matches no parameter; the available ones listed).
    """
    if not cfg.transfer.enabled:
        return None
    path, state = _read_source(cfg)
    learner = state.get("learner")
    if not isinstance(learner, dict) or not isinstance(learner.get("algo"), dict):
        raise ConfigError(f"transfer.checkpoint: {path} is not a training checkpoint (no learner/algo state)")
    algo_state = {k: v for k, v in learner["algo"].items() if k not in _REPLAY_KEYS}
    src_algo = _source_algo_name(state, algo_state)
    if not _same_networks(src_algo, cfg.algo.name):
        raise ConfigError(
            f"transfer.checkpoint: {path} is a {src_algo or 'unknown'} run but algo.name is "
            f"{cfg.algo.name!r}; transfer needs the same algorithm, or one with the same networks (trpo and "
            "ppo share theirs)"
        )
    config = state.get("config") if isinstance(state.get("config"), dict) else {}
    source_env = _env_text((config.get("env") or {}).get("id", "?"), (config.get("env") or {}).get("kwargs"))
    if spaces is None:
        spaces = env_spaces(cfg.env.id, dict(cfg.env.kwargs))
    _check_sizes(cfg, path, algo_state, source_env, spaces)
    frozen, residual = _dry_run(cfg, path, algo_state, spaces)
    return TransferSource(path=path, algo_state=algo_state, source_env=source_env,
                          frozen=tuple(frozen), residual=residual)
