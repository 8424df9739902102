"""Frozen-layer transfer between runs: the cluster side of ``transfer:`` in the experiment config.

The learning side lives in :mod:`algos.transfer` and the algorithms' ``load_pretrained``; this module
connects it to run folders and checkpoints (thesis section 4.9: start from the multi-slope policy,
freeze its trunk, train a residual head on the course with potholes).

Flow of a transferred run (``climb train`` with ``transfer.checkpoint`` set, not resuming):

1. :func:`prepare_transfer` (the CLI before Ray starts, the driver again before any actor starts) reads
   the source checkpoint with :func:`cluster.checkpoint.load_checkpoint` (``weights_only=True``), checks
   the algorithm and the observation/action sizes against this run's env, and performs a *dry run*: it
   builds this run's algorithm on the CPU and applies the transfer to it, so unknown layer names and
   hidden-size mismatches fail here, as a one-line :class:`~cluster.config.ConfigError`.
2. The driver sends the source's algorithm state (replay data dropped) to the Learner actor through
   the object store (so the learner need not see the driver's file system), which calls
   :func:`apply_transfer` on its algorithm.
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

__all__ = ["TransferSource", "apply_transfer", "prepare_transfer", "source_sizes"]

#: Parts of a DDPG state the transfer never uses (and that can be very large).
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


def apply_transfer(algo: Any, algo_name: str, source: Any, freeze, residual: bool, critic: bool,
                   freeze_normalizer: bool | None = None) -> list[str]:
    """Load ``source`` into ``algo`` through its ``load_pretrained``; returns the frozen parameter names.

    Maps the config's uniform fields onto each algorithm's keywords (TRPO ``load_value``, DDPG
    ``load_critic``; ``residual`` is passed explicitly to both, so neither algorithm's default applies).
    """
    names = list(freeze)
    if algo_name == "trpo":
        frozen = algo.load_pretrained(source, freeze=names, residual=bool(residual), load_value=bool(critic),
                                      freeze_normalizer=freeze_normalizer)
    else:
        frozen = algo.load_pretrained(source, freeze=names, residual=bool(residual), load_critic=bool(critic),
                                      freeze_normalizer=freeze_normalizer)
    return list(frozen)


def source_sizes(algo_name: str, algo_state: dict[str, Any]) -> tuple[int, int]:
    """``(obs_dim, act_dim)`` the source networks were built for, read from their weight shapes."""
    from algos.transfer import input_size

    if algo_name == "trpo":
        pi = algo_state["pi"]
        return input_size(pi, "net.trunk.0."), int(np.asarray(pi["log_std"]).shape[0])
    sizes = algo_state.get("sizes")
    if isinstance(sizes, dict) and "obs_dim" in sizes and "act_dim" in sizes:
        return int(sizes["obs_dim"]), int(sizes["act_dim"])
    actor = algo_state["actor"]
    return input_size(actor, "net.trunk.0."), int(np.asarray(actor["center"]).shape[0])


def _source_algo_name(state: dict[str, Any], algo_state: dict[str, Any]) -> str | None:
    config = state.get("config")
    name = (config.get("algo") or {}).get("name") if isinstance(config, dict) else None
    if isinstance(name, str):
        return name
    if "pi" in algo_state and "vf" in algo_state:
        return "trpo"
    if "actor" in algo_state and "critic" in algo_state:
        return "ddpg"
    return None


def _env_text(env_id: Any, kwargs: Any) -> str:
    """``"climb/AntSlope-v0 {'slope_deg': 9.0}"``: which env a size belongs to, for error messages."""
    return f"{env_id} {dict(kwargs)}" if isinstance(kwargs, dict) and kwargs else str(env_id)


def prepare_transfer(cfg, spaces: tuple[int, int, np.ndarray, np.ndarray] | None = None,
                     ) -> TransferSource | None:
    """Read and fully validate ``cfg.transfer``; None when the config asks for no transfer.

    Args:
        cfg: a :class:`cluster.config.ExperimentConfig`.
        spaces: ``(obs_dim, act_dim, action_low, action_high)`` of this run's env when already known
            (the driver has them); otherwise one env is built to read them.

    Raises:
        ConfigError: one line naming ``transfer.checkpoint`` (missing/truncated/foreign file, another
            algorithm, observation or action sizes differ - both sizes named - or hidden sizes differ)
            or ``transfer.freeze`` (a layer name that matches no parameter; the available ones listed).
    """
    from cluster.checkpoint import CheckpointError, latest_checkpoint, load_checkpoint
    from cluster.config import ConfigError

    tr = cfg.transfer
    if not tr.enabled:
        return None
    path = Path(tr.checkpoint)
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
        state = load_checkpoint(path)
    except CheckpointError as err:
        raise ConfigError(f"transfer.checkpoint: {err}") from None
    learner = state.get("learner")
    if not isinstance(learner, dict) or not isinstance(learner.get("algo"), dict):
        raise ConfigError(f"transfer.checkpoint: {path} is not a training checkpoint (no learner/algo state)")
    algo_state = {k: v for k, v in learner["algo"].items() if k not in _REPLAY_KEYS}
    src_algo = _source_algo_name(state, algo_state)
    if src_algo != cfg.algo.name:
        raise ConfigError(
            f"transfer.checkpoint: {path} is a {src_algo or 'unknown'} run but algo.name is "
            f"{cfg.algo.name!r}; transfer needs the same algorithm"
        )
    config = state.get("config") if isinstance(state.get("config"), dict) else {}
    source_env = _env_text((config.get("env") or {}).get("id", "?"), (config.get("env") or {}).get("kwargs"))

    if spaces is None:
        from cluster.actors import env_spaces

        spaces = env_spaces(cfg.env.id, dict(cfg.env.kwargs))
    obs_dim, act_dim, low, high = spaces
    try:
        pre_obs, pre_act = source_sizes(src_algo, algo_state)
    except (KeyError, ValueError) as err:
        raise ConfigError(f"transfer.checkpoint: {path}: cannot read the network sizes ({err})") from None
    for what, pre, now in (("observation", pre_obs, obs_dim), ("action", pre_act, act_dim)):
        if pre != now:
            raise ConfigError(
                f"transfer.checkpoint: pretrained {what} size {pre} ({source_env}) != this run's {what} size "
                f"{now} ({_env_text(cfg.env.id, cfg.env.kwargs)}); transfer needs equal sizes"
            )

    # Dry run: exactly what the learner will do, on a throw-away CPU copy of this run's algorithm.
    from algos.policy import ACTOR_PREFIX
    from cluster.actors import LearnerSpec, make_algorithm

    spec = LearnerSpec(
        algo=cfg.algo.name, algo_config=cfg.algo.config, obs_dim=obs_dim, act_dim=act_dim,
        action_low=tuple(float(x) for x in low), action_high=tuple(float(x) for x in high),
        seed=cfg.train.seed,
    )
    algo = make_algorithm(spec, device="cpu")
    try:
        frozen = apply_transfer(algo, cfg.algo.name, algo_state, tr.freeze, tr.residual, tr.critic,
                                tr.freeze_normalizer)
    except (ValueError, RuntimeError) as err:  # DDPG lets torch's RuntimeError for shape mismatches through
        text = " ".join(str(err).split())
        if "matches no parameter" in text:
            raise ConfigError(f"transfer.freeze: {text}") from None
        if "size mismatch" in text or "shapes differ" in text:
            nets = "policy_net/value_net" if cfg.algo.name == "trpo" else "actor_net/critic_net"
            text = (f"the network shapes of {path} differ from this config's algo.{nets} (they must equal "
                    f"the source run's): {text[:300]}")
        raise ConfigError(f"transfer.checkpoint: {text}") from None
    residual = f"{ACTOR_PREFIX}net.head.weight" in algo.policy_weights()
    return TransferSource(path=path, algo_state=algo_state, source_env=source_env,
                          frozen=tuple(frozen), residual=residual)
