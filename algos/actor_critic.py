"""What the on-policy Gaussian actor-critics (TRPO, PPO) share: networks, normalizers, GAE, weights for the
workers, transfer and checkpoint state. Each algorithm's file then holds only its own update.

:class:`GaussianActorCritic` builds on :class:`algos.learner.ActorCriticLearner` (the constructor checks,
``obs_norm``, ``modules``, frozen layers, the skeleton of ``load_pretrained``, ``state_io_sizes``) and
implements everything else of :class:`algos.base.Algorithm` but ``update`` (and the optimizer its update
steps with). A subclass sets :attr:`~GaussianActorCritic.config_class`, builds its optimizer in
:meth:`~GaussianActorCritic._build_optimizer` and adds its own state through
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
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
import torch

from algos import seeding, transfer
from algos.learner import ActorCriticLearner, norm_numpy, obs_normalizer
from algos.maths import gae
from algos.networks import build_gaussian_policy, build_value_function
from algos.normalizer import RunningMeanStd
from algos.policy import GaussianActorPolicy
from algos.storage import TransitionBatch

__all__ = ["GaussianActorCritic", "norm_state"]


class GaussianActorCritic(ActorCriticLearner):
    """Gaussian policy ``pi`` and value function ``vf`` with their normalizers (see the module docstring).

    Args:
        obs_dim, act_dim, action_low, action_high, config, device: see
            :class:`~algos.learner.ActorCriticLearner` (executed actions are clipped into the box by the
            worker policy; the Gaussian itself is unbounded).
        seed: seeds network initialisation (inside a forked torch RNG, the global RNG is left
            untouched) and the minibatch / acting generators.

    Networks: ``pi`` and ``vf``, so freeze names read "pi.net.trunk", "pi.log_std", "vf.net.trunk.0".
    """

    policy_root: ClassVar[str] = "pi"
    value_root: ClassVar[str] = "vf"
    net_fields: ClassVar[tuple[str, str]] = ("policy_net", "value_net")
    on_policy: ClassVar[bool] = True
    action_size_key: ClassVar[str] = "log_std"

    def __init__(self, obs_dim: int, act_dim: int, action_low: np.ndarray, action_high: np.ndarray,
                 config: Any = None, device: str | torch.device = "cpu", seed: int = 0) -> None:
        super().__init__(obs_dim, act_dim, action_low, action_high, config, device)
        cfg = self.config
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            self.pi = build_gaussian_policy(self.obs_dim, self.act_dim, cfg.policy_net, cfg.init_log_std)
            self.vf = build_value_function(self.obs_dim, cfg.value_net)
        self.pi.to(self.device)
        self.vf.to(self.device)
        self.ret_norm = RunningMeanStd((), clip=None) if cfg.normalize_values else None
        # streams apart from the envs' (seeded with small integers from the same run seed; algos/seeding.py)
        self.rng = np.random.default_rng(seeding.stream(seed, seeding.LEARNER, 0))
        self.act_rng = np.random.default_rng(seeding.stream(seed, seeding.LEARNER, 1))
        self.iterations = 0
        self.total_steps = 0
        self._residual = False
        self._build_optimizer()

    # ------------------------------------------------------------------------------------------
    # acting / weights / worker side
    # ------------------------------------------------------------------------------------------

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
        return GaussianActorPolicy(actor, obs_normalizer(obs_dim, config), low, high, seed=seed)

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

    def _load_pretrained_state(self, src: Mapping[str, Any], residual: bool, load_critic: bool) -> None:
        """Copy ``pi`` (and ``vf`` with its return statistics) after checking the sizes, and the observation
        statistics: the trunk expects inputs normalized as in its own run (unless frozen they keep updating
        in this run, which changes what a frozen layer computes for the same observation). A residual
        source makes ``pi`` residual; ``residual``: the policy's mean becomes ``head([trunk(obs), obs])``."""
        name = type(self).__name__
        pi_state = transfer.to_tensor_state(src["pi"])
        pre_obs, pre_act = self._policy_io_sizes(pi_state)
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
        self._load_obs_norm(src)
        if load_critic and self.ret_norm is not None and src.get("ret_norm") is not None:
            self.ret_norm.load_state_dict(norm_numpy(src["ret_norm"]))
        if residual:
            self._make_residual()

    def _make_residual(self) -> None:
        self.pi.net = transfer.residualize(self.pi.net)
        self._residual = True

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
        self._set_frozen(state.get("frozen", ()))
        self._build_optimizer()
        self._load_extra_state(state)
        self._load_obs_norm(state)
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
