"""Transfer learning with frozen layers and a residual observation input (thesis section 4.9).

The thesis' final experiment starts from a policy trained on an easier course, freezes its
initial layers ("we preserve the intermediate representation of the environment learned
previously") and trains only the output part, which receives *both* the frozen trunk's features
and the direct observation ("similar to residual learning ... the trainable part of the network
gets a combined input of both the learned representation of pre-trained model, and also the
direct observations from the environment").

Pieces (generic over modules, used by TRPO here and by DDPG's actor/critic in ``algos.ddpg``):

* :class:`TrunkResidual` - ``y = head([trunk(x), x])``.
* :func:`residualize` - turn an :class:`~algos.networks.MLP` ``out(trunk(x))`` into a
  ``TrunkResidual`` that reuses the trunk and whose head starts as the old output layer on the
  feature part and zero on the observation part, so the transferred network initially computes
  *exactly* the pretrained function; learning then departs from it.
* :func:`freeze` - ``requires_grad = False`` for named parameters/layers (prefix match on
  ``named_parameters()``); unknown names raise ValueError listing the available layers.
  Algorithms must build their optimizers (and TRPO its flat parameter vector for the
  Fisher-vector product / conjugate gradient) from :func:`trainable_parameters` only, so frozen
  parameters never change: not through gradients, not through Adam's weight decay or momentum.
* :func:`find_algo_state` / :func:`read_state` - read another run's state from a checkpoint file
  (``torch.load(weights_only=True)``) or an already loaded dict, unwrapping containers such as
  ``{"learner": {"algo": {...}}}`` and NumPy-array tags, without importing ``cluster``.
* :func:`check_io_sizes` - mismatched observation/action sizes raise ValueError naming both.

How DDPG uses this (``algos.ddpg``): given the actor ``DeterministicActor(net=MLP)`` and the
critic ``QCritic(net=MLP)`` registered as ``{"actor": ..., "critic": ...}``, load the pretrained
state dicts, optionally ``actor.net = residualize(actor.net)`` (and the same for ``critic.net``,
whose input is ``[obs_features, action]``), ``freeze(modules, ["actor.net.trunk", ...])``, copy
the result into the target networks and rebuild both optimizers from ``trainable_parameters``.
Polyak updates of frozen parameters are a no-op because target and online copies are equal.

Layer names for ``freeze``: see :mod:`algos.networks` ("net.trunk.0" is the first hidden Linear,
"net.trunk" the whole hidden stack, "net.out" the output layer; after :func:`residualize`,
"net.trunk" and "net.head").
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from algos.networks import MLP


class TrunkResidual(nn.Module):
    """``head(concat(trunk(x), x))``: trunk features plus the raw (normalized) input.

    Args:
        trunk: module (B, in_dim) -> (B, trunk_dim), typically frozen.
        head: module (B, trunk_dim + in_dim) -> (B, out).
        in_dim, trunk_dim: sizes, checked on the first call.
    """

    def __init__(self, trunk: nn.Module, head: nn.Module, in_dim: int, trunk_dim: int) -> None:
        super().__init__()
        self.trunk = trunk
        self.head = head
        self.in_dim = int(in_dim)
        self.trunk_dim = int(trunk_dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, in_dim) -> (B, out)."""
        return self.head(torch.cat([self.trunk(x), x], dim=-1))


def residualize(mlp: MLP | TrunkResidual) -> TrunkResidual:
    """Wrap an MLP's trunk with a residual linear head initialised to reproduce the MLP.

    ``head.weight = [W_out, 0]`` and ``head.bias = b_out``, so ``residualize(m)(x) == m(x)``
    before any training. Idempotent on an existing :class:`TrunkResidual`.
    """
    if isinstance(mlp, TrunkResidual):
        return mlp
    if not isinstance(mlp, MLP):
        raise ValueError(f"residualize expects an algos.networks.MLP, got {type(mlp).__name__}")
    head = nn.Linear(mlp.feature_dim + mlp.in_dim, mlp.out_dim)
    with torch.no_grad():
        head.weight.zero_()
        head.weight[:, : mlp.feature_dim].copy_(mlp.out.weight)
        head.bias.copy_(mlp.out.bias)
    head.to(mlp.out.weight.device)
    return TrunkResidual(mlp.trunk, head, mlp.in_dim, mlp.feature_dim)


def is_residual_state(state: Mapping[str, Any], prefix: str = "net.") -> bool:
    """Whether a module state_dict comes from a residualized network (has ``<prefix>head.weight``)."""
    return f"{prefix}head.weight" in state


def layer_names(module: nn.Module) -> list[str]:
    """Names of modules that own parameters directly, plus bare parameter names (e.g. log_std)."""
    names = []
    for name, sub in module.named_modules():
        if name and any(True for _ in sub.parameters(recurse=False)):
            names.append(name)
    for name, _ in module.named_parameters(recurse=False):
        names.append(name)
    return names


def freeze(module: nn.Module, names: Iterable[str]) -> list[str]:
    """Freeze every parameter whose name equals a given name or starts with ``name + "."``.

    Args:
        module: usually an ``nn.ModuleDict`` of an algorithm's networks, e.g.
            ``{"pi": policy, "vf": value}``, so names read "pi.net.trunk", "vf.net.trunk.0".
        names: layer/parameter names or prefixes.

    Returns:
        the full names of the parameters now frozen (sorted).

    Raises:
        ValueError: a name matches no parameter (the message lists the available layers).
    """
    params = dict(module.named_parameters())
    frozen: set[str] = set()
    for name in names:
        hits = [p for p in params if p == name or p.startswith(name + ".")]
        if not hits:
            raise ValueError(
                f"freeze: layer name {name!r} matches no parameter; available: {layer_names(module)}"
            )
        for p in hits:
            params[p].requires_grad_(False)
            frozen.add(p)
    return sorted(frozen)


def fix_normalizer(norm: Any, frozen: Iterable[str], requested: bool | None) -> None:
    """Set ``norm.frozen`` after a transfer: ``requested``, or (None) whether any parameter is frozen.

    A frozen layer keeps computing the same features of an observation only if its inputs stay
    normalized with the statistics it was trained with. ``norm`` may be None (no normalizer).
    """
    if norm is not None:
        norm.frozen = bool(list(frozen)) if requested is None else bool(requested)


def frozen_parameter_names(module: nn.Module) -> list[str]:
    """Names of parameters with ``requires_grad == False``."""
    return [n for n, p in module.named_parameters() if not p.requires_grad]


def trainable_parameters(module: nn.Module) -> list[nn.Parameter]:
    """Parameters with ``requires_grad == True`` (build optimizers and TRPO's flat vector from these)."""
    return [p for p in module.parameters() if p.requires_grad]


def check_io_sizes(what: str, pretrained_obs: int, obs: int, pretrained_act: int, act: int) -> None:
    """Raise ValueError naming both sizes when observation or action sizes differ."""
    if pretrained_obs != obs:
        raise ValueError(
            f"{what}: pretrained observation size {pretrained_obs} != this algorithm's observation size {obs}"
        )
    if pretrained_act != act:
        raise ValueError(
            f"{what}: pretrained action size {pretrained_act} != this algorithm's action size {act}"
        )


def input_size(state: Mapping[str, Any], prefix: str) -> int:
    """in_features of the first Linear below ``prefix`` in a module state_dict (e.g. "net.trunk.0.")."""
    key = f"{prefix}weight"
    if key not in state:
        raise ValueError(f"state has no {key!r}; keys: {sorted(state)[:12]}")
    return int(np.asarray(_as_numpy(state[key])).shape[1])


def _as_numpy(v: Any) -> Any:
    if isinstance(v, torch.Tensor):
        return v.detach().cpu().numpy()
    return v


def _unwrap(obj: Any) -> Any:
    """Undo container tags of checkpoint files: a one-key dict ``{"__tag__": tensor}`` -> ndarray."""
    if isinstance(obj, Mapping):
        if len(obj) == 1:
            ((k, v),) = obj.items()
            if isinstance(k, str) and k.startswith("__") and k.endswith("__") and isinstance(v, torch.Tensor):
                return v.numpy()
        return {k: _unwrap(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return type(obj)(_unwrap(v) for v in obj)
    return obj


def read_state(path_or_state: str | os.PathLike | Mapping[str, Any]) -> Mapping[str, Any]:
    """Load a state dict from a file (``torch.load(weights_only=True)``) or pass a dict through.

    A directory is searched for its newest ``checkpoints/ckpt_*.pt`` (the cluster layout) or
    ``ckpt_*.pt`` inside it.
    """
    if isinstance(path_or_state, Mapping):
        return _unwrap(path_or_state)
    path = Path(path_or_state)
    if path.is_dir():
        cands = sorted(path.glob("checkpoints/ckpt_*.pt")) or sorted(path.glob("ckpt_*.pt"))
        if not cands:
            raise ValueError(f"pretrained path {str(path)!r} is a directory without ckpt_*.pt checkpoints")
        path = cands[-1]
    if not path.is_file():
        raise ValueError(f"pretrained path {str(path)!r} does not exist")
    return _unwrap(torch.load(path, map_location="cpu", weights_only=True))


def find_algo_state(obj: Mapping[str, Any], required: tuple[str, ...]) -> Mapping[str, Any]:
    """Depth-first search for the first nested dict that has all ``required`` keys.

    E.g. ``required=("pi", "vf")`` finds a TRPO state inside ``{"learner": {"algo": {...}}}``.
    """
    stack = [obj]
    while stack:
        cur = stack.pop(0)
        if isinstance(cur, Mapping):
            if all(k in cur for k in required):
                return cur
            stack.extend(v for v in cur.values() if isinstance(v, Mapping))
    raise ValueError(f"no algorithm state with keys {required} found in the pretrained state")


def to_tensor_state(state: Mapping[str, Any]) -> dict[str, torch.Tensor]:
    """A module state_dict with NumPy values converted to tensors."""
    return {
        k: torch.as_tensor(np.asarray(v)) if not isinstance(v, torch.Tensor) else v for k, v in state.items()
    }
