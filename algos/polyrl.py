"""PolyRL: persistence-length exploration with locally self-avoiding action chains.

Amin, Gomrokchi, Aboutalebi, Satija, Precup, "Locally Persistent Exploration in Continuous Control Tasks
with Sparse Rewards", ICML 2021 (arXiv:2012.13658), and the PolyRL slides (Reasoning and Learning Lab).
The chain statistics follow Kratky & Porod, Rec. Trav. Chim. 68, 1949 (worm-like chain); Benoit & Doty,
J. Phys. Chem. 57, 1953 (mean squared radius of gyration of the worm-like chain); Flory, "Statistical
Mechanics of Chain Molecules", 1969, ch. 1 (freely rotating chain: bond correlations
``<u_i . u_j> = c^{|i-j|}``).

The pure helpers (:func:`rotate_in_random_plane`, :func:`chain_gyration_factor`,
:func:`effective_persistence_length`) are tested on their own; :class:`PolyRLExploration` is the
strategy, built from an :class:`algos.config.PolyRLConfig` by :func:`algos.exploration.make_exploration`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from algos.config import PolyRLConfig
from algos.exploration_base import PerEnvExploration, check_policy_action, config_or_default

__all__ = [
    "PolyRLExploration",
    "chain_gyration_factor",
    "effective_persistence_length",
    "rotate_in_random_plane",
]


# ----------------------------------------------------------------------------------------------------------
# Pure helpers
# ----------------------------------------------------------------------------------------------------------
def rotate_in_random_plane(h: np.ndarray, theta: float, rng: np.random.Generator) -> np.ndarray:
    """Rotate ``h`` by the angle ``theta`` inside a uniformly random 2-plane that contains ``h``.

    The plane is spanned by ``u = h/|h|`` and a unit vector ``v`` orthogonal to ``u``, drawn by projecting a
    standard Gaussian onto the orthogonal complement of ``u`` (this makes ``v`` uniform on that sphere).
    The result is ``|h| (cos(theta) u + sin(theta) v)``: same norm, angle ``|theta|`` to ``h``. In 2-D the
    only two choices of ``v`` are the two perpendiculars, which is the slides' coin flip between ``theta``
    and ``-theta``. Because ``E[v] = 0``, ``E[u_next | u] = E[cos theta] u`` in any dimension.

    Shapes: ``h`` (A,) with A >= 2 -> (A,).
    """
    norm = float(np.linalg.norm(h))
    if h.ndim != 1 or h.shape[0] < 2 or not norm > 0.0:
        raise ValueError(f"h must be a non-zero vector of dimension >= 2, got shape {h.shape} norm {norm}")
    u = h / norm
    # Rejection only guards the measure-zero case where the Gaussian draw is parallel to u.
    while True:
        v = rng.standard_normal(h.shape[0])
        v -= np.dot(v, u) * u
        vn = float(np.linalg.norm(v))
        if vn > 1e-12:
            break
    v /= vn
    return norm * (math.cos(theta) * u + math.sin(theta) * v)


def chain_gyration_factor(num_bonds: int, bond_correlation: float) -> float:
    """Expected squared radius of gyration of a chain of unit bonds with ``<u_i . u_j> = c^{|i-j|}``.

    Exact for the discrete freely rotating / persistent chain (Flory 1969, ch. 1), which is what the
    PolyRL action chain is (see :func:`rotate_in_random_plane`): with ``N`` bonds (``N + 1`` points)

        <R_m^2>  = m + 2 sum_{k=1}^{m-1} (m - k) c^k          (mean squared distance of points m apart)
        <Rg^2>   = 1/(N+1)^2 sum_{m=1}^{N} (N + 1 - m) <R_m^2>

    For ``c = 0`` (random walk) this is ``N (N + 2) / (6 (N + 1))``; for ``c = 1`` (rod)
    ``N (N + 2) / 12``; in the continuum limit (``N -> inf`` at fixed contour ``L = N b`` and
    ``c = exp(-b / L_p)``) it tends to the Benoit-Doty worm-like-chain result
    ``<Rg^2> = L L_p/3 - L_p^2 + 2 L_p^3/L - 2 L_p^4/L^2 (1 - exp(-L/L_p))``. Multiply by ``b^2`` for
    bonds of length ``b``. Dimension-free: only bond correlations enter.
    """
    if num_bonds < 0:
        raise ValueError(f"num_bonds must be >= 0, got {num_bonds}")
    if not -1.0 <= bond_correlation <= 1.0:
        raise ValueError(f"bond_correlation must be in [-1, 1], got {bond_correlation}")
    n = int(num_bonds)
    if n == 0:
        return 0.0
    m = np.arange(1, n + 1, dtype=np.float64)
    k = np.arange(0, n, dtype=np.float64)
    ck = bond_correlation**k  # c^0 .. c^{n-1}
    ck[0] = 0.0  # sums start at k = 1
    p = np.cumsum(ck)  # p[m-1] = sum_{k=1}^{m-1} c^k
    q = np.cumsum(k * ck)  # q[m-1] = sum_{k=1}^{m-1} k c^k
    r2 = m + 2.0 * (m * p - q)
    return float(np.sum((n + 1 - m) * r2) / (n + 1) ** 2)


def effective_persistence_length(bond_length: float, theta_bar: float, sigma: float) -> float:
    """Persistence length actually produced by bond angles ``theta ~ N(theta_bar, sigma)``.

    Consecutive bond directions satisfy ``<cos> = E[cos theta] = cos(theta_bar) exp(-sigma^2 / 2)``
    (characteristic function of the Gaussian), and the bond correlation decays as ``<cos>^k``, so the
    chain's persistence length is ``L_eff = -b / ln(E[cos theta])``. The paper's
    ``theta_bar = arccos(exp(-b / L_p))`` gives ``L_eff = L_p`` only when ``sigma -> 0``:
    ``1 / L_eff = 1 / L_p + sigma^2 / (2 b)``.
    """
    c = math.cos(theta_bar) * math.exp(-0.5 * sigma * sigma)
    if c <= 0.0:
        return 0.0
    if c >= 1.0:
        return math.inf
    return -bond_length / math.log(c)



# ----------------------------------------------------------------------------------------------------------
# The strategy
# ----------------------------------------------------------------------------------------------------------
_POLICY, _CHAIN = 0, 1


class PolyRLExploration(PerEnvExploration):
    """Persistence-length (locally self-avoiding) exploration, PolyRL (Amin et al., ICML 2021; slides).

    Action chain (normalized space, per env)
        ``A_0`` is the policy action (``start="policy"``) or uniform in the box (``start="uniform"``,
        the slides' "sample A_0 w.r.t. rho"); ``H_1`` is uniform on the sphere of radius ``b``;
        then ``H_e = R(theta_e) H_{e-1}`` with ``theta_e ~ N(theta_bar, sigma)`` applied in a random plane
        containing ``H_{e-1}`` (:func:`rotate_in_random_plane`) and ``A_e = A_{e-1} + H_e``.
        ``theta_bar = arccos(exp(-b / L_p))`` (the paper's choice; it makes ``cos(theta_bar)`` the
        worm-like-chain bond correlation ``exp(-b / L_p)``). With ``sigma > 0`` the realized correlation
        is ``E[cos theta] = cos(theta_bar) exp(-sigma^2/2)`` and the chain is floppier than ``L_p``
        (:func:`effective_persistence_length`); ``compensate_sigma=True`` instead solves
        ``cos(theta_bar) = exp(-b / L_p + sigma^2 / 2)`` so that the realized persistence length is exactly
        ``L_p`` (needs ``sigma^2 / 2 <= b / L_p``).

    Leaving the box
        A candidate ``A_e`` outside ``[-1, 1]^A`` ends the chain (the slides' "A_e is not valid").
        ``on_exit="policy"`` (the default) hands control to the target policy, as the slides' DDPG phase
        follows the exploration phase; the env's episode goes on (the slides terminate it: here chains
        and policy steps alternate within an episode, as in the ICML version). ``on_exit="restart"`` starts
        a new chain at once (its ``A_0`` is emitted this step): chains then leave the box every few tens of
        steps and start again, so the policy acts only after a radius-of-gyration exit or
        ``max_chain_length``.

    Locally self-avoiding check (ICML version)
        The chain records the observations ``s_1..s_n`` it visits and keeps their running squared radius
        of gyration ``Rg^2_n = 1/n sum_i |s_i - mean(s)|^2`` (Welford update, O(D) per step) and the mean
        squared state step ``b_s^2 = mean |s_{i+1} - s_i|^2``. Under the persistence-length model a
        chain of ``n - 1`` bonds of length ``b_s`` with bond correlation ``c`` (the chain's realized
        ``E[cos theta]``) has ``E[Rg^2] = b_s^2 g(n - 1, c)`` and a random walk ``b_s^2 g(n - 1, 0)``
        (:func:`chain_gyration_factor`, exact discrete Kratky-Porod / Benoit-Doty). With the exploration
        factor ``epsilon`` in (0, 1] the bounds are

            lower = b_s^2 [ g(n-1, 0) + (1 - epsilon) (g(n-1, c) - g(n-1, 0)) ]
            upper = b_s^2 g(n-1, c) / (1 - epsilon)            (no upper bound for epsilon = 1)

        ``epsilon = 1`` only rejects trajectories more compact than a random walk (the agent is folding
        back onto visited states, i.e. not self-avoiding); smaller ``epsilon`` demands that the states
        spread as persistently as the action chain, and also rejects jumps far beyond it (falls, resets).
        Single trajectories fluctuate around ``E[Rg^2]`` (for long chains by tens of percent), so small
        ``epsilon`` ends chains by chance; 0.9 (the default) keeps the check to gross departures.
        The check starts once ``n >= min_check_states``.
        When it fails, control returns to the target policy.

        Note on sources: the bounds' *form* (running Rg^2 of visited states against the persistence-length
        model, widened by an exploration factor) follows the ICML paper; its exact confidence-bound
        expressions were not available to us, so the expressions above are our derivation from the exact
        chain statistics, normalized by the observed state step so that they are unit-free.

    Returning to exploration
        While the policy is in control, each step starts a new chain with probability ``epsilon_n``
        (and the policy keeps control with probability ``1 - epsilon_n``), where
        ``epsilon_n = max(restart_min, restart_prob * restart_decay^n)`` and ``n`` counts the episodes
        this env has finished (0 in its first, so ``restart_prob`` is epsilon_0). At an episode start a
        chain starts with probability ``start_prob``.
        ``epsilon_n`` is read as the decaying chance to *return* to exploration (not "a new chain starts
        with probability 1 - epsilon_n"), so that exploration fades as training proceeds, like
        epsilon-greedy; set ``restart_decay = 1`` for a constant rate.
        ``max_chain_length = L > 0`` caps a chain at ``L`` bonds: its ``A_0`` and ``L`` more actions.

    Parameters: an :class:`algos.config.PolyRLConfig` (all lengths in normalized action units), which
    validates them; ``None`` takes its defaults.
    """

    kind = "polyrl"

    def __init__(
        self,
        num_envs: int,
        action_low: np.ndarray,
        action_high: np.ndarray,
        config: PolyRLConfig | None = None,
        seed: int = 0,
    ):
        super().__init__(num_envs, action_low, action_high, seed)
        self.config = config = config_or_default(config, PolyRLConfig)
        # The one rule the config cannot know: the rotation needs a plane.
        if self.action_dim < 2:
            raise ValueError(f"PolyRL needs an action dimension >= 2 (rotation plane), got {self.action_dim}")

        cos_bar = math.exp(-config.bond_length / config.persistence_length)
        if config.compensate_sigma:
            # PolyRLConfig ensures sigma^2/2 <= b/L_p; min() only absorbs rounding at equality.
            cos_bar = min(1.0, cos_bar * math.exp(0.5 * config.sigma**2))
        self.theta_bar = math.acos(cos_bar)
        #: realized mean cosine between consecutive bonds, E[cos theta] = cos(theta_bar) exp(-sigma^2/2)
        self.bond_correlation = cos_bar * math.exp(-0.5 * config.sigma**2)

        n, a = self.num_envs, self.action_dim
        self._mode = np.zeros(n, dtype=np.int8)
        self._a = np.zeros((n, a))  # last chain action A_{e-1}, normalized
        self._h = np.zeros((n, a))  # last bond H_{e-1}
        self._bonds = np.zeros(n, dtype=np.int64)  # bonds emitted in the current chain
        self._episodes = np.zeros(n, dtype=np.int64)
        self._pending_start = np.zeros(n, dtype=bool)
        # Visited-state statistics of the current chain (allocated at the first observation).
        self._s_n = np.zeros(n, dtype=np.int64)
        self._s_mean: np.ndarray | None = None
        self._s_last: np.ndarray | None = None
        self._s_m2 = np.zeros(n)  # sum |s_i - mean|^2
        self._s_step2 = np.zeros(n)  # sum |s_{i+1} - s_i|^2
        # Counters for diagnostics / TensorBoard.
        self.chains_started = np.zeros(n, dtype=np.int64)
        self.exits_box = np.zeros(n, dtype=np.int64)
        self.exits_gyration = np.zeros(n, dtype=np.int64)

    # ------------------------------------------------------------------ public
    @property
    def epsilon_n(self) -> np.ndarray:
        """(N,) per-env probability of starting a new chain at a policy-controlled step."""
        finished = np.maximum(self._episodes - 1, 0)  # _episodes counts starts, the current one included
        c = self.config
        return np.maximum(c.restart_min, c.restart_prob * c.restart_decay**finished)

    @property
    def in_chain(self) -> np.ndarray:
        """(N,) bool: env is currently following an exploration chain."""
        return self._mode == _CHAIN

    def count_episodes(self, counts) -> None:
        """Count episode starts that happened elsewhere: (N,) per env, >= 0.

        A worker that Ray restarted gets this object back from its last checkpoint; the episodes its envs
        started after that checkpoint are added here, so ``epsilon_n`` decays as if it had never died.
        """
        counts = np.asarray(counts, dtype=np.int64).reshape(-1)
        if counts.shape != (self.num_envs,) or (counts < 0).any():
            raise ValueError(f"counts must be {self.num_envs} integers >= 0, got {counts.tolist()}")
        self._episodes += counts

    def reset(self, env_index: int) -> None:
        """Episode start of env ``env_index``: end any chain; start a new one with prob. ``start_prob``."""
        i = self._check_env(env_index)
        self._episodes[i] += 1
        self._mode[i] = _POLICY
        self._pending_start[i] = self._rngs[i].random() < self.config.start_prob

    def action(self, policy_action: np.ndarray, obs: np.ndarray | None = None) -> np.ndarray:
        """Shapes: ``policy_action`` (N, A) box units, ``obs`` (N, D) or None -> (N, A) box units."""
        pa = self.box.to_unit(check_policy_action(policy_action, self.num_envs, self.action_dim))
        if obs is not None:
            obs = np.asarray(obs, dtype=np.float64).reshape(self.num_envs, -1)
            if self._s_mean is None:
                self._s_mean = np.zeros_like(obs)
                self._s_last = np.zeros_like(obs)
        out = pa.copy()
        for i in range(self.num_envs):
            out[i] = self._step_env(i, pa[i], None if obs is None else obs[i])
        return self.box.from_unit(out)

    # ------------------------------------------------------------------ per-env logic
    def _step_env(self, i: int, pa: np.ndarray, s: np.ndarray | None) -> np.ndarray:
        rng, c = self._rngs[i], self.config
        if self._mode[i] == _CHAIN:
            if s is not None:
                self._record_state(i, s)
                if not self._gyration_ok(i):
                    self.exits_gyration[i] += 1
                    self._mode[i] = _POLICY
                    self._exploring[i] = False
                    return pa
            if c.max_chain_length and self._bonds[i] >= c.max_chain_length:
                self._mode[i] = _POLICY
            else:
                if self._bonds[i] == 0:
                    h = rng.standard_normal(self.action_dim)
                    h *= c.bond_length / max(float(np.linalg.norm(h)), 1e-12)
                else:
                    theta = rng.normal(self.theta_bar, c.sigma) if c.sigma > 0 else self.theta_bar
                    h = rotate_in_random_plane(self._h[i], theta, rng)
                cand = self._a[i] + h
                if np.all(np.abs(cand) <= 1.0):
                    self._a[i], self._h[i] = cand, h
                    self._bonds[i] += 1
                    self._exploring[i] = True
                    return cand
                self.exits_box[i] += 1
                self._mode[i] = _POLICY
                if c.on_exit == "restart":
                    return self._start_chain(i, pa, s)
            self._exploring[i] = False
            return pa
        # Policy in control: start a chain if one is pending (episode start) or with prob. epsilon_n.
        if self._pending_start[i] or rng.random() < self.epsilon_n[i]:
            self._pending_start[i] = False
            return self._start_chain(i, pa, s)
        self._exploring[i] = False
        return pa

    def _start_chain(self, i: int, pa: np.ndarray, s: np.ndarray | None) -> np.ndarray:
        if self.config.start == "policy":
            a0 = np.clip(pa, -1.0, 1.0)
        else:
            a0 = self._rngs[i].uniform(-1.0, 1.0, self.action_dim)
        self._mode[i] = _CHAIN
        self._a[i] = a0
        self._h[i] = 0.0
        self._bonds[i] = 0
        self._s_n[i] = 0
        self._s_m2[i] = 0.0
        self._s_step2[i] = 0.0
        self.chains_started[i] += 1
        if s is not None:
            self._record_state(i, s)
        self._exploring[i] = True
        return a0.copy()

    def _record_state(self, i: int, s: np.ndarray) -> None:
        # Welford: numerically stable running mean and sum of squared deviations.
        assert self._s_mean is not None and self._s_last is not None
        n = self._s_n[i]
        if n > 0:
            self._s_step2[i] += float(np.sum((s - self._s_last[i]) ** 2))
            delta = s - self._s_mean[i]
            self._s_mean[i] += delta / (n + 1)
            self._s_m2[i] += float(np.dot(delta, s - self._s_mean[i]))
        else:
            self._s_mean[i] = s
        self._s_last[i] = s
        self._s_n[i] = n + 1

    def gyration_bounds(self, num_states: int, mean_step_sq: float) -> tuple[float, float]:
        """(lower, upper) bounds on Rg^2 of ``num_states`` visited states with mean squared step given."""
        bonds = num_states - 1
        g_c = chain_gyration_factor(bonds, self.bond_correlation)
        g_0 = chain_gyration_factor(bonds, 0.0)
        eps = self.config.epsilon
        lower = mean_step_sq * (g_0 + (1.0 - eps) * (g_c - g_0))
        upper = math.inf if eps >= 1.0 else mean_step_sq * g_c / (1.0 - eps)
        return lower, upper

    def _gyration_ok(self, i: int) -> bool:
        n = int(self._s_n[i])
        if n < self.config.min_check_states:
            return True
        step2 = self._s_step2[i] / (n - 1)
        if step2 <= 0.0:
            return False  # the state did not move at all: stuck
        rg2 = self._s_m2[i] / n
        lower, upper = self.gyration_bounds(n, step2)
        return lower <= rg2 <= upper

    # ------------------------------------------------------------------ state
    _ARRAYS = (
        "_mode", "_a", "_h", "_bonds", "_episodes", "_pending_start", "_s_n", "_s_m2", "_s_step2",
        "chains_started", "exits_box", "exits_gyration",
    )

    def state_dict(self) -> dict[str, Any]:
        s = super().state_dict()
        for name in self._ARRAYS:
            s[name] = getattr(self, name).copy()
        s["_s_mean"] = None if self._s_mean is None else self._s_mean.copy()
        s["_s_last"] = None if self._s_last is None else self._s_last.copy()
        return s

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        for name in self._ARRAYS:
            cur = getattr(self, name)
            val = np.asarray(state[name], dtype=cur.dtype)
            if val.shape != cur.shape:
                raise ValueError(f"state_dict[{name!r}] has shape {val.shape}, expected {cur.shape}")
            setattr(self, name, val.copy())
        for name in ("_s_mean", "_s_last"):
            v = state[name]
            setattr(self, name, None if v is None else np.asarray(v, dtype=np.float64).copy())


