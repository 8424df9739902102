"""What the on-policy Gaussian actor-critics (TRPO, PPO) share: networks, normalizers, GAE, weights for the
workers, transfer and checkpoint state. Each algorithm's file then holds only its own update.

:class:`GaussianActorCritic` implements everything of :class:`algos.base.Algorithm` but ``update`` (and the
optimizer its update steps with). A subclass sets :attr:`~GaussianActorCritic.config_class`, builds its
optimizer in :meth:`~GaussianActorCritic._build_optimizer` and adds its own state through
:meth:`~GaussianActorCritic._extra_state` / :meth:`~GaussianActorCritic._load_extra_state`.

Networks (``modules``): ``pi``, a Gaussian policy ``N(mean = net(s), std = exp(log_std))`` with a
state-independent ``log_std``, and ``vf``, a state-value network; both read observations standardized by
the running statistics ``obs_norm`` (when ``normalize_observations``) as they were when the batch was
collected, and ``vf`` predicts returns standardized by ``ret_norm`` (when ``normalize_values``).

The config must have the fields ``policy_net``, ``value_net``, ``init_log_std``, ``normalize_observations``,
``obs_clip``, ``normalize_values``, ``gamma`` and ``gae_lambda`` (``algos.config.TRPOConfig``,
``PPOConfig``).
"""

from __future__ import annotations

import copy
import os
from collections.abc import Iterable, Mapping
from typing import Any, ClassVar

import numpy as np
import torch
from torch import nn

from algos import seeding, transfer
from algos.maths import gae
from algos.networks import build_gaussian_policy, build_value_function
from algos.normalizer import RunningMeanStd
from algos.policy import GaussianActorPolicy, make_weights
from algos.storage import TransitionBatch

__all__ = ["GaussianActorCritic", "norm_numpy", "norm_state"]


class GaussianActorCritic:
    """Gaussian policy ``pi`` and value function ``vf`` with their normalizers (see the module docstring).

    Args:
        obs_dim, act_dim: D, A.
        action_low, action_high: (A,) action box (executed actions are clipped into it by the
            worker policy; the Gaussian itself is unbounded).
        config: an instance of :attr:`config_class` (None: its defaults).
        device: torch device of the learner ("cpu", "cuda").
        seed: seeds network initialisation (inside a forked torch RNG, the global RNG is left
            untouched) and the minibatch / acting generators.

    Attributes:
        modules: ``nn.ModuleDict({"pi": ..., "vf": ...})``; freeze names are relative to it,
            e.g. "pi.net.trunk", "pi.log_std", "vf.net.trunk.0".
    """

    policy_root: ClassVar[str] = "pi"
    value_root: ClassVar[str] = "vf"
    net_fields: ClassVar[tuple[str, str]] = ("policy_net", "value_net")
    on_policy: ClassVar[bool] = True
    config_class: ClassVar[type]

    def __init__(self, obs_dim: int, act_dim: int, action_low: np.ndarray, action_high: np.ndarray,
                 config: Any = None, device: str | torch.device = "cpu", seed: int = 0) -> None:
        name, cls = type(self).__name__, self.config_class
        self.config = cfg = config if config is not None else cls()
        if not isinstance(cfg, cls):
            raise ValueError(f"config must be a {cls.__name__}, got {type(cfg).__name__}")
        self.obs_dim, self.act_dim = int(obs_dim), int(act_dim)
        self.action_low = np.asarray(action_low, np.float32).reshape(-1)
        self.action_high = np.asarray(action_high, np.float32).reshape(-1)
        if self.action_low.shape != (self.act_dim,) or self.action_high.shape != (self.act_dim,):
            raise ValueError(
                f"{name}: action_low/high shapes {self.action_low.shape}/{self.action_high.shape}"
                f" != ({self.act_dim},)"
            )
        self.device = torch.device(device)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            self.pi = build_gaussian_policy(obs_dim, act_dim, cfg.policy_net, cfg.init_log_std)
            self.vf = build_value_function(obs_dim, cfg.value_net)
        self.pi.to(self.device)
        self.vf.to(self.device)
        self.modules = nn.ModuleDict({"pi": self.pi, "vf": self.vf})
        self.obs_norm = RunningMeanStd((obs_dim,), clip=cfg.obs_clip) if cfg.normalize_observations else None
        self.ret_norm = RunningMeanStd((), clip=None) if cfg.normalize_values else None
        # streams apart from the envs' (seeded with small integers from the same run seed; algos/seeding.py)
        self.rng = np.random.default_rng(seeding.stream(seed, seeding.LEARNER, 0))
        self.act_rng = np.random.default_rng(seeding.stream(seed, seeding.LEARNER, 1))
        self.iterations = 0
        self.total_steps = 0
        self._residual = False
        self._frozen: list[str] = []
        self._build_optimizer()

    def _build_optimizer(self) -> None:
        """(Re)build the optimizer(s) over the trainable parameters (after construction and transfer)."""
        raise NotImplementedError

    def finish_update(self) -> dict[str, float]:
        """Deferred work of the last update; ``{}`` (an algorithm with none keeps this)."""
        return {}

    # ------------------------------------------------------------------------------------------
    # acting / weights / worker side
    # ------------------------------------------------------------------------------------------

    def _norm_obs(self, obs: np.ndarray) -> torch.Tensor:
        obs = np.asarray(obs, np.float32)
        if self.obs_norm is not None:
            obs = self.obs_norm.normalize(obs)
        return torch.as_tensor(obs, device=self.device)

    def _values(self, obs_t: torch.Tensor) -> torch.Tensor:
        """De-standardized V(s): (B, D) normalized obs -> (B,)."""
        v = self.vf(obs_t)
        if self.ret_norm is not None:
            v = v * float(self.ret_norm.std) + float(self.ret_norm.mean)
        return v

    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        """(N, D) raw observations -> (N, A) actions clipped into the box (mean if deterministic)."""
        with torch.no_grad():
            mean, log_std = self.pi(self._norm_obs(np.atleast_2d(obs)))
        mean = mean.detach().cpu().numpy()
        if not deterministic:
            mean = mean + np.exp(log_std.detach().cpu().numpy()) * self.act_rng.standard_normal(mean.shape)
        return np.clip(mean, self.action_low, self.action_high).astype(np.float32)

    def make_policy(self, seed: int = 0) -> GaussianActorPolicy:
        """A CPU copy (:class:`~algos.policy.GaussianActorPolicy`) of the current policy, for
        single-process scripts; the cluster's workers use :meth:`worker_policy` instead."""
        return GaussianActorPolicy(self.pi, self.obs_norm, self.action_low, self.action_high, seed=seed)

    def policy_weights(self) -> dict[str, np.ndarray]:
        """Actor parameters + observation statistics as NumPy arrays (see :mod:`algos.policy`)."""
        return make_weights(self.pi, self.obs_norm)

    @classmethod
    def worker_policy(cls, obs_dim: int, act_dim: int, action_low: np.ndarray, action_high: np.ndarray,
                      config: Any, residual: bool = False, seed: int = 0) -> GaussianActorPolicy:
        """A rollout worker's policy copy, built from ``config`` alone (no value net, optimizer or
        return normalizer); its values come with the first ``load_weights(algo.policy_weights())``,
        which is strict. ``residual``: with the residual head of a transferred learner.
        ``seed`` seeds the initialisation (in a forked torch RNG) and the action noise."""
        low, high = np.asarray(action_low, np.float32), np.asarray(action_high, np.float32)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            actor = build_gaussian_policy(obs_dim, act_dim, config.policy_net, config.init_log_std)
        if residual:
            actor.net = transfer.residualize(actor.net)
        obs_norm = RunningMeanStd((obs_dim,), clip=config.obs_clip) if config.normalize_observations else None
        return GaussianActorPolicy(actor, obs_norm, low, high, seed=seed)

    @classmethod
    def check_exploration(cls, config: Any, exploration: Any) -> None:
        """An on-policy algorithm explores through its own Gaussian only: ``exploration.kind`` must be
        "none" and ``exploration.warmup_steps`` 0 (raises ``ValueError`` naming the field otherwise)."""
        kind, warmup = exploration.kind, exploration.warmup_steps
        if kind == "none" and not warmup:
            return
        field, value = ("exploration.kind", repr(kind)) if kind != "none" else (
            "exploration.warmup_steps", str(warmup))
        raise ValueError(
            f"{field}: {value} does not work with {cls.__name__}, which is on-policy and explores through "
            "its own Gaussian policy (actions from another process have no probability under it); use "
            "exploration: {kind: none, warmup_steps: 0}"
        )

    # ------------------------------------------------------------------------------------------
    # the batch and its advantages
    # ------------------------------------------------------------------------------------------

    def _check_batch(self, batch: TransitionBatch) -> None:
        """Refuse a batch of other sizes, or one whose actions did not come from the policy."""
        name = type(self).__name__
        if not isinstance(batch, TransitionBatch):
            raise ValueError(f"batch must be a TransitionBatch, got {type(batch).__name__}")
        if batch.obs_dim != self.obs_dim or batch.act_dim != self.act_dim:
            raise ValueError(
                f"batch obs/action sizes ({batch.obs_dim}, {batch.act_dim})"
                f" != {name}'s ({self.obs_dim}, {self.act_dim})"
            )
        if batch.exploratory.any():
            # the surrogate is an on-policy importance ratio: an action chosen by an external
            # exploration process has no log-probability under pi_old.
            raise ValueError(
                f"batch.exploratory has {int(batch.exploratory.sum())} exploratory steps; {name} is "
                "on-policy and explores through its Gaussian policy: use exploration kind 'none'"
            )
        if batch.raw_actions is not None:
            executed = np.clip(batch.raw_actions, self.action_low, self.action_high)
            off = np.abs(batch.actions - executed) > 1e-5 * (1.0 + np.abs(executed))
            if off.any():
                # e.g. a uniform warm-up (exploration.warmup_steps) replaced the policy's actions
                raise ValueError(
                    f"batch.actions differ from the clipped policy samples (raw_actions) at {int(off.sum())} "
                    f"entries: the executed actions did not come from the policy, and {name} is on-policy"
                )

    def _batch_tensors(self, batch: TransitionBatch) -> tuple[np.ndarray, torch.Tensor, torch.Tensor,
                                                               torch.Tensor]:
        """Raw obs (B, D), then normalized obs and next obs (B, D) with the collection-time statistics, and
        the actions (B, A): the Gaussian's unclipped samples (``raw_actions``) when the batch has them."""
        b = batch.num_steps * batch.num_envs
        obs_raw = batch.obs.reshape(b, self.obs_dim)
        obs = self._norm_obs(obs_raw)
        next_obs = self._norm_obs(batch.next_obs.reshape(b, self.obs_dim))
        acts_np = batch.raw_actions if batch.raw_actions is not None else batch.actions
        acts = torch.as_tensor(acts_np.reshape(b, self.act_dim), device=self.device)
        return obs_raw, obs, next_obs, acts

    def _advantages(self, batch: TransitionBatch, obs: torch.Tensor, next_obs: torch.Tensor,
                    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(pre-update values V(s), GAE advantages, returns), each (B,): bootstrap from V(next_obs) at
        truncation, 0 at termination (:func:`algos.maths.gae`)."""
        cfg, dev = self.config, self.device
        t_len, n_env = batch.num_steps, batch.num_envs
        with torch.no_grad():
            values = self._values(obs)
            next_values = self._values(next_obs)
        adv, returns = gae(
            torch.as_tensor(batch.rewards, device=dev),
            values.view(t_len, n_env),
            next_values.view(t_len, n_env),
            torch.as_tensor(batch.terminated, device=dev),
            torch.as_tensor(batch.truncated, device=dev),
            cfg.gamma,
            cfg.gae_lambda,
        )
        return values, adv.reshape(t_len * n_env), returns.reshape(t_len * n_env)

    def _end_update(self, obs_raw: np.ndarray) -> None:
        """After the policy step: the observation statistics for the next collection, the counters."""
        if self.obs_norm is not None:
            self.obs_norm.update(obs_raw)
        self.iterations += 1
        self.total_steps += obs_raw.shape[0]

    # ------------------------------------------------------------------------------------------
    # transfer
    # ------------------------------------------------------------------------------------------

    def load_pretrained(
        self,
        source: str | os.PathLike | Mapping[str, Any],
        freeze: Iterable[str] = (),
        residual: bool = False,
        load_critic: bool = True,
        freeze_normalizer: bool | None = None,
    ) -> list[str]:
        """Start from another run's policy (and value function), freezing named layers.

        Args:
            source: a checkpoint file / run directory (read with ``torch.load(weights_only=True)``)
                or an already loaded state; the algorithm state (a dict with "pi" and "vf": a TRPO or
                PPO run's) is found anywhere inside it.
            freeze: names relative to :attr:`modules` ("pi.net.trunk", "pi.net.trunk.0",
                "pi.log_std", "vf.net.trunk", ...); nothing by default.
            residual: thesis 4.9 residual head: the policy's mean becomes
                ``head([trunk(obs), obs])``, initialised to reproduce the pretrained policy.
            load_critic: also copy the value network and its return statistics (else it starts fresh).
            freeze_normalizer: keep the copied observation statistics fixed in this run.
                Default: True when any layer is frozen.

        The pretrained observation statistics are copied too (the trunk expects inputs
        normalized as in its own run); unless frozen they keep updating in this run, which
        changes what a frozen layer computes for the same observation.

        Returns:
            names of the frozen parameters.

        Raises:
            ValueError: observation/action sizes differ (both named), or a layer name is unknown.
        """
        self.finish_update()
        src = transfer.find_algo_state(transfer.read_state(source), (self.policy_root, self.value_root))
        self._load_pretrained_networks(src, load_critic)
        if self.obs_norm is not None and src.get("obs_norm") is not None:
            self.obs_norm.load_state_dict(norm_numpy(src["obs_norm"]))
        if load_critic and self.ret_norm is not None and src.get("ret_norm") is not None:
            self.ret_norm.load_state_dict(norm_numpy(src["ret_norm"]))
        if residual:
            self._make_residual()
        self._frozen = sorted(set(self._frozen) | set(transfer.freeze(self.modules, list(freeze))))
        transfer.fix_normalizer(self.obs_norm, self._frozen, freeze_normalizer)
        self._build_optimizer()
        return list(self._frozen)

    def _load_pretrained_networks(self, src: Mapping[str, Any], load_critic: bool) -> None:
        """Copy ``pi`` (and ``vf``) after checking the sizes; a residual source makes ``pi`` residual."""
        name = type(self).__name__
        pi_state = transfer.to_tensor_state(src["pi"])
        pre_obs, pre_act = self.state_io_sizes({"pi": pi_state})
        transfer.check_io_sizes(f"{name}.load_pretrained", pre_obs, self.obs_dim, pre_act, self.act_dim)
        if transfer.is_residual_state(pi_state) and not self._residual:
            self._make_residual()
        try:
            self.pi.load_state_dict(pi_state)
            if load_critic:
                self.vf.load_state_dict(transfer.to_tensor_state(src["vf"]))
        except RuntimeError as e:  # hidden-size mismatch: say so plainly
            raise ValueError(
                f"{name}.load_pretrained: pretrained network shapes differ from this config: {e}"
            ) from e

    def _make_residual(self) -> None:
        self.pi.net = transfer.residualize(self.pi.net)
        self._residual = True

    def frozen_parameters(self) -> list[str]:
        """Full names (relative to :attr:`modules`) of frozen parameters."""
        return transfer.frozen_parameter_names(self.modules)

    @staticmethod
    def state_io_sizes(algo_state: Mapping[str, Any]) -> tuple[int, int]:
        """``(obs_dim, act_dim)`` of a saved :meth:`state_dict`: the policy's input width and the
        length of its ``log_std``."""
        pi = algo_state["pi"]
        return transfer.input_size(pi, "net.trunk.0."), int(np.asarray(pi["log_std"]).shape[0])

    # ------------------------------------------------------------------------------------------
    # state
    # ------------------------------------------------------------------------------------------

    def _extra_state(self) -> dict[str, Any]:
        """The subclass's own part of :meth:`state_dict` (its optimizer state, ...)."""
        return {}

    def _load_extra_state(self, state: Mapping[str, Any]) -> None:
        """Restore :meth:`_extra_state` (called after the optimizer was rebuilt)."""

    def state_dict(self, include_replay: bool = True) -> dict[str, Any]:
        """Everything needed to resume exactly: networks, optimizer, normalizers, counters,
        generators, and the transfer structure (residual head, frozen names). Only plain
        containers, tensors and NumPy arrays (safe for ``torch.load(weights_only=True)``).
        Deferred work is finished first. ``include_replay`` is ignored (no replay)."""
        self.finish_update()
        return {
            "pi": {k: v.detach().cpu().clone() for k, v in self.pi.state_dict().items()},
            "vf": {k: v.detach().cpu().clone() for k, v in self.vf.state_dict().items()},
            **self._extra_state(),
            "obs_norm": norm_state(self.obs_norm),
            "ret_norm": norm_state(self.ret_norm),
            "iterations": self.iterations,
            "total_steps": self.total_steps,
            "rng": _copy_state(self.rng),
            "act_rng": _copy_state(self.act_rng),
            "residual": self._residual,
            "frozen": self.frozen_parameters(),
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore :meth:`state_dict` output (architecture changes of transfer are replayed)."""
        state = transfer.read_state(state)
        if state.get("residual") and not self._residual:
            self._make_residual()
        self.pi.load_state_dict(transfer.to_tensor_state(state["pi"]))
        self.vf.load_state_dict(transfer.to_tensor_state(state["vf"]))
        for n, p in self.modules.named_parameters():
            p.requires_grad_(n not in set(state.get("frozen", [])))
        self._frozen = list(state.get("frozen", []))
        self._build_optimizer()
        self._load_extra_state(state)
        if self.obs_norm is not None and state.get("obs_norm") is not None:
            self.obs_norm.load_state_dict(norm_numpy(state["obs_norm"]))
        if self.ret_norm is not None and state.get("ret_norm") is not None:
            self.ret_norm.load_state_dict(norm_numpy(state["ret_norm"]))
        self.iterations = int(state["iterations"])
        self.total_steps = int(state["total_steps"])
        self.rng.bit_generator.state = state["rng"]
        self.act_rng.bit_generator.state = state["act_rng"]


def _copy_state(rng: np.random.Generator) -> dict:
    return copy.deepcopy(rng.bit_generator.state)


def norm_state(norm: RunningMeanStd | None) -> dict[str, torch.Tensor] | None:
    """Normalizer statistics as float64 tensors (loadable with ``torch.load(weights_only=True)``)."""
    if norm is None:
        return None
    return {k: torch.as_tensor(np.asarray(v, dtype=np.float64)) for k, v in norm.state_dict().items()}


def norm_numpy(state: Mapping[str, Any]) -> dict[str, np.ndarray]:
    return {k: v.numpy() if isinstance(v, torch.Tensor) else np.asarray(v) for k, v in state.items()}
