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
import os
from collections.abc import Callable, Iterable, Mapping
from typing import Any, ClassVar, NamedTuple

import numpy as np
import torch
from torch import nn

from algos import seeding, transfer
from algos.config import TRPOConfig
from algos.maths import (
    backtracking_line_search,
    conjugate_gradient,
    explained_variance,
    flat_grad,
    flat_params,
    gae,
    gauss_newton_product,
    set_flat_params,
)
from algos.networks import (
    GaussianPolicy,
    build_gaussian_policy,
    build_value_function,
    gaussian_kl,
    gaussian_log_prob,
)
from algos.normalizer import RunningMeanStd
from algos.optim import make_adam
from algos.policy import GaussianActorPolicy, make_weights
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


class TRPO:
    """TRPO learner: Gaussian policy ``pi``, value function ``vf``, normalizers, value optimizer.

    Implements :class:`algos.base.Algorithm`.

    Args:
        obs_dim, act_dim: D, A.
        action_low, action_high: (A,) action box (executed actions are clipped into it by the
            worker policy; the Gaussian itself is unbounded).
        config: :class:`~algos.config.TRPOConfig`.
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

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        action_low: np.ndarray,
        action_high: np.ndarray,
        config: TRPOConfig | None = None,
        device: str | torch.device = "cpu",
        seed: int = 0,
    ) -> None:
        self.config = cfg = config if config is not None else TRPOConfig()
        if not isinstance(cfg, TRPOConfig):
            raise ValueError(f"config must be a TRPOConfig, got {type(cfg).__name__}")
        self.obs_dim, self.act_dim = int(obs_dim), int(act_dim)
        self.action_low = np.asarray(action_low, np.float32).reshape(-1)
        self.action_high = np.asarray(action_high, np.float32).reshape(-1)
        if self.action_low.shape != (self.act_dim,) or self.action_high.shape != (self.act_dim,):
            raise ValueError(
                f"action_low/high shapes {self.action_low.shape}/{self.action_high.shape}"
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
        #: (normalized obs, returns) of an update whose value fit (step 6) was deferred.
        self._pending_value_fit: tuple[torch.Tensor, torch.Tensor] | None = None
        self._build_optimizer()

    # ------------------------------------------------------------------------------------------
    # acting / weights / worker side
    # ------------------------------------------------------------------------------------------

    def _build_optimizer(self) -> None:
        params = transfer.trainable_parameters(self.vf)
        self.vf_opt = make_adam(params, lr=self.config.value_lr) if params else None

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
                      config: TRPOConfig, residual: bool = False, seed: int = 0) -> GaussianActorPolicy:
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

    @staticmethod
    def check_exploration(config: TRPOConfig, exploration: Any) -> None:
        """TRPO explores through its own Gaussian only: ``exploration.kind`` must be "none" and
        ``exploration.warmup_steps`` 0 (raises ``ValueError`` naming the field otherwise)."""
        kind, warmup = exploration.kind, exploration.warmup_steps
        if kind == "none" and not warmup:
            return
        field, value = ("exploration.kind", repr(kind)) if kind != "none" else (
            "exploration.warmup_steps", str(warmup))
        raise ValueError(
            f"{field}: {value} does not work with TRPO, which is on-policy and explores through its own "
            "Gaussian policy (actions from another process have no probability under it); use "
            "exploration: {kind: none, warmup_steps: 0}"
        )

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
        obs_raw = batch.obs.reshape(b, self.obs_dim)
        obs = self._norm_obs(obs_raw)
        next_obs = self._norm_obs(batch.next_obs.reshape(b, self.obs_dim))
        acts_np = batch.raw_actions if batch.raw_actions is not None else batch.actions
        acts = torch.as_tensor(acts_np.reshape(b, self.act_dim), device=self.device)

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
        if self.obs_norm is not None:
            self.obs_norm.update(obs_raw)
        self.iterations += 1
        self.total_steps += b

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

    def _check_batch(self, batch: TransitionBatch) -> None:
        """Refuse a batch of other sizes, or one whose actions did not come from the policy."""
        if not isinstance(batch, TransitionBatch):
            raise ValueError(f"batch must be a TransitionBatch, got {type(batch).__name__}")
        if batch.obs_dim != self.obs_dim or batch.act_dim != self.act_dim:
            raise ValueError(
                f"batch obs/action sizes ({batch.obs_dim}, {batch.act_dim})"
                f" != TRPO's ({self.obs_dim}, {self.act_dim})"
            )
        if batch.exploratory.any():
            # TRPO's surrogate is an on-policy importance ratio: an action chosen by an external
            # exploration process has no log-probability under pi_old.
            raise ValueError(
                f"batch.exploratory has {int(batch.exploratory.sum())} exploratory steps; TRPO is on-policy "
                "and explores through its Gaussian policy: use exploration kind 'none'"
            )
        if batch.raw_actions is not None:
            executed = np.clip(batch.raw_actions, self.action_low, self.action_high)
            off = np.abs(batch.actions - executed) > 1e-5 * (1.0 + np.abs(executed))
            if off.any():
                # e.g. a uniform warm-up (exploration.warmup_steps) replaced the policy's actions
                raise ValueError(
                    f"batch.actions differ from the clipped policy samples (raw_actions) at {int(off.sum())} "
                    "entries: the executed actions did not come from the policy, and TRPO is on-policy"
                )

    def _advantages(self, batch: TransitionBatch, obs: torch.Tensor, next_obs: torch.Tensor,
                    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Step 2: (pre-update values V(s), GAE advantages, returns), each (B,)."""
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
        """Start from another run's TRPO policy (and value function), freezing named layers.

        Args:
            source: a checkpoint file / run directory (read with ``torch.load(weights_only=True)``)
                or an already loaded state; the TRPO state (a dict with "pi" and "vf") is found
                anywhere inside it.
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
            self.obs_norm.load_state_dict(_norm_numpy(src["obs_norm"]))
        if load_critic and self.ret_norm is not None and src.get("ret_norm") is not None:
            self.ret_norm.load_state_dict(_norm_numpy(src["ret_norm"]))
        if residual:
            self._make_residual()
        self._frozen = sorted(set(self._frozen) | set(transfer.freeze(self.modules, list(freeze))))
        transfer.fix_normalizer(self.obs_norm, self._frozen, freeze_normalizer)
        self._build_optimizer()
        return list(self._frozen)

    def _load_pretrained_networks(self, src: Mapping[str, Any], load_critic: bool) -> None:
        """Copy ``pi`` (and ``vf``) after checking the sizes; a residual source makes ``pi`` residual."""
        pi_state = transfer.to_tensor_state(src["pi"])
        pre_obs, pre_act = self.state_io_sizes({"pi": pi_state})
        transfer.check_io_sizes("TRPO.load_pretrained", pre_obs, self.obs_dim, pre_act, self.act_dim)
        if transfer.is_residual_state(pi_state) and not self._residual:
            self._make_residual()
        try:
            self.pi.load_state_dict(pi_state)
            if load_critic:
                self.vf.load_state_dict(transfer.to_tensor_state(src["vf"]))
        except RuntimeError as e:  # hidden-size mismatch: say so plainly
            raise ValueError(
                f"TRPO.load_pretrained: pretrained network shapes differ from this config: {e}"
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

    def state_dict(self, include_replay: bool = True) -> dict[str, Any]:
        """Everything needed to resume exactly: networks, optimizer, normalizers, counters,
        generators, and the transfer structure (residual head, frozen names). Only plain
        containers, tensors and NumPy arrays (safe for ``torch.load(weights_only=True)``).
        A deferred value fit is finished first. ``include_replay`` is ignored (no replay)."""
        self.finish_update()
        return {
            "pi": {k: v.detach().cpu().clone() for k, v in self.pi.state_dict().items()},
            "vf": {k: v.detach().cpu().clone() for k, v in self.vf.state_dict().items()},
            "vf_opt": copy.deepcopy(self.vf_opt.state_dict()) if self.vf_opt is not None else None,
            "obs_norm": _norm_state(self.obs_norm),
            "ret_norm": _norm_state(self.ret_norm),
            "iterations": self.iterations,
            "total_steps": self.total_steps,
            "rng": copy.deepcopy(self.rng.bit_generator.state),
            "act_rng": copy.deepcopy(self.act_rng.bit_generator.state),
            "residual": self._residual,
            "frozen": self.frozen_parameters(),
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore :meth:`state_dict` output (architecture changes of transfer are replayed)."""
        state = transfer.read_state(state)
        self._pending_value_fit = None
        if state.get("residual") and not self._residual:
            self._make_residual()
        self.pi.load_state_dict(transfer.to_tensor_state(state["pi"]))
        self.vf.load_state_dict(transfer.to_tensor_state(state["vf"]))
        for n, p in self.modules.named_parameters():
            p.requires_grad_(n not in set(state.get("frozen", [])))
        self._frozen = list(state.get("frozen", []))
        self._build_optimizer()
        if self.vf_opt is not None and state.get("vf_opt") is not None:
            self.vf_opt.load_state_dict(state["vf_opt"])
        if self.obs_norm is not None and state.get("obs_norm") is not None:
            self.obs_norm.load_state_dict(_norm_numpy(state["obs_norm"]))
        if self.ret_norm is not None and state.get("ret_norm") is not None:
            self.ret_norm.load_state_dict(_norm_numpy(state["ret_norm"]))
        self.iterations = int(state["iterations"])
        self.total_steps = int(state["total_steps"])
        self.rng.bit_generator.state = state["rng"]
        self.act_rng.bit_generator.state = state["act_rng"]


def _norm_state(norm: RunningMeanStd | None) -> dict[str, torch.Tensor] | None:
    """Normalizer statistics as float64 tensors (loadable with ``torch.load(weights_only=True)``)."""
    if norm is None:
        return None
    return {k: torch.as_tensor(np.asarray(v, dtype=np.float64)) for k, v in norm.state_dict().items()}


def _norm_numpy(state: Mapping[str, Any]) -> dict[str, np.ndarray]:
    return {k: v.numpy() if isinstance(v, torch.Tensor) else np.asarray(v) for k, v in state.items()}
