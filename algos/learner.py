"""What every learner-side algorithm here shares (TRPO and PPO through ``algos.actor_critic``, DDPG): the
checked constructor arguments, the observation normalizer, the two networks seen as :attr:`modules`, the
frozen-layer bookkeeping and the skeleton of a transfer. Each algorithm's maths stays in its own file.

:class:`ActorCriticLearner` implements the parts of :class:`algos.base.Algorithm` that read the same in
every algorithm: ``finish_update`` (nothing deferred), ``policy_weights``, ``load_pretrained``,
``frozen_parameters`` and ``state_io_sizes``. A subclass

* sets the class attributes of the protocol (``policy_root``, ``value_root``, ``net_fields``,
  ``on_policy``), :attr:`~ActorCriticLearner.config_class` and
  :attr:`~ActorCriticLearner.action_size_key`;
* keeps its two networks in the attributes that ``policy_root`` and ``value_root`` name (``self.pi`` /
  ``self.vf``, ``self.actor`` / ``self.critic``): :attr:`~ActorCriticLearner.modules` reads them there;
* builds its optimizer(s) over the trainable parameters in :meth:`~ActorCriticLearner._build_optimizer`
  and copies a pretrained state into its networks in
  :meth:`~ActorCriticLearner._load_pretrained_state`.

The config must have the fields ``normalize_observations`` and ``obs_clip``.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from typing import Any, ClassVar

import numpy as np
import torch
from torch import nn

from algos import transfer
from algos.normalizer import RunningMeanStd
from algos.policy import make_weights

__all__ = ["ActorCriticLearner", "norm_numpy", "obs_normalizer"]


class ActorCriticLearner:
    """A policy network and a value network (or critic) with an observation normalizer.

    Args:
        obs_dim, act_dim: D, A (integers >= 1).
        action_low, action_high: (A,) action box, kept as float32 :attr:`action_low` / :attr:`action_high`.
        config: an instance of :attr:`config_class` (None: its defaults).
        device: torch device of the networks ("cpu", "cuda").

    Attributes:
        obs_norm: running observation statistics (``algos.normalizer.RunningMeanStd``) when the config's
            ``normalize_observations``, else None.
        frozen: sorted names (relative to :attr:`modules`) of the frozen parameters, as the last
            :meth:`load_pretrained` or ``load_state_dict`` left them.
    """

    policy_root: ClassVar[str]
    value_root: ClassVar[str]
    net_fields: ClassVar[tuple[str, str]]
    on_policy: ClassVar[bool]
    #: the config dataclass the constructor accepts
    config_class: ClassVar[type]
    #: the entry of the policy network's state whose length is the action size
    action_size_key: ClassVar[str]

    def __init__(self, obs_dim: int, act_dim: int, action_low: np.ndarray, action_high: np.ndarray,
                 config: Any = None, device: str | torch.device = "cpu") -> None:
        cls = self.config_class
        self.config = cfg = config if config is not None else cls()
        if not isinstance(cfg, cls):
            raise ValueError(f"config must be a {cls.__name__}, got {type(cfg).__name__}")
        for name, v in (("obs_dim", obs_dim), ("act_dim", act_dim)):
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 1:
                raise ValueError(f"{name}={v!r} must be an integer >= 1")
        self.obs_dim, self.act_dim = int(obs_dim), int(act_dim)
        self.action_low = np.asarray(action_low, np.float32).reshape(-1)
        self.action_high = np.asarray(action_high, np.float32).reshape(-1)
        if self.action_low.shape != (self.act_dim,) or self.action_high.shape != (self.act_dim,):
            raise ValueError(f"action_low/action_high must have shape ({self.act_dim},), got "
                             f"{self.action_low.shape}, {self.action_high.shape}")
        self.device = torch.device(device)
        self.obs_norm = obs_normalizer(self.obs_dim, cfg)
        self.frozen: list[str] = []

    @property
    def modules(self) -> nn.ModuleDict:
        """``{policy_root: ..., value_root: ...}`` (``{"pi", "vf"}``, ``{"actor", "critic"}``): the namespace
        of transfer layer names ("pi.net.trunk", "critic.net.trunk.0")."""
        return nn.ModuleDict({root: getattr(self, root) for root in (self.policy_root, self.value_root)})

    def _build_optimizer(self) -> None:
        """(Re)build the optimizer(s) over the trainable parameters (after construction and transfer)."""
        raise NotImplementedError

    def finish_update(self) -> dict[str, float]:
        """Deferred work of the last update; ``{}`` (an algorithm with none keeps this)."""
        return {}

    def _norm_obs(self, obs: np.ndarray) -> torch.Tensor:
        """Raw observations -> float32 tensor on the device, standardized and clipped by :attr:`obs_norm`."""
        obs = np.asarray(obs, np.float32)
        if self.obs_norm is not None:
            obs = self.obs_norm.normalize(obs)
        return torch.as_tensor(obs, device=self.device)

    def _load_obs_norm(self, state: Mapping[str, Any]) -> None:
        """Copy ``state["obs_norm"]`` into :attr:`obs_norm`; nothing when either is None."""
        if self.obs_norm is not None and state.get("obs_norm") is not None:
            self.obs_norm.load_state_dict(norm_numpy(state["obs_norm"]))

    def policy_weights(self) -> dict[str, np.ndarray]:
        """Policy parameters and observation statistics as NumPy arrays (see :mod:`algos.policy`)."""
        return make_weights(getattr(self, self.policy_root), self.obs_norm)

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
        """Start from another run's policy (and value network / critic), freezing named layers (thesis 4.9).

        Args:
            source: a checkpoint file / run directory (read with ``torch.load(weights_only=True)``) or an
                already loaded state; the algorithm state (a dict with ``policy_root`` and ``value_root``
                keys) is found anywhere inside it.
            freeze: names relative to :attr:`modules` ("pi.net.trunk", "pi.log_std", "actor.net.trunk",
                "critic.net.trunk.0", ...), prefix match (:func:`algos.transfer.freeze`); nothing by default.
                Parameters frozen already stay frozen.
            residual: thesis 4.9 residual head, ``head([trunk(x), x])``, initialised to reproduce the
                pretrained network (which networks get one: :meth:`_load_pretrained_state`).
            load_critic: also copy the value network / critic (else it keeps its fresh initialisation).
            freeze_normalizer: keep the copied observation statistics fixed in this run, so that a frozen
                layer keeps computing the same features of an observation. Default: True when any layer
                is frozen.

        Returns:
            the sorted names of the frozen parameters; the optimizers are rebuilt over the others.

        Raises:
            ValueError: observation/action sizes differ (both named), a network's shapes differ from
                this config, or a layer name is unknown.
        """
        self.finish_update()
        src = transfer.find_algo_state(transfer.read_state(source), (self.policy_root, self.value_root))
        self._load_pretrained_state(src, residual, load_critic)
        self._set_frozen([*self.frozen_parameters(), *freeze])
        transfer.fix_normalizer(self.obs_norm, self.frozen, freeze_normalizer)
        self._build_optimizer()
        return list(self.frozen)

    def _load_pretrained_state(self, src: Mapping[str, Any], residual: bool, load_critic: bool) -> None:
        """Copy the pretrained networks (sizes checked first) and statistics of ``src``, adding residual
        heads when ``residual`` or when ``src`` has them."""
        raise NotImplementedError

    def _set_frozen(self, names: Iterable[str]) -> None:
        """Freeze exactly what ``names`` match, every other parameter trainable; :attr:`frozen` lists them."""
        for p in self.modules.parameters():
            p.requires_grad_(True)
        self.frozen = transfer.freeze(self.modules, list(names))

    def frozen_parameters(self) -> list[str]:
        """Full names (relative to :attr:`modules`) of the parameters no update changes."""
        return transfer.frozen_parameter_names(self.modules)

    @classmethod
    def state_io_sizes(cls, algo_state: Mapping[str, Any]) -> tuple[int, int]:
        """``(obs_dim, act_dim)`` of a saved ``state_dict``, read from its policy network's state."""
        return cls._policy_io_sizes(algo_state[cls.policy_root])

    @classmethod
    def _policy_io_sizes(cls, policy_state: Mapping[str, Any]) -> tuple[int, int]:
        """``(obs_dim, act_dim)`` of a policy network's state: its first Linear's input width and the length
        of its :attr:`action_size_key` entry."""
        obs_dim = transfer.input_size(policy_state, "net.trunk.0.")
        return obs_dim, int(np.asarray(policy_state[cls.action_size_key]).shape[0])


def obs_normalizer(obs_dim: int, config: Any) -> RunningMeanStd | None:
    """The observation statistics ``config`` asks for (``normalize_observations``, ``obs_clip``), or None."""
    return RunningMeanStd((obs_dim,), clip=config.obs_clip) if config.normalize_observations else None


def norm_numpy(state: Mapping[str, Any]) -> dict[str, np.ndarray]:
    """A normalizer state (tensors or arrays, as checkpoints hold them) as NumPy arrays."""
    return {k: v.numpy() if isinstance(v, torch.Tensor) else np.asarray(v) for k, v in state.items()}
