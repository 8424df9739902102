"""Frozen, validated configuration dataclasses for the learning algorithms.

Every field carries a docstring (the string literal right under it) so that the YAML loader in
``cluster`` and a reader of this file see the same documentation. Field types are kept simple (int,
float, bool, str, tuple[int, ...], nested dataclass, Optional of those) because the loader builds
these classes generically through :func:`dataclasses.fields`.

Invalid values raise :class:`ValueError` in ``__post_init__`` through the helpers of
:mod:`algos.checks`; the message starts with the field name, ``"max_kl: 0.0 is outside (0, 1]"``,
and the loader puts the section path in front.

Long file: every algorithm's config in one place, each field documented where it is declared (most of the
lines are those docstrings), so that one file is the reference ``python -m cluster.config.reference`` renders.

Sections in this file: NetConfig, TRPOConfig, PPOConfig, DDPGConfig, and ExplorationConfig with one nested
config per exploration kind (GaussianNoiseConfig, OUNoiseConfig, PolyRLConfig).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

from algos.checks import check_bool, check_choice, check_int, check_range

ACTIVATIONS = ("tanh", "relu", "elu", "leaky_relu", "silu")


def _nested(name: str, value: Any, cls: type) -> Any:
    """A nested config given as a mapping (YAML) becomes ``cls``; anything else must already be one."""
    if isinstance(value, dict):
        return cls(**value)
    if not isinstance(value, cls):
        raise ValueError(f"{name}: {value!r} is not a {cls.__name__}")
    return value


# --------------------------------------------------------------------------------------------
# networks and TRPO
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class NetConfig:
    """Multi-layer perceptron shape (thesis section 3.3: two hidden layers of 64 units, tanh)."""

    hidden_sizes: tuple[int, ...] = (64, 64)
    """Width of each hidden layer, input side first. At least one layer, each in [1, 4096]."""

    activation: str = "tanh"
    """Hidden-layer nonlinearity, one of ACTIVATIONS ("tanh", "relu", "elu", "leaky_relu", "silu")."""

    orthogonal_init: bool = True
    """Orthogonal weight init with gain sqrt(2) on hidden layers and zero biases (Saxe et al. 2014);
    the output layer's gain is chosen by the network that uses the MLP (0.01 for policy means,
    1.0 for values). False keeps PyTorch's default init."""

    def __post_init__(self) -> None:
        hs = self.hidden_sizes
        if isinstance(hs, list):  # YAML gives lists; store the immutable form
            object.__setattr__(self, "hidden_sizes", tuple(hs))
            hs = self.hidden_sizes
        if not isinstance(hs, tuple) or len(hs) == 0:
            raise ValueError(f"hidden_sizes: {hs!r} is not a non-empty list of ints in [1, 4096]")
        for i, h in enumerate(hs):
            check_int(f"hidden_sizes[{i}]", h, 1, 4096)
        check_choice("activation", self.activation, ACTIVATIONS)
        check_bool("orthogonal_init", self.orthogonal_init)


@dataclass(frozen=True)
class TRPOConfig:
    """Trust Region Policy Optimization (Schulman et al. 2015, arXiv:1502.05477) with GAE
    (Schulman et al. 2016, arXiv:1506.02438).

    Defaults follow sb3-contrib's TRPO and the thesis (section 2.4.2 / 3.3) where they agree, with one
    difference in meaning: ``max_kl`` bounds the KL of the whole action distribution (summed over the A
    action dimensions, as in the TRPO paper), while sb3-contrib's ``target_kl`` bounds the mean over action
    dimensions of KL(pi_new || pi_old). Our update equals sb3-contrib's ``train()`` with
    ``target_kl = max_kl / A`` and ``cg_damping = damping / A`` (tests/algos/test_trpo_vs_sb3.py); at equal
    numbers ours takes the A times tighter trust region.
    """

    policy_net: NetConfig = field(default_factory=NetConfig)
    """Shape of the Gaussian policy's mean network."""

    value_net: NetConfig = field(default_factory=NetConfig)
    """Shape of the state-value network V(s)."""

    gamma: float = 0.99
    """Discount factor, in [0, 1]."""

    gae_lambda: float = 0.95
    """GAE lambda (bias/variance trade-off of the advantage estimate), in [0, 1]."""

    max_kl: float = 0.01
    """Trust-region size delta: bound on the batch mean of KL(pi_old || pi_new), the KL of the whole action
    distribution (summed over action dimensions; sb3-contrib's target_kl is per dimension), in (0, 1]."""

    damping: float = 0.1
    """Damping added to the Fisher-vector product (F + damping * I) v, keeps CG well-posed; [0, 10]."""

    cg_iters: int = 10
    """Conjugate-gradient iterations to approximate F^-1 g, in [1, 100]."""

    cg_residual_tol: float = 1e-10
    """CG stops early when the squared residual norm falls below this, in [0, 1]."""

    fisher_max_samples: int = 4096
    """Fisher-vector products (step 4's conjugate gradient) use at most this many samples of the batch,
    evenly strided (every ceil(B / n)-th); the surrogate gradient and the line search always use all of
    it. 0: the whole batch. A 1024-step batch is used whole; a 16384-step one every 4th sample. OpenAI
    baselines' TRPO uses every 5th sample, sb3-contrib's ``sub_sampling_factor`` subsamples the whole
    policy step instead. In [0, 1e9]."""

    line_search_steps: int = 10
    """Maximum backtracking steps (step fractions 1, b, b^2, ...), in [1, 50]."""

    line_search_backtrack: float = 0.8
    """Backtracking shrink factor b, in (0, 1)."""

    init_log_std: float = 0.0
    """Initial state-independent log standard deviation of the Gaussian policy, in [-5, 2]."""

    normalize_advantages: bool = True
    """Standardize advantages over the batch (zero mean, unit std) before the surrogate."""

    normalize_observations: bool = True
    """Keep a running mean/std of observations and feed the networks standardized observations."""

    obs_clip: float = 10.0
    """Standardized observations are clipped to [-obs_clip, obs_clip], in (0, 1e6]."""

    normalize_values: bool = True
    """Fit the value network to standardized returns (running mean/std of the GAE return targets);
    predictions are de-standardized. Makes the Adam value fit insensitive to the reward scale."""

    value_lr: float = 1e-3
    """Adam learning rate of the value network, in (0, 1]."""

    value_epochs: int = 10
    """Passes of minibatch Adam over the batch when fitting the value network, in [1, 1000]."""

    value_minibatch_size: int = 128
    """Minibatch size of the value fit, in [1, 1e7]."""

    value_holdout: float = 0.0
    """Fraction of the batch held out of the value fit: after every epoch the held-out MSE is measured,
    and the fit stops at the first epoch that does not lower it, keeping the best epoch's weights
    (``value_epochs`` becomes a maximum). 0 disables it (all epochs on the whole batch). In [0, 0.5]."""

    value_max_grad_norm: float = 0.0
    """Clip the value gradient's global norm to this; 0 disables clipping. In [0, 1e6]."""

    def __post_init__(self) -> None:
        for name in ("policy_net", "value_net"):
            object.__setattr__(self, name, _nested(name, getattr(self, name), NetConfig))
        check_range("gamma", self.gamma, 0.0, 1.0)
        check_range("gae_lambda", self.gae_lambda, 0.0, 1.0)
        check_range("max_kl", self.max_kl, 0.0, 1.0, low_open=True)
        check_range("damping", self.damping, 0.0, 10.0)
        check_int("cg_iters", self.cg_iters, 1, 100)
        check_range("cg_residual_tol", self.cg_residual_tol, 0.0, 1.0)
        check_int("fisher_max_samples", self.fisher_max_samples, 0, 1_000_000_000)
        check_int("line_search_steps", self.line_search_steps, 1, 50)
        check_range(
            "line_search_backtrack",
            self.line_search_backtrack,
            0.0,
            1.0,
            low_open=True,
            high_open=True,
        )
        check_range("init_log_std", self.init_log_std, -5.0, 2.0)
        check_range("obs_clip", self.obs_clip, 0.0, 1e6, low_open=True)
        check_range("value_lr", self.value_lr, 0.0, 1.0, low_open=True)
        check_int("value_epochs", self.value_epochs, 1, 1000)
        check_int("value_minibatch_size", self.value_minibatch_size, 1, 10_000_000)
        check_range("value_holdout", self.value_holdout, 0.0, 0.5)
        check_range("value_max_grad_norm", self.value_max_grad_norm, 0.0, 1e6)
        for name in ("normalize_advantages", "normalize_observations", "normalize_values"):
            check_bool(name, getattr(self, name))


# --------------------------------------------------------------------------------------------
# PPO
# --------------------------------------------------------------------------------------------

#: ``PPOConfig.lr_schedule`` values.
LR_SCHEDULES = ("constant", "linear", "adaptive")
#: ``PPOConfig.normalize_advantages`` values.
ADVANTAGE_NORMS = ("minibatch", "batch", "none")


@dataclass(frozen=True)
class PPOConfig:
    """Proximal Policy Optimization with the clipped surrogate (Schulman et al. 2017, arXiv:1707.06347) and
    GAE, on the same networks, normalizers and synchronous loop as TRPO.

    Defaults are Stable-Baselines3's PPO (clip 0.2, 10 epochs of 64-sample minibatches, Adam 3e-4 with
    eps 1e-5, gradient norm 0.5, value coefficient 0.5, advantages standardized per minibatch), with which
    one update agrees to float rounding (tests/algos/test_ppo_vs_sb3.py); ``lr_schedule: adaptive`` is
    rsl_rl's (legged_gym's) learning rate from the measured KL. Differences from SB3 by default: observations
    and returns are standardized here as for TRPO (SB3 leaves that to ``VecNormalize``), and value clipping,
    when on, takes the larger of the clipped and unclipped losses (baselines, CleanRL, rsl_rl) where SB3
    takes the clipped one's.
    """

    policy_net: NetConfig = field(default_factory=NetConfig)
    """Shape of the Gaussian policy's mean network."""

    value_net: NetConfig = field(default_factory=NetConfig)
    """Shape of the state-value network V(s)."""

    gamma: float = 0.99
    """Discount factor, in [0, 1]."""

    gae_lambda: float = 0.95
    """GAE lambda (bias/variance trade-off of the advantage estimate), in [0, 1]."""

    clip_range: float = 0.2
    """epsilon of the clipped surrogate ``min(r A, clip(r, 1 - eps, 1 + eps) A)``, r = pi / pi_old; (0, 1]."""

    clip_range_vf: float = 0.0
    """Value clipping: the value loss is the larger of ``(V - R)^2`` and ``(V_old + clip(V - V_old, -c, c) -
    R)^2`` (in standardized units with ``normalize_values``); 0 disables it. In [0, 1e6]."""

    learning_rate: float = 3e-4
    """Adam learning rate of the policy and value networks together (the starting one for ``linear`` and
    ``adaptive``), in (0, 1]."""

    lr_schedule: str = "constant"
    """"constant"; "linear" (falls linearly from ``learning_rate`` to 0 over ``lr_decay_steps`` env steps,
    SB3's linear schedule); or "adaptive" (rsl_rl: before each minibatch step the mean KL(pi_old || pi) of
    the minibatch is measured; above 2 x ``desired_kl`` the rate is divided by 1.5, down to 1e-5, below
    ``desired_kl`` / 2 multiplied by 1.5, up to 1e-2)."""

    lr_decay_steps: int = 0
    """Env steps over which the ``linear`` schedule reaches 0 (usually ``train.total_steps``); required (> 0)
    with ``linear``, unused otherwise. In [0, 1e12]."""

    desired_kl: float = 0.01
    """Target mean KL of the ``adaptive`` schedule, in (0, 1]."""

    n_epochs: int = 10
    """Passes over the batch per update, in [1, 1000]."""

    minibatch_size: int = 64
    """Samples per gradient step (the batch is shuffled every epoch and cut into minibatches of this size;
    the last one may be smaller), in [1, 1e7]."""

    ent_coef: float = 0.0
    """Weight of the entropy bonus in the loss (the loss subtracts ``ent_coef`` x the policy's entropy),
    in [0, 1]."""

    vf_coef: float = 0.5
    """Weight of the value loss in the loss, in [0, 1000]."""

    max_grad_norm: float = 0.5
    """Clip the global norm of the gradient of all trainable parameters (policy and value) to this; 0
    disables it. In [0, 1e6]."""

    target_kl: float = 0.0
    """Stop the update's epochs at the first minibatch whose approximate KL, ``mean((r - 1) - log r)``,
    exceeds 1.5 x this, before its step (SB3's rule); 0 disables it. In [0, 1]."""

    adam_eps: float = 1e-5
    """Adam's epsilon (SB3 and CleanRL: 1e-5; torch's default 1e-8), in (0, 1]."""

    init_log_std: float = 0.0
    """Initial state-independent log standard deviation of the Gaussian policy, in [-5, 2]."""

    normalize_advantages: str = "minibatch"
    """Standardize the advantages over each "minibatch" (SB3, CleanRL), over the whole "batch" once (rsl_rl's
    default) or "none"."""

    normalize_observations: bool = True
    """Keep a running mean/std of observations and feed the networks standardized observations."""

    obs_clip: float = 10.0
    """Standardized observations are clipped to [-obs_clip, obs_clip], in (0, 1e6]."""

    normalize_values: bool = True
    """Fit the value network to standardized returns (running mean/std of the GAE return targets, updated
    with each batch before its epochs); predictions are de-standardized."""

    def __post_init__(self) -> None:
        for name in ("policy_net", "value_net"):
            object.__setattr__(self, name, _nested(name, getattr(self, name), NetConfig))
        check_range("gamma", self.gamma, 0.0, 1.0)
        check_range("gae_lambda", self.gae_lambda, 0.0, 1.0)
        check_range("clip_range", self.clip_range, 0.0, 1.0, low_open=True)
        check_range("clip_range_vf", self.clip_range_vf, 0.0, 1e6)
        check_range("learning_rate", self.learning_rate, 0.0, 1.0, low_open=True)
        check_choice("lr_schedule", self.lr_schedule, LR_SCHEDULES)
        check_int("lr_decay_steps", self.lr_decay_steps, 0, 1_000_000_000_000)
        if self.lr_schedule == "linear" and self.lr_decay_steps == 0:
            raise ValueError("lr_decay_steps: 0 is outside [1, 1e12], which lr_schedule 'linear' needs (the "
                             "env steps over which the rate falls to 0, usually train.total_steps)")
        check_range("desired_kl", self.desired_kl, 0.0, 1.0, low_open=True)
        check_int("n_epochs", self.n_epochs, 1, 1000)
        check_int("minibatch_size", self.minibatch_size, 1, 10_000_000)
        check_range("ent_coef", self.ent_coef, 0.0, 1.0)
        check_range("vf_coef", self.vf_coef, 0.0, 1000.0)
        check_range("max_grad_norm", self.max_grad_norm, 0.0, 1e6)
        check_range("target_kl", self.target_kl, 0.0, 1.0)
        check_range("adam_eps", self.adam_eps, 0.0, 1.0, low_open=True)
        check_range("init_log_std", self.init_log_std, -5.0, 2.0)
        check_choice("normalize_advantages", self.normalize_advantages, ADVANTAGE_NORMS)
        check_range("obs_clip", self.obs_clip, 0.0, 1e6, low_open=True)
        for name in ("normalize_observations", "normalize_values"):
            check_bool(name, getattr(self, name))


# --------------------------------------------------------------------------------------------
# DDPG
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class DDPGConfig:
    """Deep Deterministic Policy Gradient (Lillicrap et al. 2016, arXiv:1509.02971; Silver et al. 2014).

    Defaults follow Stable-Baselines3's DDPG (two hidden layers of 400/300 relu, Adam 1e-3, tau 0.005,
    batch 256, one gradient step per env step) so the Hopper benchmark compares like with like.
    """

    actor_net: NetConfig = field(
        default_factory=lambda: NetConfig(hidden_sizes=(400, 300), activation="relu", orthogonal_init=False)
    )
    """Shape of the deterministic actor mu(s) (tanh-bounded to the action box). A config mapping that names
    only some fields (e.g. ``{hidden_sizes: [64, 64]}``) keeps the relu / default init shown here for the
    rest (cluster.config.loader overlays a field's own default)."""

    critic_net: NetConfig = field(
        default_factory=lambda: NetConfig(hidden_sizes=(400, 300), activation="relu", orthogonal_init=False)
    )
    """Shape of the critic Q(s, a)."""

    critic_action_layer: int = 0
    """Hidden layer whose input receives the action (0: concatenated with the observation at the input;
    len(critic_net.hidden_sizes) - 1: the thesis/baselines layout). In [0, len(hidden_sizes) - 1]."""

    gamma: float = 0.99
    """Discount factor, in [0, 1]."""

    tau: float = 0.005
    """Polyak coefficient of the target networks: target <- tau * online + (1 - tau) * target; (0, 1]."""

    actor_lr: float = 1e-3
    """Adam learning rate of the actor, in (0, 1]."""

    critic_lr: float = 1e-3
    """Adam learning rate of the critic, in (0, 1]."""

    critic_weight_decay: float = 0.0
    """L2 weight decay of the critic's Adam (Lillicrap et al. used 1e-2), in [0, 1]."""

    batch_size: int = 256
    """Minibatch size of each gradient step, in [1, 1e6]."""

    buffer_size: int = 1_000_000
    """Replay ring-buffer capacity in transitions (per buffer), in [1, 1e8]."""

    learning_starts: int = 100
    """No gradient step before the buffers hold this many transitions (the collector should act
    uniformly at random or with exploration meanwhile), in [0, 1e8]."""

    utd_ratio: float = 1.0
    """Update-to-data ratio: gradient steps per transition added (fractions carry over between calls),
    in (0, 1000]."""

    policy_delay: int = 1
    """Actor and target networks are updated every ``policy_delay`` critic steps (1 = plain DDPG;
    2 = TD3's delayed updates, Fujimoto et al. 2018), in [1, 100]."""

    max_grad_norm: float = 0.0
    """Clip each network's gradient global norm to this; 0 disables clipping. In [0, 1e6]."""

    normalize_observations: bool = False
    """Feed the networks observations standardized by a running mean/std (updated from every batch
    added). Off by default, as in SB3's DDPG."""

    obs_clip: float = 10.0
    """Standardized observations are clipped to [-obs_clip, obs_clip], in (0, 1e6]."""

    exploration_buffer: str = "shared"
    """Where transitions flagged ``exploratory`` go: "shared" (one replay buffer for everything) or
    "separate" (PolyRL slides: their own buffer B^e, used only to train the critic; the actor and the
    rest of the critic batch come from B^d)."""

    exploration_batch_fraction: float = 0.5
    """With exploration_buffer="separate": fraction of each critic minibatch drawn from B^e (when it
    holds data), in [0, 1]."""

    matmul_dtype: str = "float32"
    """Precision of the networks' forward and backward passes in a gradient step: "float32" (default;
    equal to SB3's DDPG to float rounding) or "bfloat16" (opt-in: ``torch.autocast`` around the losses,
    so the matrix products run in bfloat16 while parameters, gradients, Adam moments, targets and the
    loss reduction stay float32). bfloat16 pays only on hardware with native bfloat16 matrix units (x86
    AMX / AVX512-BF16, recent GPUs): about 0.6-0.8x the float32 step time on the AMX CPU of
    benchmarks/results/learner_step.md, and slower than float32 where bfloat16 is emulated. It keeps
    about 3 significant digits in Q(s, a), so TD errors smaller than ~1% of |Q| are noise."""

    def __post_init__(self) -> None:
        for name in ("actor_net", "critic_net"):
            object.__setattr__(self, name, _nested(name, getattr(self, name), NetConfig))
        check_int("critic_action_layer", self.critic_action_layer, 0, len(self.critic_net.hidden_sizes) - 1)
        check_range("gamma", self.gamma, 0.0, 1.0)
        check_range("tau", self.tau, 0.0, 1.0, low_open=True)
        check_range("actor_lr", self.actor_lr, 0.0, 1.0, low_open=True)
        check_range("critic_lr", self.critic_lr, 0.0, 1.0, low_open=True)
        check_range("critic_weight_decay", self.critic_weight_decay, 0.0, 1.0)
        check_int("batch_size", self.batch_size, 1, 1_000_000)
        check_int("buffer_size", self.buffer_size, 1, 100_000_000)
        check_int("learning_starts", self.learning_starts, 0, 100_000_000)
        check_range("utd_ratio", self.utd_ratio, 0.0, 1000.0, low_open=True)
        check_int("policy_delay", self.policy_delay, 1, 100)
        check_range("max_grad_norm", self.max_grad_norm, 0.0, 1e6)
        check_range("obs_clip", self.obs_clip, 0.0, 1e6, low_open=True)
        check_choice("exploration_buffer", self.exploration_buffer, ("shared", "separate"))
        check_range("exploration_batch_fraction", self.exploration_batch_fraction, 0.0, 1.0)
        check_bool("normalize_observations", self.normalize_observations)
        check_choice("matmul_dtype", self.matmul_dtype, ("float32", "bfloat16"))


# --------------------------------------------------------------------------------------------
# exploration: one config per kind, nested in ExplorationConfig
# --------------------------------------------------------------------------------------------

EXPLORATION_KINDS = ("none", "gaussian", "ou", "polyrl")


@dataclass(frozen=True)
class GaussianNoiseConfig:
    """Independent Gaussian action noise (:class:`algos.exploration.GaussianExploration`), in normalized
    action units (the box mapped to [-1, 1]^A)."""

    sigma: float = 0.1
    """Std of the Gaussian action noise, in [0, 10]."""

    def __post_init__(self) -> None:
        check_range("sigma", self.sigma, 0.0, 10.0)


@dataclass(frozen=True)
class OUNoiseConfig:
    """Ornstein-Uhlenbeck action noise (Lillicrap et al. 2016; :class:`algos.exploration.OUExploration`),
    in normalized action units."""

    theta: float = 0.15
    """OU mean-reversion rate theta, in [0, 100]."""

    sigma: float = 0.2
    """OU diffusion sigma, in [0, 10]."""

    dt: float = 0.01
    """OU time step dt, in (0, 100], with theta * dt <= 1 (0.01: OpenAI baselines' and SB3's default)."""

    def __post_init__(self) -> None:
        check_range("theta", self.theta, 0.0, 100.0)
        check_range("sigma", self.sigma, 0.0, 10.0)
        check_range("dt", self.dt, 0.0, 100.0, low_open=True)
        if self.theta * self.dt > 1.0:
            raise ValueError(
                f"dt: theta * dt = {self.theta:g} * {self.dt:g} = {self.theta * self.dt:g} must be <= 1 "
                "(a larger Euler step over-corrects and, past 2, the noise grows without bound)"
            )


@dataclass(frozen=True)
class PolyRLConfig:
    """PolyRL's persistent action chains (Amin et al., ICML 2021; :class:`algos.polyrl.PolyRLExploration`),
    in normalized action units."""

    bond_length: float = 0.1
    """Bond length b = |H_e|: size of one step of the action chain, in (0, 2]."""

    persistence_length: float = 1.0
    """Persistence length L_p (same units as b); theta_bar = arccos(exp(-b / L_p)); in (0, 1e6]."""

    sigma: float = 0.05
    """Std (radians) of the bond angle theta ~ N(theta_bar, sigma), in [0, pi]."""

    compensate_sigma: bool = False
    """Choose theta_bar so that the realized E[cos theta] = cos(theta_bar) exp(-sigma^2/2) equals
    exp(-b / L_p) exactly (False: the paper's theta_bar = arccos(exp(-b / L_p)))."""

    epsilon: float = 0.9
    """Exploration factor epsilon of the radius-of-gyration bounds (1: only reject trajectories more
    compact than a random walk; small: demand the chain's full persistence), in (0, 1]."""

    min_check_states: int = 10
    """Visited states before the radius-of-gyration check starts, in [3, 1e6]."""

    on_exit: str = "policy"
    """When the chain's next action leaves the box: hand over to the "policy" (the slides end the exploration
    phase there), or "restart" a new chain at once (then the policy acts only after a radius-of-gyration
    exit or ``max_chain_length``, and the restart_* fields have almost no effect)."""

    start: str = "policy"
    """First action A_0 of a chain: the current "policy" action or "uniform" in the box."""

    start_prob: float = 1.0
    """Probability that an episode starts with a chain, in [0, 1]."""

    restart_prob: float = 0.05
    """epsilon_0: probability per policy-controlled step of starting a new chain, in [0, 1]."""

    restart_decay: float = 0.999
    """epsilon_n = max(restart_min, restart_prob * restart_decay^n), n = episodes that env has finished
    (0 during its first episode); (0, 1]."""

    restart_min: float = 0.0
    """Floor of epsilon_n, in [0, 1]."""

    max_chain_length: int = 0
    """Hand control back to the policy after this many bonds of a chain (its A_0 plus this many steps: L + 1
    exploratory actions); 0 = no limit. In [0, 1e6]."""

    def __post_init__(self) -> None:
        check_range("bond_length", self.bond_length, 0.0, 2.0, low_open=True)
        check_range("persistence_length", self.persistence_length, 0.0, 1e6, low_open=True)
        check_range("sigma", self.sigma, 0.0, math.pi)
        check_bool("compensate_sigma", self.compensate_sigma)
        check_range("epsilon", self.epsilon, 0.0, 1.0, low_open=True)
        check_int("min_check_states", self.min_check_states, 3, 1_000_000)
        check_choice("on_exit", self.on_exit, ("restart", "policy"))
        check_choice("start", self.start, ("policy", "uniform"))
        check_range("start_prob", self.start_prob, 0.0, 1.0)
        check_range("restart_prob", self.restart_prob, 0.0, 1.0)
        check_range("restart_decay", self.restart_decay, 0.0, 1.0, low_open=True)
        check_range("restart_min", self.restart_min, 0.0, 1.0)
        check_int("max_chain_length", self.max_chain_length, 0, 1_000_000)
        # Compensation solves cos(theta_bar) = exp(-b / L_p + sigma^2 / 2), which needs a cosine <= 1.
        ratio = self.bond_length / self.persistence_length
        if self.compensate_sigma and 0.5 * self.sigma**2 > ratio:
            raise ValueError(
                f"sigma: {self.sigma!r} is too large for compensate_sigma: need sigma^2 / 2 <= "
                f"bond_length / persistence_length = {ratio:.4g}"
            )


@dataclass(frozen=True)
class ExplorationConfig:
    """Exploration strategy of the rollout workers (:mod:`algos.exploration`).

    ``kind`` picks the strategy, and the section of the same name holds its parameters; the other
    sections have no effect (:meth:`unused_sections` names those set away from their defaults). All
    magnitudes are in *normalized* action units, the box mapped to [-1, 1]^A. In YAML::

        exploration: {kind: polyrl, warmup_steps: 0, polyrl: {bond_length: 0.2, restart_prob: 0.1}}
    """

    kind: str = "none"
    """One of "none", "gaussian", "ou" (Ornstein-Uhlenbeck, Lillicrap et al. 2016), "polyrl"
    (Amin et al., ICML 2021)."""

    warmup_steps: int = 0
    """Per worker, the first this many steps (calls, each for all its envs) act uniformly at random in the
    box (off-policy warm-up, like SB3's learning_starts phase), then ``kind`` takes over. In [0, 1e9]."""

    gaussian: GaussianNoiseConfig = field(default_factory=GaussianNoiseConfig)
    """Parameters of kind "gaussian"."""

    ou: OUNoiseConfig = field(default_factory=OUNoiseConfig)
    """Parameters of kind "ou"."""

    polyrl: PolyRLConfig = field(default_factory=PolyRLConfig)
    """Parameters of kind "polyrl"."""

    #: Flat keys of the former single-level section -> their place relative to the section, so that the
    #: loader can tell a user of an old config where each key went.
    RENAMED_KEYS: ClassVar[dict[str, str]] = {
        "gaussian_sigma": "gaussian.sigma",
        "ou_theta": "ou.theta",
        "ou_sigma": "ou.sigma",
        "ou_dt": "ou.dt",
        "polyrl_bond_length": "polyrl.bond_length",
        "polyrl_persistence_length": "polyrl.persistence_length",
        "polyrl_sigma": "polyrl.sigma",
        "polyrl_compensate_sigma": "polyrl.compensate_sigma",
        "polyrl_epsilon": "polyrl.epsilon",
        "polyrl_min_check_states": "polyrl.min_check_states",
        "polyrl_on_exit": "polyrl.on_exit",
        "polyrl_start": "polyrl.start",
        "polyrl_start_prob": "polyrl.start_prob",
        "polyrl_restart_prob": "polyrl.restart_prob",
        "polyrl_restart_decay": "polyrl.restart_decay",
        "polyrl_restart_min": "polyrl.restart_min",
        "polyrl_max_chain_length": "polyrl.max_chain_length",
    }

    #: The per-kind sections and their config classes, in declaration order.
    SECTIONS: ClassVar[dict[str, type]] = {
        "gaussian": GaussianNoiseConfig,
        "ou": OUNoiseConfig,
        "polyrl": PolyRLConfig,
    }

    def __post_init__(self) -> None:
        check_choice("kind", self.kind, EXPLORATION_KINDS)
        check_int("warmup_steps", self.warmup_steps, 0, 1_000_000_000)
        for name, cls in self.SECTIONS.items():
            object.__setattr__(self, name, _nested(name, getattr(self, name), cls))

    def unused_sections(self) -> list[str]:
        """Names of the per-kind sections other than ``kind``'s own whose values differ from their
        defaults: they have no effect (a saved config lists every section at its value, so sections
        left at their defaults do not count)."""
        return [name for name, cls in self.SECTIONS.items()
                if name != self.kind and getattr(self, name) != cls()]
