"""Trust Region Policy Optimization (Schulman, Levine, Moritz, Jordan, Abbeel 2015,
arXiv:1502.05477) with GAE (Schulman et al. 2016, arXiv:1506.02438).

Long file: the learner, its update steps, transfer and checkpoint state stay in one file that reads
top to bottom (split, reading TRPO would mean opening three files).

One :meth:`TRPO.update` on a (T, N) batch collected with the current weights:

1. Normalize ``obs`` / ``next_obs`` with the observation statistics *as they were at collection
   time* (the workers received exactly these with the weights; they are updated only at the end
   of this update, step 7), so the recomputed old log-probabilities are those of the behaviour
   policy: synchronous TRPO is exactly on-policy.
2. Values V(s_t), V(s_{t+1}) -> GAE advantages and returns (:func:`algos.maths.gae`):
   bootstrap from V(next_obs) at truncation, 0 at termination. Advantages are standardized.
3. Surrogate ``L(theta) = mean(pi_theta(a|s) / pi_old(a|s) * A)`` and its gradient g, where
   ``a`` is the Gaussian's unclipped sample (``raw_actions``) when the batch carries it.
4. ``x ~= F^-1 g`` by conjugate gradient with the Fisher-vector product of the mean-KL Hessian
   plus damping, in its Gauss-Newton form, on at most ``fisher_max_samples`` evenly strided samples.
5. Full step ``sqrt(2 delta / x^T F x) * x`` (the largest step whose quadratic KL model equals
   ``max_kl``), then backtracking line search accepting the first fraction whose exact mean KL is
   <= ``max_kl`` *and* whose surrogate improves; otherwise the policy is left unchanged.
6. Value network fitted by minibatch Adam on the returns (standardized by a running return
   normalizer when ``normalize_values``), for ``value_epochs`` passes, or with ``value_holdout``
   until the loss on a held-out part of the batch stops falling (the best epoch's weights kept).
7. Observation statistics updated with this batch's raw observations (for the next broadcast).

Deferred value fit (``update(batch, defer=True)``): step 6 is stored instead of run, and
:meth:`TRPO.finish_update` runs it later. The policy weights for the next collection do not depend
on it (step 6 changes only ``vf``, whose next use is step 2 of the *next* update), so a distributed
learner can hand out the new weights first and fit the value net while the workers collect. Every
method that reads ``vf`` or the generators (:meth:`update`, :meth:`state_dict`, ...) finishes a
pending fit first, so the result is bitwise the same as the sequential order.

Shapes: obs (T, N, D) -> flattened (B = T*N, D); actions (B, A); all per-sample scalars (B,).

Only parameters with ``requires_grad`` (see :mod:`algos.transfer`) enter the flat parameter
vector of steps 3-5 and the value optimizer, so frozen layers stay bitwise unchanged.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np
import torch
from torch import nn

from algos import transfer
from algos.actor_critic import GaussianActorCritic
from algos.config import TRPOConfig
from algos.maths import (
    backtracking_line_search,
    conjugate_gradient,
    explained_variance,
    flat_grad,
    flat_params,
    gauss_newton_product,
    set_flat_params,
)
from algos.networks import GaussianPolicy, gaussian_kl, gaussian_log_prob
from algos.optim import make_adam
from algos.storage import TransitionBatch


class OldPolicy(NamedTuple):
    """pi_old on the batch, fixed for steps 3-5: means (B, A), log-stds (B, A), log-probs (B,)."""

    mean: torch.Tensor
    log_std: torch.Tensor
    logp: torch.Tensor


def surrogate(pi: GaussianPolicy, obs: torch.Tensor, acts: torch.Tensor, adv: torch.Tensor,
              old: OldPolicy) -> torch.Tensor:
    """Step 3: ``mean(pi(a|s) / pi_old(a|s) * A)`` (scalar) for obs (B, D), acts (B, A), adv (B,)."""
    mean, log_std = pi(obs)
    ratio = torch.exp(gaussian_log_prob(mean, log_std, acts) - old.logp)
    return (ratio * adv).mean()


def mean_kl(pi: GaussianPolicy, obs: torch.Tensor, old: OldPolicy) -> torch.Tensor:
    """Mean over the batch of KL(pi_old(.|s) || pi(.|s)) (scalar), the trust region's measure."""
    mean, log_std = pi(obs)
    return gaussian_kl(old.mean, old.log_std, mean, log_std).mean()


def fisher_stride(batch_size: int, max_samples: int) -> int:
    """Stride k of the Fisher subsample ``obs[::k]``: the smallest with at most ``max_samples`` rows
    (1 when ``max_samples`` is 0 or the batch is no larger)."""
    return max(1, math.ceil(batch_size / max_samples)) if max_samples else 1


class TRPO(GaussianActorCritic):
    """TRPO learner: Gaussian policy ``pi``, value function ``vf``, normalizers, value optimizer.

    Implements :class:`algos.base.Algorithm` on :class:`~algos.actor_critic.GaussianActorCritic` (networks,
    normalizers, GAE, worker policy, transfer, state), whose arguments it takes; ``config`` is a
    :class:`~algos.config.TRPOConfig`.
    """

    config_class = TRPOConfig

    def __init__(self, obs_dim: int, act_dim: int, action_low: np.ndarray, action_high: np.ndarray,
                 config: TRPOConfig | None = None, device: str | torch.device = "cpu", seed: int = 0) -> None:
        #: (normalized obs, returns) of an update whose value fit (step 6) was deferred.
        self._pending_value_fit: tuple[torch.Tensor, torch.Tensor] | None = None
        super().__init__(obs_dim, act_dim, action_low, action_high, config, device, seed)

    def _build_optimizer(self) -> None:
        params = transfer.trainable_parameters(self.vf)
        self.vf_opt = make_adam(params, lr=self.config.value_lr) if params else None

    # ------------------------------------------------------------------------------------------
    # update
    # ------------------------------------------------------------------------------------------

    def update(self, batch: TransitionBatch, defer: bool = False) -> dict[str, float]:
        """One TRPO iteration on ``batch`` (collected with the current weights). Returns metrics:

        kl, entropy, surrogate_gain, linesearch_steps, step_accepted, value_loss,
        explained_variance, policy_std, expected_improvement, grad_norm, advantage_mean,
        return_mean.

        ``kl`` is the exact mean KL(pi_old || pi_new) of the accepted step (0 when rejected);
        ``surrogate_gain`` its surrogate improvement; ``expected_improvement`` the linear model's
        g . step of the full step; ``value_loss`` the last epoch's MSE (in standardized return
        units when ``normalize_values``); ``explained_variance`` of the *pre-update* values
        against the GAE returns (Spinning Up / baselines convention).

        With ``defer`` the value fit (step 6) is left for :meth:`finish_update`, which returns
        ``value_loss``; the policy, the normalizers' use and the counters are final already.
        """
        self.finish_update()
        self._check_batch(batch)
        b = batch.num_steps * batch.num_envs

        # -- 1. observations, normalized with the collection-time statistics ----------------------
        obs_raw, obs, next_obs, acts = self._batch_tensors(batch)

        # -- 2. advantages ------------------------------------------------------------------------
        values, adv, returns = self._advantages(batch, obs, next_obs)
        adv_used = adv
        if self.config.normalize_advantages and b > 1:
            adv_used = (adv - adv.mean()) / (adv.std() + 1e-8)

        # -- 3.-5. policy step --------------------------------------------------------------------
        metrics = self._policy_step(obs, acts, adv_used)

        metrics["explained_variance"] = explained_variance(values, returns)
        metrics["advantage_mean"] = float(adv.mean())
        metrics["return_mean"] = float(returns.mean())

        # -- 7. observation statistics for the next collection ------------------------------------
        # (the value fit below uses ``obs`` normalized before this update, in either order)
        self._end_update(obs_raw)

        # -- 6. value fit (now, or at the next finish_update) -------------------------------------
        self._pending_value_fit = (obs, returns)
        if not defer:
            metrics.update(self.finish_update())
        return metrics

    def finish_update(self) -> dict[str, float]:
        """Run a deferred value fit (step 6): its metrics (``value_loss``, ...); ``{}`` if none pends."""
        if self._pending_value_fit is None:
            return {}
        obs, returns = self._pending_value_fit
        self._pending_value_fit = None
        return self._fit_value(obs, returns)

    def _policy_step(self, obs: torch.Tensor, acts: torch.Tensor, adv: torch.Tensor) -> dict[str, float]:
        """Steps 3-5 on the trainable policy parameters; the step's metrics (zeros when no step)."""
        params = transfer.trainable_parameters(self.pi)
        with torch.no_grad():
            old_mean, old_log_std = self.pi(obs)
            # Trap: log_std is an expand() *view* of the parameter; without clone() the "old"
            # distribution would follow the in-place parameter updates of the line search.
            old_mean, old_log_std = old_mean.clone(), old_log_std.clone()
            old = OldPolicy(old_mean, old_log_std, gaussian_log_prob(old_mean, old_log_std, acts))
        out = {
            "kl": 0.0,
            "surrogate_gain": 0.0,
            "linesearch_steps": 0.0,
            "step_accepted": 0.0,
            "expected_improvement": 0.0,
            "grad_norm": 0.0,
        }
        if params:
            out.update(self._natural_gradient_step(params, obs, acts, adv, old))
        out["entropy"] = float(self.pi.entropy().detach())
        out["policy_std"] = float(torch.exp(self.pi.log_std.detach()).mean())
        return out

    def _natural_gradient_step(self, params: list[nn.Parameter], obs: torch.Tensor, acts: torch.Tensor,
                               adv: torch.Tensor, old: OldPolicy) -> dict[str, float]:
        """Steps 3-5: surrogate gradient g, ``x ~= F^-1 g``, the full step and its line search."""
        cfg = self.config
        # -- 3. surrogate gradient
        surr0 = surrogate(self.pi, obs, acts, adv, old)
        g = flat_grad(surr0, params)
        out = {"grad_norm": float(g.norm())}
        # -- 4. conjugate gradient on the Fisher-vector product (every k-th sample)
        fvp = self._fisher_product(params, obs, old)
        x = conjugate_gradient(fvp, g, cfg.cg_iters, cfg.cg_residual_tol)
        xhx = float(torch.dot(x, fvp(x)))
        if not (math.isfinite(xhx) and xhx > 0 and float(g.norm()) > 0):
            return out
        # -- 5. full step, line search
        full_step = math.sqrt(2.0 * cfg.max_kl / xhx) * x
        out["expected_improvement"] = float(torch.dot(g, full_step))
        out.update(self._line_search(params, obs, acts, adv, old, full_step, float(surr0.detach())))
        return out

    def _fisher_product(self, params: list[nn.Parameter], obs: torch.Tensor, old: OldPolicy,
                        ) -> Callable[[torch.Tensor], torch.Tensor]:
        """Step 4's ``v -> (F + damping I) v``, F the Hessian of the mean KL at the old parameters,
        on at most ``fisher_max_samples`` samples, every ``ceil(B / fisher_max_samples)``-th (OpenAI
        baselines' trpo_mpi uses every 5th).

        In the Gauss-Newton form (:func:`algos.maths.gauss_newton_product`): the KL of a diagonal
        Gaussian has curvature 1/var_old in the mean and 2 in the log-std (per sample; the batch
        mean divides by n), and zero gradient at the old parameters, so this is the exact Hessian
        that the double backward through ``grad KL`` gives, at about half the cost."""
        k = fisher_stride(obs.shape[0], self.config.fisher_max_samples)
        obs_f, old_log_std = (obs, old.log_std) if k == 1 else (obs[::k], old.log_std[::k])
        n = obs_f.shape[0]
        mean, log_std = self.pi(obs_f)
        curvatures = (torch.exp(-2.0 * old_log_std) / n, torch.full_like(old_log_std, 2.0 / n))
        return gauss_newton_product((mean, log_std), curvatures, params, self.config.damping)

    def _line_search(self, params: list[nn.Parameter], obs: torch.Tensor, acts: torch.Tensor,
                     adv: torch.Tensor, old: OldPolicy, full_step: torch.Tensor, surr0: float,
                     ) -> dict[str, float]:
        """Step 5: backtrack from ``full_step``; leaves the policy at the accepted (or old) parameters."""
        cfg = self.config

        def evaluate(theta: torch.Tensor) -> tuple[float, float]:
            set_flat_params(params, theta)
            with torch.no_grad():
                return float(surrogate(self.pi, obs, acts, adv, old)), float(mean_kl(self.pi, obs, old))

        theta, steps, ok, surr, kl = backtracking_line_search(
            evaluate,
            flat_params(params),
            full_step,
            surr0,
            cfg.max_kl,
            cfg.line_search_backtrack,
            cfg.line_search_steps,
        )
        set_flat_params(params, theta)
        return {"kl": kl, "surrogate_gain": surr - surr0, "linesearch_steps": float(steps),
                "step_accepted": float(ok)}

    def _fit_value(self, obs: torch.Tensor, returns: torch.Tensor) -> dict[str, float]:
        """Step 6: minibatch Adam on (standardized) returns. ``value_loss``: the last epoch's mean
        minibatch loss; with ``value_holdout`` also ``value_holdout_loss`` (the held-out MSE of the
        weights kept) and ``value_epochs`` (epochs run before the held-out loss stopped falling)."""
        cfg = self.config
        if self.vf_opt is None:
            return {"value_loss": float("nan")}
        if self.ret_norm is not None:
            self.ret_norm.update(returns.cpu().numpy())
            targets = (returns - float(self.ret_norm.mean)) / float(self.ret_norm.std)
        else:
            targets = returns
        b = obs.shape[0]
        held = int(cfg.value_holdout * b)
        if held:
            split = torch.as_tensor(self.rng.permutation(b), device=self.device)
            held_idx, train_idx = split[:held], split[held:]
        else:
            held_idx, train_idx = None, None
        n = b - held
        mb = min(cfg.value_minibatch_size, n)
        params = transfer.trainable_parameters(self.vf)
        losses: list[float] = []
        best, best_state, epochs = math.inf, None, 0
        for _ in range(cfg.value_epochs):
            perm = torch.as_tensor(self.rng.permutation(n), device=self.device)
            if train_idx is not None:
                perm = train_idx[perm]
            for start in range(0, n, mb):
                idx = perm[start : start + mb]
                loss = (self.vf(obs[idx]) - targets[idx]).pow(2).mean()
                self.vf_opt.zero_grad(set_to_none=True)
                loss.backward()
                if cfg.value_max_grad_norm > 0:
                    nn.utils.clip_grad_norm_(params, cfg.value_max_grad_norm)
                self.vf_opt.step()
                losses.append(float(loss.detach()))
            epochs += 1
            if held_idx is None:
                continue
            with torch.no_grad():
                held_loss = float((self.vf(obs[held_idx]) - targets[held_idx]).pow(2).mean())
            if not held_loss < best:  # early stop: back to the weights of the best epoch
                if best_state is not None:
                    self.vf.load_state_dict(best_state)
                break
            best = held_loss
            best_state = {k: v.detach().clone() for k, v in self.vf.state_dict().items()}
        out = {"value_loss": float(np.mean(losses[-max(1, math.ceil(n / mb)) :]))}  # last epoch's mean loss
        if held_idx is not None:
            out.update(value_holdout_loss=best if best_state is not None else held_loss,
                       value_epochs=float(epochs))
        return out

    # ------------------------------------------------------------------------------------------
    # state (the rest is GaussianActorCritic's)
    # ------------------------------------------------------------------------------------------

    def _extra_state(self) -> dict[str, Any]:
        return {"vf_opt": copy.deepcopy(self.vf_opt.state_dict()) if self.vf_opt is not None else None}

    def _load_extra_state(self, state) -> None:
        self._pending_value_fit = None
        if self.vf_opt is not None and state.get("vf_opt") is not None:
            self.vf_opt.load_state_dict(state["vf_opt"])
