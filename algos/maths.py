"""Update maths as pure tensor functions (no modules, no state), each tested by hand.

* :func:`gae` - generalized advantage estimation with termination/truncation kept apart
  (Schulman et al. 2016, arXiv:1506.02438, eq. 16).
* :func:`conjugate_gradient` - solve ``A x = b`` for symmetric positive-definite ``A`` given only
  ``v -> A v`` (Hestenes & Stiefel 1952; TRPO appendix C).
* :func:`fisher_vector_product` - ``(F + damping I) v`` with F the Hessian of the mean KL
  (Schulman et al. 2015, appendix C.1: "analytically compute the Fisher-vector product").
* :func:`backtracking_line_search` - TRPO's line search on the surrogate with the KL constraint.
* :func:`polyak_update` - target networks ``theta' <- tau theta + (1 - tau) theta'`` (Lillicrap
  et al. 2016).
* :func:`flat_params`, :func:`set_flat_params`, :func:`flat_grad`, :func:`explained_variance`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence

import torch


def gae(
    rewards: torch.Tensor,
    values: torch.Tensor,
    next_values: torch.Tensor,
    terminated: torch.Tensor,
    truncated: torch.Tensor,
    gamma: float,
    lam: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Generalized advantage estimates and value targets over a (T, N) block.

    With ``done_t = terminated_t or truncated_t``::

        delta_t = r_t + gamma * (1 - terminated_t) * V(s_{t+1}) - V(s_t)
        A_t     = delta_t + gamma * lam * (1 - done_t) * A_{t+1},     A_T = 0
        R_t     = A_t + V(s_t)

    ``next_values`` holds V of the *true* next observation, so at a time-limit truncation the
    return bootstraps from V(s_{t+1}) while the recursion is still cut (the next row belongs to a
    new episode); at a real termination nothing is bootstrapped. The last row (t = T-1) of an
    unfinished episode bootstraps through ``delta`` in the same way.

    Args:
        rewards, values, next_values: (T, N) float.
        terminated, truncated: (T, N) bool (or 0/1 float).
        gamma, lam: discount and GAE lambda.

    Returns:
        advantages (T, N), returns (T, N).
    """
    if not (rewards.shape == values.shape == next_values.shape == terminated.shape == truncated.shape):
        raise ValueError(
            "gae inputs must share one (T, N) shape, got "
            f"{[tuple(x.shape) for x in (rewards, values, next_values, terminated, truncated)]}"
        )
    not_term = 1.0 - terminated.to(values.dtype)
    not_done = 1.0 - torch.logical_or(terminated.bool(), truncated.bool()).to(values.dtype)
    deltas = rewards + gamma * not_term * next_values - values
    adv = torch.zeros_like(values)
    running = torch.zeros_like(values[0])
    for t in range(values.shape[0] - 1, -1, -1):
        running = deltas[t] + gamma * lam * not_done[t] * running
        adv[t] = running
    return adv, adv + values


def conjugate_gradient(
    avp: Callable[[torch.Tensor], torch.Tensor],
    b: torch.Tensor,
    iters: int = 10,
    residual_tol: float = 1e-10,
) -> torch.Tensor:
    """Approximately solve ``A x = b`` with A symmetric positive definite, given ``avp(v) = A v``.

    Standard CG from x0 = 0: after ``iters`` steps (or when the squared residual norm drops
    below ``residual_tol``) return x. For an n x n system CG is exact after n steps in exact
    arithmetic. Shapes: b (P,) -> x (P,).
    """
    x = torch.zeros_like(b)
    r = b.clone()  # residual b - A x with x = 0
    p = b.clone()
    rr = torch.dot(r, r)
    for _ in range(iters):
        if rr <= residual_tol:
            break
        ap = avp(p)
        alpha = rr / torch.dot(p, ap)
        x = x + alpha * p
        r = r - alpha * ap
        rr_new = torch.dot(r, r)
        p = r + (rr_new / rr) * p
        rr = rr_new
    return x


def flat_params(params: Iterable[torch.Tensor]) -> torch.Tensor:
    """Concatenate parameters into one detached vector (P,)."""
    return torch.cat([p.detach().reshape(-1) for p in params])


def set_flat_params(params: Sequence[torch.Tensor], flat: torch.Tensor) -> None:
    """Write a (P,) vector back into ``params`` in order (in place, no autograd)."""
    total = sum(p.numel() for p in params)
    if flat.numel() != total:
        raise ValueError(f"flat vector has {flat.numel()} entries, parameters have {total}")
    i = 0
    with torch.no_grad():
        for p in params:
            n = p.numel()
            p.copy_(flat[i : i + n].view_as(p))
            i += n


def flat_grad(
    output: torch.Tensor,
    params: Sequence[torch.Tensor],
    retain_graph: bool = False,
    create_graph: bool = False,
) -> torch.Tensor:
    """d output / d params as one (P,) vector; parameters that do not influence output give 0."""
    grads = torch.autograd.grad(
        output,
        list(params),
        retain_graph=retain_graph or create_graph,
        create_graph=create_graph,
        allow_unused=True,
    )
    return torch.cat(
        [(torch.zeros_like(p) if g is None else g).reshape(-1) for g, p in zip(grads, params, strict=True)]
    )


def fisher_vector_product(
    grad_kl: torch.Tensor, params: Sequence[torch.Tensor], v: torch.Tensor, damping: float
) -> torch.Tensor:
    """``(H + damping I) v`` where H is the Hessian of the mean KL at the current parameters.

    At the old parameters the KL's Hessian equals the Fisher information matrix of the policy
    (its gradient is zero there), so this is the Fisher-vector product of TRPO (Schulman et al.
    2015, appendix C.1) computed by double backprop: ``H v = d/dtheta (grad_kl . v)``.

    Args:
        grad_kl: (P,) gradient of the mean KL w.r.t. ``params``, built with ``create_graph=True``.
        params: the P parameters (same order as ``grad_kl``).
        v: (P,) vector.
        damping: Tikhonov damping added to the diagonal.
    """
    hv = flat_grad(torch.dot(grad_kl, v.detach()), params, retain_graph=True)
    return hv + damping * v


def backtracking_line_search(
    evaluate: Callable[[torch.Tensor], tuple[float, float]],
    x0: torch.Tensor,
    full_step: torch.Tensor,
    surrogate_before: float,
    max_kl: float,
    backtrack: float = 0.8,
    max_steps: int = 10,
) -> tuple[torch.Tensor, int, bool, float, float]:
    """TRPO's backtracking line search (Schulman et al. 2015, appendix C).

    Tries ``x = x0 + backtrack^k * full_step`` for k = 0 .. max_steps-1 and accepts the first ``x``
    whose mean KL is within ``max_kl`` and whose surrogate is strictly larger than
    ``surrogate_before``. ``evaluate(x)`` must return ``(surrogate, kl)`` at ``x``.

    Returns:
        (x, steps, accepted, surrogate, kl): the accepted parameters (``x0`` when nothing was
        accepted), the number of evaluations made, whether a step was accepted, and the
        surrogate and KL at the returned parameters (``surrogate_before`` and 0 when rejected).
    """
    frac = 1.0
    for k in range(max_steps):
        x = x0 + frac * full_step
        surr, kl = evaluate(x)
        if kl <= max_kl and surr > surrogate_before and torch.isfinite(torch.as_tensor(surr)):
            return x, k + 1, True, float(surr), float(kl)
        frac *= backtrack
    return x0, max_steps, False, float(surrogate_before), 0.0


def polyak_update(target: Iterable[torch.Tensor], source: Iterable[torch.Tensor], tau: float) -> None:
    """In place ``target <- tau * source + (1 - tau) * target`` (Lillicrap et al. 2016).

    ``tau = 1`` copies exactly (bitwise), ``tau = 0`` leaves the target unchanged. A frozen source
    parameter (``requires_grad == False``, see :mod:`algos.transfer`) is copied exactly rather
    than interpolated: ``tau * x + (1 - tau) * x`` is not always bitwise ``x`` in floating point,
    and a frozen layer's target must equal it.
    """
    if not 0.0 <= tau <= 1.0:
        raise ValueError(f"tau={tau!r} is outside the allowed range [0, 1]")
    blend_t: list[torch.Tensor] = []
    blend_s: list[torch.Tensor] = []
    with torch.no_grad():
        for t, s in zip(target, source, strict=True):
            if tau == 1.0 or (isinstance(s, torch.nn.Parameter) and not s.requires_grad):
                t.copy_(s)
            elif tau > 0.0:
                blend_t.append(t)
                blend_s.append(s)
        if blend_t:
            # t + tau * (s - t) for all tensors in one multi-tensor kernel (the per-tensor loop costs
            # more than the arithmetic for a 400-300 network).
            torch._foreach_lerp_(blend_t, blend_s, tau)


def explained_variance(y_pred: torch.Tensor, y_true: torch.Tensor) -> float:
    """1 - Var(y_true - y_pred) / Var(y_true); 1 is perfect, 0 is no better than a constant.

    Returns NaN when Var(y_true) is 0.
    """
    var_y = torch.var(y_true)
    if var_y == 0:
        return float("nan")
    return float(1.0 - torch.var(y_true - y_pred) / var_y)
