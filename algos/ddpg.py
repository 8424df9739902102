"""Deep Deterministic Policy Gradient (Lillicrap et al. 2016, arXiv:1509.02971; Silver et al. 2014).

Long file: the losses, learner, buffer routing, transfer and checkpoint state of one algorithm stay in
one file that reads top to bottom.

One object holds the actor ``mu(s)``, the critic ``Q(s, a)``, their target copies, both Adam optimizers,
an optional observation normalizer and the replay buffer(s). The learner calls :meth:`DDPG.update` with
every batch the collectors produce; the update adds it to the replay buffer and performs as many gradient
steps as the update-to-data ratio (UTD) asks for, once ``learning_starts`` transitions are stored.

One gradient step (B = batch size, D = obs size, A = action size)::

    s, a, r, s', term   ~ replay                           (B, D) (B, A) (B,) (B, D) (B,)
    y      = r + gamma * (1 - term) * Q'(s', mu'(s'))      targets; time-limit truncation still bootstraps
    L_Q    = mean (Q(s, a) - y)^2                          critic loss (Lillicrap et al., eq. 4 / Alg. 1)
    L_mu   = -mean Q(s, mu(s))                             deterministic policy gradient (Silver et al. 2014)
    theta' <- tau theta + (1 - tau) theta'                 polyak, algos.maths.polyak_update

PolyRL exploration buffer (slides, Alg. 1; ``exploration_buffer="separate"``): transitions the collector
flags ``exploratory`` go to their own buffer B^e, the rest to B^d. Each critic minibatch draws a fraction
``exploration_batch_fraction`` from B^e (all of it while B^d is empty); the actor is trained only on the
B^d states of the minibatch ("update the Q critic network using off-policy exploration samples"). With
``"shared"`` there is one buffer and the flag is only recorded. Note that Gaussian and OU noise flag
every action exploratory, so "separate" only makes sense with PolyRL (or with a warm-up phase).

Transfer (thesis 4.9): :meth:`DDPG.load_pretrained` loads actor (and critic) from another run, optionally
wraps their networks with a residual head (:func:`algos.transfer.residualize`), freezes named layers and
rebuilds the optimizers from the trainable parameters only.
"""

from __future__ import annotations

import contextlib
import copy
import math
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from algos import seeding
from algos.config import DDPGConfig
from algos.learner import ActorCriticLearner, obs_normalizer
from algos.maths import polyak_update
from algos.networks import QCritic, build_deterministic_actor
from algos.optim import make_adam
from algos.policy import DeterministicActorPolicy
from algos.storage import ReplayBuffer, TransitionBatch
from algos.transfer import (
    check_io_sizes,
    input_size,
    is_residual_state,
    residualize,
    to_tensor_state,
    trainable_parameters,
)

__all__ = ["DDPG", "compute_loss_critic", "compute_loss_actor"]

# The replay fields one gradient step reads (truncation and the exploration flag are not needed).
_MINIBATCH_KEYS = ("obs", "actions", "rewards", "next_obs", "terminated")


def compute_loss_critic(
    critic: nn.Module,
    critic_target: nn.Module,
    actor_target: nn.Module,
    obs: torch.Tensor,
    actions: torch.Tensor,
    rewards: torch.Tensor,
    next_obs: torch.Tensor,
    terminated: torch.Tensor,
    gamma: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Mean squared TD error of ``Q(s, a)`` against ``r + gamma (1 - term) Q'(s', mu'(s'))``.

    Shapes: obs/next_obs (B, D) normalized, actions (B, A), rewards/terminated (B,) float.
    Returns (loss scalar, Q(s, a) (B,) detached). Only ``terminated`` stops the bootstrap: a time-limit
    truncation is not a terminal state (Pardo et al. 2018). The loss is ``F.mse_loss`` (one kernel
    forward and backward; SB3's DDPG uses the same call).
    """
    with torch.no_grad():
        target_q = critic_target(next_obs, actor_target(next_obs))
        y = rewards + gamma * (1.0 - terminated) * target_q
    q = critic(obs, actions)
    return F.mse_loss(q, y), q.detach()


def compute_loss_actor(actor: nn.Module, critic: nn.Module, obs: torch.Tensor) -> torch.Tensor:
    """``-mean Q(s, mu(s))``: minimizing it follows the deterministic policy gradient (Silver et al. 2014).

    Shapes: obs (B, D) normalized -> scalar. The caller differentiates it with respect to the actor's
    parameters only (``backward(inputs=...)``), so no gradient of the critic's weights is computed.
    The mean is taken in float32 also when the networks run under a bfloat16 autocast.
    """
    return -critic(obs, actor(obs)).float().mean()


class DDPG(ActorCriticLearner):
    """DDPG learner (see the module docstring for the maths and the buffers).

    Implements :class:`algos.base.Algorithm` on :class:`~algos.learner.ActorCriticLearner` (constructor
    checks, ``obs_norm``, ``modules``, frozen layers, the skeleton of ``load_pretrained``).

    Args:
        obs_dim, act_dim, config, device: see :class:`~algos.learner.ActorCriticLearner`; ``config`` is a
            :class:`~algos.config.DDPGConfig`.
        action_low, action_high: (A,) action box; the tanh-bounded actor never leaves it.
        seed: seeds network initialization (inside a forked torch RNG, so global state is untouched) and
            the replay sampling generators.

    Networks: ``actor`` and ``critic`` (and their target copies, outside :attr:`modules`).
    Counters: ``env_steps`` (transitions added), ``grad_steps`` (critic steps), ``actor_steps``.
    """

    policy_root: ClassVar[str] = "actor"
    value_root: ClassVar[str] = "critic"
    net_fields: ClassVar[tuple[str, str]] = ("actor_net", "critic_net")
    on_policy: ClassVar[bool] = False
    config_class: ClassVar[type] = DDPGConfig
    action_size_key: ClassVar[str] = "center"  # the box centre of the tanh-bounded actor

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        action_low: np.ndarray,
        action_high: np.ndarray,
        config: DDPGConfig | None = None,
        device: str | torch.device = "cpu",
        seed: int = 0,
    ) -> None:
        super().__init__(obs_dim, act_dim, action_low, action_high, config, device)
        cfg = self.config
        self.seed = int(seed)
        # None: plain float32 passes; otherwise the autocast dtype of the losses (DDPGConfig.matmul_dtype)
        self._amp_dtype = None if cfg.matmul_dtype == "float32" else getattr(torch, cfg.matmul_dtype)

        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(self.seed)
            # the box as given (the actor keeps its centre and half-range from float64), not the float32 copy
            actor = build_deterministic_actor(self.obs_dim, action_low, action_high, cfg.actor_net)
            critic = QCritic(self.obs_dim, self.act_dim, cfg.critic_net, cfg.critic_action_layer)
        self.actor = actor.to(self.device)
        self.critic = critic.to(self.device)
        self._build_optimizer()

        # samplers apart from the envs' streams (seeded with small integers from the same run seed)
        self.replay = ReplayBuffer(cfg.buffer_size, self.obs_dim, self.act_dim,
                                   seed=seeding.stream(self.seed, seeding.LEARNER, 0))
        self.replay_explore = (
            ReplayBuffer(cfg.buffer_size, self.obs_dim, self.act_dim,
                         seed=seeding.stream(self.seed, seeding.LEARNER, 1))
            if cfg.exploration_buffer == "separate"
            else None
        )
        self.env_steps = 0
        self.grad_steps = 0
        self.actor_steps = 0
        self._credit = 0.0  # fractional gradient steps owed (UTD carry-over)

    # ------------------------------------------------------------------ construction helpers
    def _build_optimizer(self) -> None:
        """The target copies of both networks, both Adam optimizers and the Polyak pairs, over the trainable
        parameters (after construction, transfer and loading a state)."""
        cfg = self.config
        self.actor_target = copy.deepcopy(self.actor)
        self.critic_target = copy.deepcopy(self.critic)
        for p in list(self.actor_target.parameters()) + list(self.critic_target.parameters()):
            p.requires_grad_(False)
        self._actor_params = trainable_parameters(self.actor)
        self._critic_params = trainable_parameters(self.critic)
        # Optimizers see trainable parameters only, so frozen layers get neither Adam moments nor decay.
        self.actor_optim = make_adam(self._actor_params, lr=cfg.actor_lr)
        self.critic_optim = make_adam(
            self._critic_params, lr=cfg.critic_lr, weight_decay=cfg.critic_weight_decay
        )
        # Polyak pairs of both networks, trainable parameters only: frozen ones are skipped, since
        # x * (1 - tau) + tau * x is not bitwise x in floating point and a "no-op" blend would let frozen
        # target layers drift by rounding. One list, so the blend is one multi-tensor kernel per step.
        pairs = [
            (t, o)
            for target, online in ((self.critic_target, self.critic), (self.actor_target, self.actor))
            for t, o in zip(target.parameters(), online.parameters(), strict=True)
            if o.requires_grad
        ]
        self._polyak_targets = [t for t, _ in pairs]
        self._polyak_sources = [o for _, o in pairs]

    # ------------------------------------------------------------------ acting
    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        """(N, D) raw observations -> (N, A) actions ``mu(s)`` inside the box.

        DDPG's policy is deterministic; exploration noise is added by :mod:`algos.exploration` in the
        collector, so ``deterministic`` is accepted for interface symmetry only.
        """
        obs = np.asarray(obs, np.float32)
        if obs.ndim != 2 or obs.shape[1] != self.obs_dim:
            raise ValueError(f"obs must have shape (N, {self.obs_dim}), got {obs.shape}")
        with torch.no_grad():
            return self.actor(self._norm_obs(obs)).cpu().numpy().astype(np.float32)

    def make_policy(self, seed: int = 0) -> DeterministicActorPolicy:
        """A CPU copy of the current actor (plus normalizer), for single-process scripts; the cluster's
        workers use :meth:`worker_policy` instead. Load :meth:`policy_weights` into it."""
        return DeterministicActorPolicy(self.actor, self.obs_norm, seed=seed)

    @classmethod
    def worker_policy(cls, obs_dim: int, act_dim: int, action_low: np.ndarray, action_high: np.ndarray,
                      config: DDPGConfig, residual: bool = False, seed: int = 0) -> DeterministicActorPolicy:
        """A rollout worker's actor copy, built from ``config`` alone (no critic, targets, optimizers or
        replay); its values come with the first ``load_weights(algo.policy_weights())``, which is strict.
        ``residual``: with the residual head of a transferred learner. ``seed`` seeds the initialisation
        (in a forked torch RNG) and the policy's generator (DDPG's actor draws no noise itself)."""
        low, high = np.asarray(action_low, np.float32), np.asarray(action_high, np.float32)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            actor = build_deterministic_actor(obs_dim, low, high, config.actor_net)
        if residual:
            actor.net = residualize(actor.net)
        return DeterministicActorPolicy(actor, obs_normalizer(obs_dim, config), seed=seed)

    @staticmethod
    def check_exploration(config: DDPGConfig, exploration: Any) -> None:
        """``algo.exploration_buffer: 'separate'`` needs an exploration whose policy-controlled steps
        fill B^d: refused (``ValueError`` naming the field) with ``exploration.kind`` gaussian or ou."""
        kind = exploration.kind
        if config.exploration_buffer == "separate" and kind in ("gaussian", "ou"):
            raise ValueError(
                f"algo.exploration_buffer: 'separate' with exploration.kind: {kind!r} would never train the "
                f"actor: {kind} noise flags every action exploratory, so the policy buffer B^d stays empty; "
                "use exploration_buffer: shared, or kind: polyrl (whose policy-controlled steps fill B^d)"
            )

    # ------------------------------------------------------------------ learning
    @property
    def buffer_size(self) -> int:
        """Transitions stored in all replay buffers."""
        return len(self.replay) + (0 if self.replay_explore is None else len(self.replay_explore))

    def add(self, batch: TransitionBatch | Mapping[str, np.ndarray]) -> int:
        """Store a batch (routing exploratory transitions to B^e if configured); returns its size."""
        if isinstance(batch, TransitionBatch):
            data = batch.flatten()
        else:
            data = {k: np.asarray(v) for k, v in batch.items()}
        n = int(data["obs"].shape[0])
        if data["obs"].shape[1:] != (self.obs_dim,) or data["actions"].shape[1:] != (self.act_dim,):
            raise ValueError(
                f"batch obs/actions have shapes {data['obs'].shape}/{data['actions'].shape}, expected "
                f"(B, {self.obs_dim})/(B, {self.act_dim})"
            )
        if n == 0:
            return 0
        expl = np.asarray(data.get("exploratory", np.zeros(n, bool)), bool).reshape(n)
        if self.replay_explore is None:
            self.replay.add(data)
        else:
            keys = ("obs", "actions", "rewards", "next_obs", "terminated", "truncated")
            for mask, buf in ((~expl, self.replay), (expl, self.replay_explore)):
                if mask.any():
                    part = {k: np.asarray(data[k])[mask] for k in keys}
                    part["exploratory"] = expl[mask]
                    buf.add(part)
        if self.obs_norm is not None:
            self.obs_norm.update(data["obs"])
        self.env_steps += n
        return n

    def update(self, batch: TransitionBatch | Mapping[str, np.ndarray] | None = None,
               defer: bool = False) -> dict[str, float]:
        """Add ``batch`` to the replay buffer(s), then take ``utd_ratio * len(batch)`` gradient steps.

        No step is taken until the buffers hold ``learning_starts`` transitions; transitions added before
        that earn no steps (as in SB3). Fractional step counts carry over to the next call. ``defer`` is
        accepted for the :class:`~algos.base.Algorithm` protocol and ignored: nothing here can wait.

        Returns metrics: ``critic_loss``, ``actor_loss``, ``mean_q`` (averages over this call's steps; NaN
        when no step was taken), ``grad_steps`` (this call), ``buffer_size``, ``exploration_buffer_size``.
        """
        cfg = self.config
        n_new = self.add(batch) if batch is not None else 0
        if self.buffer_size >= max(cfg.learning_starts, 1):
            self._credit += n_new * cfg.utd_ratio
        steps = int(math.floor(self._credit + 1e-9))
        self._credit -= steps
        critic_losses, actor_losses, qs = [], [], []
        for _ in range(steps):
            cl, al, q = self._gradient_step()
            critic_losses.append(cl)
            qs.append(q)
            if al is not None:
                actor_losses.append(al)
        nan = float("nan")
        return {
            "critic_loss": float(np.mean(critic_losses)) if critic_losses else nan,
            "actor_loss": float(np.mean(actor_losses)) if actor_losses else nan,
            "mean_q": float(np.mean(qs)) if qs else nan,
            "grad_steps": float(steps),
            "buffer_size": float(len(self.replay)),
            "exploration_buffer_size": float(0 if self.replay_explore is None else len(self.replay_explore)),
        }

    def _sample(self) -> tuple[dict[str, torch.Tensor], int]:
        """Minibatch (tensors, normalized obs) and the number of leading rows that come from B^d."""
        bs = self.config.batch_size
        if self.replay_explore is None or len(self.replay_explore) == 0:
            data = self.replay.sample(bs, _MINIBATCH_KEYS)  # one gather per field, no further copy
            n_d = bs
        elif len(self.replay) == 0:
            data = self.replay_explore.sample(bs, _MINIBATCH_KEYS)
            n_d = 0
        else:
            n_e = min(bs - 1, max(0, int(round(bs * self.config.exploration_batch_fraction))))
            n_d = bs - n_e
            parts = [self.replay.sample(n_d, _MINIBATCH_KEYS)]
            if n_e:
                parts.append(self.replay_explore.sample(n_e, _MINIBATCH_KEYS))
            data = parts[0] if len(parts) == 1 else {
                k: np.concatenate([p[k] for p in parts]) for k in _MINIBATCH_KEYS
            }
        out = {
            "obs": self._norm_obs(data["obs"]),
            "next_obs": self._norm_obs(data["next_obs"]),
            "actions": torch.as_tensor(data["actions"], dtype=torch.float32, device=self.device),
            "rewards": torch.as_tensor(data["rewards"], dtype=torch.float32, device=self.device),
            "terminated": torch.as_tensor(data["terminated"], dtype=torch.float32, device=self.device),
        }
        return out, n_d

    def _clip(self, params: list[nn.Parameter]) -> None:
        if self.config.max_grad_norm > 0:
            nn.utils.clip_grad_norm_(params, self.config.max_grad_norm)

    @staticmethod
    def _clear_grads(params: list[nn.Parameter]) -> None:
        # What optimizer.zero_grad(set_to_none=True) does, minus its profiler scope and per-group loops.
        # None rather than zeros: the backward pass then stores its gradient tensors as they are instead of
        # adding them into zeroed buffers.
        for p in params:
            p.grad = None

    def _precision(self) -> contextlib.AbstractContextManager:
        """The context of the loss computations: nothing for float32, ``torch.autocast`` otherwise (the
        backward pass then runs in the dtypes its forward pass chose)."""
        if self._amp_dtype is None:
            return contextlib.nullcontext()
        return torch.autocast(self.device.type, dtype=self._amp_dtype)

    def _gradient_step(self) -> tuple[float, float | None, float]:
        cfg = self.config
        mb, n_d = self._sample()
        with self._precision():
            critic_loss, q = compute_loss_critic(
                self.critic, self.critic_target, self.actor_target,
                mb["obs"], mb["actions"], mb["rewards"], mb["next_obs"], mb["terminated"], cfg.gamma,
            )
        self._clear_grads(self._critic_params)
        critic_loss.backward()  # the targets and the minibatch need no gradient: only the critic's
        self._clip(self._critic_params)
        self.critic_optim.step()
        self.grad_steps += 1

        actor_loss_value = None
        if self.grad_steps % cfg.policy_delay == 0:
            if n_d > 0:
                obs = mb["obs"] if n_d == mb["obs"].shape[0] else mb["obs"][:n_d]
                with self._precision():
                    actor_loss = compute_loss_actor(self.actor, self.critic, obs)
                self._clear_grads(self._actor_params)
                # Only the actor's gradients: autograd then skips the critic's weight gradients (a third
                # of the critic's backward pass) and leaves the critic's .grad untouched.
                actor_loss.backward(inputs=self._actor_params)
                self._clip(self._actor_params)
                self.actor_optim.step()
                self.actor_steps += 1
                actor_loss_value = actor_loss.item()
            # both target networks in one multi-tensor blend (frozen parameters are not in the lists)
            polyak_update(self._polyak_targets, self._polyak_sources, cfg.tau)
        return critic_loss.item(), actor_loss_value, q.float().mean().item()

    # ------------------------------------------------------------------ state
    def state_dict(self, include_replay: bool = True) -> dict[str, Any]:
        """Networks, targets, optimizers, normalizer, counters and (by default) the replay data.

        ``frozen`` lists frozen parameter names and ``residual`` which networks carry a residual head, so
        :meth:`load_state_dict` can rebuild the same structure before loading tensors.
        """
        return {
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "actor_target": self.actor_target.state_dict(),
            "critic_target": self.critic_target.state_dict(),
            "actor_optim": self.actor_optim.state_dict(),
            "critic_optim": self.critic_optim.state_dict(),
            "obs_norm": None if self.obs_norm is None else self.obs_norm.state_dict(),
            "replay": self.replay.state_dict(include_data=include_replay),
            "replay_explore": None if self.replay_explore is None else self.replay_explore.state_dict(
                include_data=include_replay
            ),
            "counters": {
                "env_steps": self.env_steps,
                "grad_steps": self.grad_steps,
                "actor_steps": self.actor_steps,
                "credit": self._credit,
            },
            "frozen": list(self.frozen),
            "residual": {
                "actor": is_residual_state(self.actor.state_dict()),
                "critic": is_residual_state(self.critic.state_dict()),
            },
            "sizes": {"obs_dim": self.obs_dim, "act_dim": self.act_dim},
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore exactly what :meth:`state_dict` saved (same config and sizes)."""
        sizes = state.get("sizes", {})
        check_io_sizes(
            "DDPG.load_state_dict", int(sizes.get("obs_dim", self.obs_dim)), self.obs_dim,
            int(sizes.get("act_dim", self.act_dim)), self.act_dim,
        )
        residual = state.get("residual", {})
        if residual.get("actor"):
            self.actor.net = residualize(self.actor.net)
        if residual.get("critic"):
            self.critic.net = residualize(self.critic.net)
        self.actor.load_state_dict(to_tensor_state(state["actor"]))
        self.critic.load_state_dict(to_tensor_state(state["critic"]))
        self._set_frozen(state.get("frozen", ()))
        self._build_optimizer()
        self.actor_target.load_state_dict(to_tensor_state(state["actor_target"]))
        self.critic_target.load_state_dict(to_tensor_state(state["critic_target"]))
        self.actor_optim.load_state_dict(state["actor_optim"])
        self.critic_optim.load_state_dict(state["critic_optim"])
        self._load_obs_norm(state)
        self.replay.load_state_dict(state["replay"])
        if self.replay_explore is not None and state.get("replay_explore") is not None:
            self.replay_explore.load_state_dict(state["replay_explore"])
        c = state["counters"]
        self.env_steps, self.grad_steps = int(c["env_steps"]), int(c["grad_steps"])
        self.actor_steps, self._credit = int(c["actor_steps"]), float(c["credit"])

    # ------------------------------------------------------------------ transfer
    def _load_pretrained_state(self, src: Mapping[str, Any], residual: bool, load_critic: bool) -> None:
        """Copy the actor (and the critic, when ``load_critic``) after checking the sizes of each, and the
        observation statistics; a network from a residual source gets its head first, and ``residual``
        wraps each loaded network as ``head([trunk(x), x])``. Replay buffers, optimizers' moments and
        counters are not transferred (a new task); the targets are copied from the result."""
        actor_state = src["actor"]
        pre_obs, pre_act = self._policy_io_sizes(actor_state)
        check_io_sizes("DDPG.load_pretrained (actor)", pre_obs, self.obs_dim, pre_act, self.act_dim)
        loaded = [(self.actor, actor_state)]
        if load_critic:
            critic_state = src["critic"]
            c_obs, c_act = _critic_io_sizes(critic_state, self.critic.action_layer, self.act_dim)
            check_io_sizes("DDPG.load_pretrained (critic)", c_obs, self.obs_dim, c_act, self.act_dim)
            loaded.append((self.critic, critic_state))
        for module, state in loaded:
            pre_res = is_residual_state(state)
            if pre_res:
                module.net = residualize(module.net)
            module.load_state_dict(to_tensor_state(state))
            if residual and not pre_res:
                module.net = residualize(module.net)
        self._load_obs_norm(src)

    @classmethod
    def state_io_sizes(cls, algo_state: Mapping[str, Any]) -> tuple[int, int]:
        """``(obs_dim, act_dim)`` of a saved :meth:`state_dict`: its ``sizes`` entry, or (older states)
        the actor's input width and action box length."""
        sizes = algo_state.get("sizes")
        if isinstance(sizes, dict) and "obs_dim" in sizes and "act_dim" in sizes:
            return int(sizes["obs_dim"]), int(sizes["act_dim"])
        return super().state_io_sizes(algo_state)


def _critic_io_sizes(critic_state: Mapping[str, Any], action_layer: int, act_dim: int) -> tuple[int, int]:
    """``(obs_dim, act_dim)`` of a saved critic wired with the action at hidden layer ``action_layer``.

    With the action at the input (layer 0) the first Linear's width is obs + act and cannot be split: the
    action part is taken to be ``act_dim`` (the actor's check has compared the action sizes already). With a
    later layer, the observation size is the observation branch's input and the action size what that layer
    takes beyond the branch's features."""
    joined = input_size(critic_state, "net.trunk.0.")
    if action_layer == 0:
        return joined - act_dim, act_dim
    branch = [k for k in critic_state if k.startswith("obs_net.") and k.endswith(".weight")]
    last = max(branch, key=lambda k: int(k.split(".")[1]))
    features = int(critic_state[last].shape[0])
    return input_size(critic_state, "obs_net.0."), joined - features
