"""Proximal Policy Optimization (Schulman, Wolski, Dhariwal, Radford, Klimov 2017, arXiv:1707.06347) with the
clipped surrogate and GAE (Schulman et al. 2016, arXiv:1506.02438): the algorithm legged_gym and Isaac Lab
train through (rsl_rl), RLlib's and Stable-Baselines3's first choice.

One :meth:`PPO.update` on a (T, N) batch collected with the current weights:

1. Normalize ``obs`` / ``next_obs`` with the observation statistics as they were at collection time (as
   TRPO does: the recomputed old log-probabilities are the behaviour policy's); keep pi_old's means,
   log-stds and log-probabilities, and V_old (the value net's output).
2. Values -> GAE advantages and returns (bootstrap at truncation, 0 at termination). The value targets are
   the returns, standardized by the running return statistics (updated with this batch first) when
   ``normalize_values``. Advantages are standardized over the batch here with ``normalize_advantages:
   batch``.
3. ``n_epochs`` passes over the batch, shuffled by the learner's generator and cut into ``minibatch_size``
   slices; per minibatch, with ``r = pi(a|s) / pi_old(a|s)``::

       L = -mean(min(r A, clip(r, 1 - eps, 1 + eps) A))          A standardized per minibatch by default
           + vf_coef * mean((V - R)^2)                            or the larger of it and the clipped loss
           - ent_coef * entropy(pi)

   one Adam step on all trainable parameters (policy and value), the gradient's global norm clipped to
   ``max_grad_norm``. Before the step: SB3's early stop (approximate KL ``mean((r - 1) - log r)`` above
   1.5 x ``target_kl`` ends the update) and, with ``lr_schedule: adaptive``, rsl_rl's learning rate from
   the exact mean KL(pi_old || pi) of the minibatch.
4. Observation statistics updated with this batch's raw observations (for the next broadcast).

Nothing is deferred: ``update(batch, defer=True)`` does all of it (the value net is trained in the same
steps as the policy), and :meth:`finish_update` returns ``{}``.

Shapes: obs (T, N, D) -> flattened (B = T*N, D); actions (B, A); all per-sample scalars (B,).
Only parameters with ``requires_grad`` (see :mod:`algos.transfer`) are optimized, so frozen layers stay
bitwise unchanged.
"""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np
import torch
from torch import nn

from algos import transfer
from algos.actor_critic import GaussianActorCritic
from algos.config import PPOConfig
from algos.maths import explained_variance
from algos.networks import gaussian_kl, gaussian_log_prob
from algos.optim import make_adam
from algos.storage import TransitionBatch

#: rsl_rl's bounds and factor of the adaptive learning rate.
ADAPTIVE_LR_MIN, ADAPTIVE_LR_MAX, ADAPTIVE_LR_FACTOR = 1e-5, 1e-2, 1.5
_ENTROPY_CONST = 0.5 * math.log(2.0 * math.pi * math.e)


def clipped_surrogate_loss(logp: torch.Tensor, old_logp: torch.Tensor, adv: torch.Tensor,
                           clip_range: float) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Step 3's policy loss ``-mean(min(r A, clip(r, 1 - eps, 1 + eps) A))`` for (B,) inputs; also the
    approximate KL ``mean((r - 1) - log r)`` (Schulman's low-variance estimator, SB3's) and the fraction of
    samples whose ratio was clipped, both detached."""
    log_ratio = logp - old_logp
    ratio = torch.exp(log_ratio)
    loss = -torch.min(adv * ratio, adv * torch.clamp(ratio, 1.0 - clip_range, 1.0 + clip_range)).mean()
    with torch.no_grad():
        approx_kl = ((ratio - 1.0) - log_ratio).mean()
        clipped = ((ratio - 1.0).abs() > clip_range).float().mean()
    return loss, approx_kl, clipped


def value_loss(values: torch.Tensor, old_values: torch.Tensor, targets: torch.Tensor,
               clip_range_vf: float) -> torch.Tensor:
    """``mean((V - R)^2)``, or with ``clip_range_vf`` > 0 the mean of the larger of it and
    ``(V_old + clip(V - V_old, -c, c) - R)^2`` per sample (baselines' PPO2, CleanRL, rsl_rl)."""
    loss = (values - targets).pow(2)
    if clip_range_vf > 0:
        clipped = old_values + torch.clamp(values - old_values, -clip_range_vf, clip_range_vf)
        loss = torch.max(loss, (clipped - targets).pow(2))
    return loss.mean()


def standardize(x: torch.Tensor) -> torch.Tensor:
    """``(x - mean) / (std + 1e-8)`` (unbiased std, as SB3 and rsl_rl); a single sample is left as is."""
    return (x - x.mean()) / (x.std() + 1e-8) if x.numel() > 1 else x


class PPO(GaussianActorCritic):
    """PPO learner on :class:`~algos.actor_critic.GaussianActorCritic` (networks, normalizers, GAE, worker
    policy, transfer, state), whose arguments it takes; ``config`` is a :class:`~algos.config.PPOConfig`.
    One Adam optimizer over the trainable parameters of both networks."""

    config_class = PPOConfig

    def __init__(self, obs_dim: int, act_dim: int, action_low: np.ndarray, action_high: np.ndarray,
                 config: PPOConfig | None = None, device: str | torch.device = "cpu", seed: int = 0) -> None:
        cfg = config if config is not None else PPOConfig()
        #: the learning rate of the next step (moved by the linear and adaptive schedules)
        self.lr = float(cfg.learning_rate) if isinstance(cfg, PPOConfig) else 0.0
        super().__init__(obs_dim, act_dim, action_low, action_high, config, device, seed)

    def _build_optimizer(self) -> None:
        self.params = transfer.trainable_parameters(self.modules)
        self.opt = make_adam(self.params, lr=self.lr, eps=self.config.adam_eps) if self.params else None

    def _set_lr(self, lr: float) -> None:
        self.lr = float(lr)
        if self.opt is not None:
            for group in self.opt.param_groups:
                group["lr"] = self.lr

    def update(self, batch: TransitionBatch, defer: bool = False) -> dict[str, float]:
        """One PPO update on ``batch`` (collected with the current weights); ``defer`` changes nothing.
        Returns metrics: policy_loss, value_loss, entropy, approx_kl, clip_fraction (means over the
        minibatch steps taken), epochs (run before an early stop), learning_rate (of the last step),
        explained_variance (of the pre-update values), policy_std, advantage_mean, return_mean."""
        cfg = self.config
        self._check_batch(batch)
        # -- 1. observations with the collection-time statistics, pi_old and V_old -----------------
        obs_raw, obs, next_obs, acts = self._batch_tensors(batch)
        b = obs.shape[0]
        with torch.no_grad():
            old_mean, old_log_std = self.pi(obs)
            # Trap (as in TRPO): log_std is an expand() view of the parameter that the steps change in place
            old_mean, old_log_std = old_mean.clone(), old_log_std.clone()
            old_logp = gaussian_log_prob(old_mean, old_log_std, acts)
            old_values = self.vf(obs).clone()
        # -- 2. advantages and value targets ------------------------------------------------------
        values, adv, returns = self._advantages(batch, obs, next_obs)
        targets = returns
        if self.ret_norm is not None:
            self.ret_norm.update(returns.cpu().numpy())
            targets = (returns - float(self.ret_norm.mean)) / float(self.ret_norm.std)
        adv_used = standardize(adv) if cfg.normalize_advantages == "batch" else adv
        if cfg.lr_schedule == "linear":
            self._set_lr(cfg.learning_rate * max(0.0, 1.0 - self.total_steps / cfg.lr_decay_steps))
        # -- 3. epochs of minibatch steps ---------------------------------------------------------
        sums = dict.fromkeys(("policy_loss", "value_loss", "entropy", "approx_kl", "clip_fraction"), 0.0)
        steps, epochs, stop = 0, 0, False
        mb = min(cfg.minibatch_size, b)
        for _ in range(cfg.n_epochs):
            perm = torch.as_tensor(self.rng.permutation(b), device=self.device)
            for start in range(0, b, mb):
                idx = perm[start : start + mb]
                out = self._minibatch_step(obs[idx], acts[idx], adv_used[idx], targets[idx], old_logp[idx],
                                           old_mean[idx], old_log_std[idx], old_values[idx])
                if out is None:
                    stop = True
                    break
                steps += 1
                for k, v in out.items():
                    sums[k] += v
            epochs += 1
            if stop:
                break
        # -- 4. observation statistics for the next collection ------------------------------------
        self._end_update(obs_raw)
        metrics = {k: v / steps if steps else 0.0 for k, v in sums.items()}
        metrics.update(
            epochs=float(epochs), gradient_steps=float(steps), learning_rate=self.lr,
            explained_variance=explained_variance(values, returns),
            policy_std=float(torch.exp(self.pi.log_std.detach()).mean()),
            advantage_mean=float(adv.mean()), return_mean=float(returns.mean()),
        )
        return metrics

    def _minibatch_step(self, obs: torch.Tensor, acts: torch.Tensor, adv: torch.Tensor, targets: torch.Tensor,
                        old_logp: torch.Tensor, old_mean: torch.Tensor, old_log_std: torch.Tensor,
                        old_values: torch.Tensor) -> dict[str, float] | None:
        """Step 3 on one minibatch; its metrics, or None when ``target_kl`` stopped the update before it."""
        cfg = self.config
        if cfg.normalize_advantages == "minibatch":
            adv = standardize(adv)
        mean, log_std = self.pi(obs)
        logp = gaussian_log_prob(mean, log_std, acts)
        policy_loss, approx_kl, clipped = clipped_surrogate_loss(logp, old_logp, adv, cfg.clip_range)
        v_loss = value_loss(self.vf(obs), old_values, targets, cfg.clip_range_vf)
        entropy = (log_std + _ENTROPY_CONST).sum(-1).mean()
        loss = policy_loss + cfg.vf_coef * v_loss - cfg.ent_coef * entropy
        if cfg.target_kl > 0 and float(approx_kl) > 1.5 * cfg.target_kl:
            return None
        if cfg.lr_schedule == "adaptive":
            with torch.no_grad():
                kl = float(gaussian_kl(old_mean, old_log_std, mean, log_std).mean())
            if kl > 2.0 * cfg.desired_kl:
                self._set_lr(max(ADAPTIVE_LR_MIN, self.lr / ADAPTIVE_LR_FACTOR))
            elif 0.0 < kl < 0.5 * cfg.desired_kl:
                self._set_lr(min(ADAPTIVE_LR_MAX, self.lr * ADAPTIVE_LR_FACTOR))
        if self.opt is not None:
            self.opt.zero_grad(set_to_none=True)
            loss.backward()
            if cfg.max_grad_norm > 0:
                nn.utils.clip_grad_norm_(self.params, cfg.max_grad_norm)
            self.opt.step()
        return {"policy_loss": float(policy_loss.detach()), "value_loss": float(v_loss.detach()),
                "entropy": float(entropy.detach()), "approx_kl": float(approx_kl),
                "clip_fraction": float(clipped)}

    # ------------------------------------------------------------------------------------------
    # state (the rest is GaussianActorCritic's)
    # ------------------------------------------------------------------------------------------

    def _extra_state(self) -> dict[str, Any]:
        return {"opt": copy.deepcopy(self.opt.state_dict()) if self.opt is not None else None, "lr": self.lr}

    def _load_extra_state(self, state) -> None:
        if self.opt is not None and state.get("opt") is not None:
            self.opt.load_state_dict(state["opt"])
        self._set_lr(float(state.get("lr", self.config.learning_rate)))
