"""Update maths as pure tensor functions (no modules, no state), each tested by hand.

* :func:`gae` - generalized advantage estimation with termination/truncation kept apart
  (Schulman et al. 2016, arXiv:1506.02438, eq. 16).
* :func:`conjugate_gradient` - solve ``A x = b`` for symmetric positive-definite ``A`` given only
  ``v -> A v`` (Hestenes & Stiefel 1952; TRPO appendix C).
* :func:`gauss_newton_product` - ``(J^T H J + damping I) v``, TRPO's Fisher-vector product in
  its Gauss-Newton form (Schulman et al. 2015, appendix C.1: "analytically compute the
  Fisher-vector product").
* :func:`backtracking_line_search` - TRPO's line search on the surrogate with the KL constraint.
* :func:`polyak_update` - target networks ``theta' <- tau theta + (1 - tau) theta'`` (Lillicrap
  et al. 2016).
* :func:`flat_params`, :func:`set_flat_params`, :func:`flat_grad`, :func:`explained_variance`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence

import numpy as np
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
    deltas = rewards.to(values.dtype) + gamma * not_term * next_values - values
    # The backward recursion runs over T rows of N values: in NumPy each row costs about a
    # microsecond, a torch op several (2048 rows: ~5 ms against ~30 ms), on any device.
    deltas_np = deltas.detach().cpu().numpy()
    decay = (gamma * lam * not_done).detach().cpu().numpy()
    adv_np = np.zeros_like(deltas_np)
    running = np.zeros_like(deltas_np[0])
    for t in range(deltas_np.shape[0] - 1, -1, -1):
        running = deltas_np[t] + decay[t] * running
        adv_np[t] = running
    adv = torch.as_tensor(adv_np, device=values.device)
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


def gauss_newton_product(
    outputs: Sequence[torch.Tensor],
    curvatures: Sequence[torch.Tensor],
    params: Sequence[torch.Tensor],
    damping: float,
) -> Callable[[torch.Tensor], torch.Tensor]:
    """``v -> (J^T H J + damping I) v``: J the Jacobian of ``outputs`` w.r.t. ``params``, H diagonal.

    For a loss that depends on the parameters only through network outputs y, the Hessian is
    ``J^T (d2 loss / dy2) J`` plus a term weighted by ``d loss / dy``. TRPO's mean KL has zero
    gradient in y at the old parameters, so there its Hessian, the Fisher information matrix, is
    exactly ``J^T H J`` with H the KL's curvature in the outputs (for a diagonal Gaussian: 1/var for
    the mean, 2 for the log-std, divided by the batch size). Schulman et al. 2015, appendix C.1
    ("analytically compute the Fisher-vector product"); Martens 2010 for the Gauss-Newton form.

    Built once per policy step: one backward pass with ``create_graph`` makes ``J^T u`` a function
    of probe tensors u; each product then costs two backward passes and no forward pass (``J v``
    as the gradient of ``(J^T u) . v`` in u, then ``J^T (H J v)``), instead of the double backward
    through the KL's gradient.

    Args:
        outputs: network outputs y_k (any shapes) that depend on ``params``; outputs that do not
            require grad (e.g. a frozen log-std) are skipped with their curvature.
        curvatures: H_k, broadcastable to ``outputs[k]``.
        params: the P parameters (the order of the flat vectors).
        damping: Tikhonov damping added to the diagonal.
    """
    pairs = [(y, h) for y, h in zip(outputs, curvatures, strict=True) if y.requires_grad]
    params = list(params)
    sizes = [p.numel() for p in params]
    probes = [torch.zeros_like(y, requires_grad=True) for y, _ in pairs]
    ys = [y for y, _ in pairs]
    jt_probe = torch.autograd.grad(ys, params, probes, create_graph=True, allow_unused=True)

    def product(v: torch.Tensor) -> torch.Tensor:
        v = v.detach()
        dot = sum((g * part.view_as(g)).sum()
                  for g, part in zip(jt_probe, torch.split(v, sizes), strict=True) if g is not None)
        if not torch.is_tensor(dot):  # no parameter reaches any output
            return damping * v
        jv = torch.autograd.grad(dot, probes, retain_graph=True, allow_unused=True)
        weighted = [h * (torch.zeros_like(y) if j is None else j)
                    for (y, h), j in zip(pairs, jv, strict=True)]
        hv = torch.autograd.grad(ys, params, weighted, retain_graph=True, allow_unused=True)
        flat = torch.cat([(torch.zeros_like(p) if g is None else g).reshape(-1)
                          for g, p in zip(hv, params, strict=True)])
        return flat + damping * v

    return product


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
