"""Worker-side policies: what a rollout worker needs to act, and nothing else.

A worker holds one of these (built from the config by ``Algo.worker_policy(...)``, or copied from a
learner by ``algo.make_policy()`` in a single-process script), receives ``algo.policy_weights()``
(a flat dict of NumPy arrays: cheap to ``ray.put``) through :meth:`load_weights`, and calls
:meth:`act` once per step for all its envs.

Weights dict layout (shared by both classes)::

    "actor/<name>"        every entry of the actor module's state_dict (parameters and buffers)
    "obs_norm/mean"       (D,) float64    } present only when the algorithm normalizes
    "obs_norm/var"        (D,) float64    } observations; the policy normalizes with exactly
    "obs_norm/count"      ()   float64    } these statistics

Both policies are deterministic functions of (weights, obs, their own generator): the Gaussian
policy draws its noise from a NumPy generator seeded at construction or through :meth:`seed`
(the collector seeds it with its own seed), never from global state.

Forward pass: a worker evaluates its policy once per env step on a handful of observations, where
torch's per-operator dispatch costs more than the arithmetic. When the actor's network is a plain
:class:`~algos.networks.MLP` with any of the configurable hidden activations, the policy therefore
keeps a NumPy copy of its layers (rebuilt by every :meth:`load_weights`) and evaluates that: the same
float32 affine maps and activations, equal to the torch module up to float32 rounding (tested). Any
other network (e.g. the residual head of transfer learning) runs through torch.
"""

from __future__ import annotations

import copy

import numpy as np
import torch
from torch import nn

from algos.networks import MLP, DeterministicActor, GaussianPolicy
from algos.normalizer import RunningMeanStd
from algos.transfer import TrunkResidual, residualize

ACTOR_PREFIX = "actor/"
NORM_PREFIX = "obs_norm/"


def module_weights(module: nn.Module, prefix: str) -> dict[str, np.ndarray]:
    """A module's state_dict as ``{prefix + name: numpy copy}``."""
    return {prefix + k: v.detach().cpu().numpy().copy() for k, v in module.state_dict().items()}


def load_module_weights(module: nn.Module, weights: dict[str, np.ndarray], prefix: str) -> None:
    """Inverse of :func:`module_weights`; every key of the module must be present (strict)."""
    sub = {
        k[len(prefix) :]: torch.as_tensor(np.asarray(v)) for k, v in weights.items() if k.startswith(prefix)
    }
    module.load_state_dict(sub, strict=True)


def make_weights(actor: nn.Module, obs_norm: RunningMeanStd | None) -> dict[str, np.ndarray]:
    """Build the weights dict (see module docstring) from an actor and an optional normalizer."""
    w = module_weights(actor, ACTOR_PREFIX)
    if obs_norm is not None:
        w.update({NORM_PREFIX + k: v for k, v in obs_norm.state_dict().items()})
    return w


class _PolicyBase:
    """Shared plumbing: a CPU copy of the actor, an optional normalizer, float32 no-grad forward."""

    def __init__(self, actor: nn.Module, obs_norm: RunningMeanStd | None, seed: int) -> None:
        self.actor = copy.deepcopy(actor).to("cpu").eval()
        for p in self.actor.parameters():
            p.requires_grad_(False)
        self.obs_norm = copy.deepcopy(obs_norm) if obs_norm is not None else None
        self.rng = np.random.default_rng(seed)
        self._layers: list[NumpyLayer] | None = None
        self._refresh()

    def _refresh(self) -> None:
        """Rebuild the NumPy copy of the network after the weights changed (see module docstring)."""
        self._layers = numpy_layers(getattr(self.actor, "net", None))

    def seed(self, seed: int | np.random.SeedSequence) -> None:
        """Reseed the noise generator (an int or a ``SeedSequence``; see ``algos.collector``)."""
        self.rng = np.random.default_rng(seed)

    def load_weights(self, weights: dict[str, np.ndarray]) -> None:
        """Load actor parameters and normalizer statistics from ``algo.policy_weights()``.

        When the learner's actor was residualized for transfer (``algos.transfer``: keys
        ``actor/net.head.*``) and this copy still has a plain MLP, the copy is residualized first,
        so a worker built from the config follows the learner's architecture.
        """
        if f"{ACTOR_PREFIX}net.head.weight" in weights and not isinstance(
            getattr(self.actor, "net", None), TrunkResidual
        ):
            self.actor.net = residualize(self.actor.net)
        load_module_weights(self.actor, weights, ACTOR_PREFIX)
        if self.obs_norm is not None:
            st = {k[len(NORM_PREFIX) :]: v for k, v in weights.items() if k.startswith(NORM_PREFIX)}
            if not st:
                raise ValueError(
                    "weights carry no obs_norm/* statistics but this policy normalizes observations"
                )
            self.obs_norm.load_state_dict(st)
        self._refresh()

    def _normalized(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float32)
        if obs.ndim != 2:
            raise ValueError(f"obs must have shape (N, D), got {obs.shape}")
        if self.obs_norm is not None:
            obs = self.obs_norm.normalize(obs)
        return obs

    def _prep(self, obs: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(self._normalized(obs))

    def _net_out(self, obs: np.ndarray) -> np.ndarray | None:
        """The network's (N, out) output via the NumPy copy, or None when there is none."""
        if self._layers is None:
            return None
        return run_numpy_layers(self._layers, self._normalized(obs))


class GaussianActorPolicy(_PolicyBase):
    """Stochastic policy for TRPO: a :class:`~algos.networks.GaussianPolicy` plus normalizer.

    Args:
        actor: Gaussian policy module (copied; the copy lives on the CPU).
        obs_norm: observation normalizer (copied) or None.
        action_low, action_high: (A,) box; executed actions are clipped into it. None: no clip.
        seed: noise generator seed.
    """

    def __init__(
        self,
        actor: GaussianPolicy,
        obs_norm: RunningMeanStd | None = None,
        action_low: np.ndarray | None = None,
        action_high: np.ndarray | None = None,
        seed: int = 0,
    ) -> None:
        super().__init__(actor, obs_norm, seed)
        self.action_low = None if action_low is None else np.asarray(action_low, np.float32)
        self.action_high = None if action_high is None else np.asarray(action_high, np.float32)

    def _refresh(self) -> None:
        super()._refresh()
        self._std = np.exp(self.actor.log_std.detach().cpu().numpy()).astype(np.float32)

    def sample(self, obs: np.ndarray, deterministic: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """(N, D) -> (executed (N, A) clipped to the box, raw (N, A) unclipped sample)."""
        mean = self._net_out(obs)
        if mean is not None:
            std = self._std
        else:
            with torch.inference_mode():
                mean_t, log_std = self.actor(self._prep(obs))
            mean, std = mean_t.numpy(), np.exp(log_std.numpy())
        if deterministic:
            raw = mean.astype(np.float32)
        else:
            raw = (mean + std * self.rng.standard_normal(mean.shape)).astype(np.float32)
        executed = raw if self.action_low is None else np.clip(raw, self.action_low, self.action_high)
        return executed.astype(np.float32), raw

    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        """(N, D) -> (N, A) actions inside the box (the mean when ``deterministic``)."""
        return self.sample(obs, deterministic)[0]


class DeterministicActorPolicy(_PolicyBase):
    """Deterministic policy for DDPG: a tanh-bounded :class:`~algos.networks.DeterministicActor`.

    Exploration noise is not added here; the collector's exploration object does that.
    ``deterministic`` is accepted for interface symmetry and ignored.
    """

    def __init__(
        self, actor: DeterministicActor, obs_norm: RunningMeanStd | None = None, seed: int = 0
    ) -> None:
        super().__init__(actor, obs_norm, seed)

    def sample(self, obs: np.ndarray, deterministic: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """(N, D) -> (action, action), both (N, A) inside the box."""
        a = self.act(obs)
        return a, a

    def _refresh(self) -> None:
        super()._refresh()
        self._center = self.actor.center.numpy().astype(np.float32)
        self._half_range = self.actor.half_range.numpy().astype(np.float32)

    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        """(N, D) -> (N, A) inside the box."""
        out = self._net_out(obs)
        if out is not None:
            return (self._center + self._half_range * np.tanh(out)).astype(np.float32)
        with torch.inference_mode():
            return self.actor(self._prep(obs)).numpy().astype(np.float32)


#: one layer of the NumPy forward pass: W^T (in, out), b (out,), (activation name, its parameter)
NumpyLayer = tuple[np.ndarray, np.ndarray, tuple[str, float]]


def _numpy_activation(act: nn.Module) -> tuple[str, float] | None:
    """``(name, parameter)`` of a hidden-layer nonlinearity the NumPy forward pass computes, else None."""
    if type(act) is nn.Tanh:
        return "tanh", 0.0
    if type(act) is nn.ReLU:
        return "relu", 0.0
    if type(act) is nn.ELU:
        return "elu", float(act.alpha)
    if type(act) is nn.LeakyReLU:
        return "leaky_relu", float(act.negative_slope)
    if type(act) is nn.SiLU:
        return "silu", 0.0
    return None


def numpy_layers(net: nn.Module | None) -> list[NumpyLayer] | None:
    """``[(W^T (in, out) float32, b (out,) float32, (activation, its parameter)), ...]`` of a plain
    :class:`~algos.networks.MLP` with the activations of :data:`algos.config.ACTIVATIONS` (the output layer
    has activation ``("", 0.0)``), else None."""
    if type(net) is not MLP:
        return None
    mods = list(net.trunk)
    if len(mods) % 2:
        return None
    layers = []
    for lin, act in zip(mods[0::2], mods[1::2], strict=True):
        activation = _numpy_activation(act)
        if type(lin) is not nn.Linear or activation is None:
            return None
        layers.append((lin, activation))
    layers.append((net.out, ("", 0.0)))
    out = []
    for lin, act in layers:
        w = np.ascontiguousarray(lin.weight.detach().cpu().numpy().T, dtype=np.float32)
        bias = lin.bias.detach().cpu().numpy() if lin.bias is not None else np.zeros(w.shape[1])
        b = np.asarray(bias, dtype=np.float32)
        out.append((w, b, act))
    return out


def run_numpy_layers(layers: list[NumpyLayer], x: np.ndarray) -> np.ndarray:
    """Evaluate :func:`numpy_layers` output on float32 (N, in) inputs."""
    for w, b, (act, param) in layers:
        x = x @ w
        x += b
        if act == "tanh":
            np.tanh(x, out=x)
        elif act == "relu":
            np.maximum(x, 0.0, out=x)
        elif act == "elu":  # x, or alpha (e^x - 1) below 0
            x = np.where(x > 0.0, x, np.float32(param) * np.expm1(np.minimum(x, 0.0)))
        elif act == "leaky_relu":
            x = np.where(x > 0.0, x, np.float32(param) * x)
        elif act == "silu":  # x sigmoid(x)
            x = x / (np.float32(1.0) + np.exp(-x))
    return x
