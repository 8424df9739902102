"""Turning a config into objects: env factory and spaces, actor specs, algorithm, worker policy.

The one leaf module of cluster/ that builds things: the driver, the actors, transfer and evaluation
all build through here, so there is one env factory, one place that fills a :class:`LearnerSpec`
and one that builds a worker's policy copy. It imports no other cluster module but the registry,
the errors and the sections' types.

The specs are small frozen dataclasses because they are the actors' constructor arguments: Ray
restarts a dead actor by re-running its constructor with the same arguments, so nothing that changes
during training (weights, levels, exploration state) may live in them.
"""

from __future__ import annotations

import difflib
import json
import warnings
from dataclasses import dataclass, field
from typing import Any

import gymnasium
import numpy as np
import torch

import climb  # noqa: F401  (registers the climb/... ids in every process that builds an env)
from algos import seeding
from algos.base import Algorithm, WorkerPolicy
from algos.collector import whole_reset_options
from algos.exploration import make_exploration
from cluster.config import registry
from cluster.config.sections import EnvConfig, ExperimentConfig
from cluster.errors import ConfigError
from curricula.base import Curriculum
from curricula.factory import make_curriculum

__all__ = [
    "EnvFactory",
    "LearnerSpec",
    "WorkerSpec",
    "check_env",
    "check_levels",
    "check_spaces",
    "env_seed_base",
    "env_spaces",
    "learner_spec",
    "make_algorithm",
    "make_env",
    "make_run_curriculum",
    "make_worker_policy",
    "resolve_device",
    "worker_spec",
]


# -- environments ------------------------------------------------------------------------------------


@dataclass(frozen=True)
class EnvFactory:
    """A picklable ``gymnasium.make(env_id, max_episode_steps=..., **env_kwargs, **extra)``."""

    env_id: str
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    max_episode_steps: int | None = None

    def __call__(self, **extra: Any) -> gymnasium.Env:
        kwargs = {**self.env_kwargs, **extra}
        if self.max_episode_steps is not None:
            kwargs["max_episode_steps"] = self.max_episode_steps
        return gymnasium.make(self.env_id, **kwargs)


def make_env(env_cfg: EnvConfig, **extra: Any) -> gymnasium.Env:
    """One environment of the config's ``env`` section; ``extra`` (e.g. ``render_mode``) on top.

    Raises:
        ConfigError: ``env.id`` is not a registered id, or ``gymnasium.make`` rejects ``env.kwargs``.
    """
    # an id with a module prefix ("pkg.mod:Env-v0") is registered by importing that module, in make
    if ":" not in env_cfg.id and env_cfg.id not in gymnasium.envs.registry:
        close = difflib.get_close_matches(env_cfg.id, list(gymnasium.envs.registry), n=3)
        hint = f" (close: {', '.join(close)})" if close else ""
        raise ConfigError(f"env.id: {env_cfg.id!r} is not a registered Gymnasium id{hint}")
    try:
        return EnvFactory(env_cfg.id, dict(env_cfg.kwargs), env_cfg.max_episode_steps)(**extra)
    except (TypeError, ValueError) as err:
        raise ConfigError(f"env.kwargs: {env_cfg.id} rejected {env_cfg.kwargs!r}: {err}") from None


def env_spaces(env_id: str, env_kwargs: dict[str, Any]) -> tuple[int, int, np.ndarray, np.ndarray]:
    """``(obs_dim, act_dim, action_low, action_high)`` of an env, read from one throw-away instance: once
    per process for each env id and kwargs (the CLI's check, ``prepare``, a transfer and an evaluation ask
    for the same spaces; building a climb env compiles its MuJoCo model)."""
    key = (env_id, json.dumps(env_kwargs, sort_keys=True, default=repr))
    if key not in _SPACES:
        env = EnvFactory(env_id, dict(env_kwargs))()
        try:
            obs_dim = int(np.prod(env.observation_space.shape))
            low = np.asarray(env.action_space.low, dtype=np.float64).reshape(-1)
            high = np.asarray(env.action_space.high, dtype=np.float64).reshape(-1)
        finally:
            env.close()
        _SPACES[key] = (obs_dim, int(low.shape[0]), low, high)
    obs_dim, act_dim, low, high = _SPACES[key]
    return obs_dim, act_dim, low.copy(), high.copy()


#: env_spaces' answers in this process, by env id and kwargs
_SPACES: dict[tuple[str, str], tuple[int, int, np.ndarray, np.ndarray]] = {}


def make_run_curriculum(cfg: ExperimentConfig) -> Curriculum:
    """The run's curriculum: ``curriculum.kind`` with its sub-section, for all the run's envs."""
    c = cfg.curriculum
    try:
        return make_curriculum(c.kind, c.params, cfg.workers.num_envs, value_key=c.value_key,
                               seed=seeding.int_seed(cfg.train.seed, seeding.CURRICULUM))
    except ValueError as err:
        raise ConfigError(f"curriculum.{c.kind}: {err}") from None


def check_levels(cfg: ExperimentConfig, env: gymnasium.Env, curriculum: Curriculum) -> None:
    """Reset ``env`` at every level the curriculum can hand out; a level it refuses is a ConfigError
    naming the level and the env. Each level is applied whole, as the collector applies it (an option of
    an earlier level that this one lacks goes as None), so it is checked as the run will use it."""
    previous: set[str] = set()
    for level in curriculum.all_levels():
        try:
            env.reset(seed=cfg.train.seed, options=whole_reset_options(level, previous) or None)
            previous = set(level)
        except (TypeError, ValueError) as err:
            raise ConfigError(f"curriculum.{cfg.curriculum.kind}: {cfg.env.id} rejected the level {level!r}: "
                              f"{err}") from None


def check_env(cfg: ExperimentConfig) -> None:
    """Build one env of the config and reset it at every level of the curriculum, then close it; check
    that the exploration suits its action space (:func:`check_spaces`).

    Every run calls this in :func:`cluster.runtime.prepare.prepare`, before Ray starts (and ``climb sweep``
    and ``climb submit`` before they launch anything), so a misspelt env kwarg or reset option is a one-line
    :class:`ConfigError` instead of a traceback from inside an actor.
    """
    curriculum = make_run_curriculum(cfg)
    env = make_env(cfg.env)
    try:
        check_levels(cfg, env, curriculum)
    finally:
        env.close()
    check_spaces(cfg, env_spaces(cfg.env.id, dict(cfg.env.kwargs)))


def check_spaces(cfg: ExperimentConfig, spaces: tuple[int, int, np.ndarray, np.ndarray]) -> None:
    """The exploration strategy must suit the env's action box (PolyRL's chain turns in a plane, so it
    needs at least 2 dimensions): one throw-away strategy is built to find out."""
    _, act_dim, low, high = spaces
    try:
        make_exploration(cfg.exploration, 1, low, high)
    except ValueError as err:
        raise ConfigError(f"exploration.kind: {cfg.exploration.kind!r} does not fit the action space of "
                          f"{cfg.env.id} (a {act_dim}-dimensional box): {err}") from None


def env_seed_base(seed: int, resumes: int) -> int:
    """Seed of env 0 of worker 0 (env k of worker i: ``base + i * K + k``).

    ``train.seed`` itself for a fresh run; after the r-th resume a named stream of it, so that workers
    whose saved generators do not come back (another worker or env count) do not replay the first start.
    """
    return int(seed) if resumes == 0 else seeding.int_seed(seed, seeding.RESUME, resumes)


# -- actor specs ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class WorkerSpec:
    """Everything a rollout worker needs to build itself.

    Attributes:
        env_id: Gymnasium id, e.g. ``"climb/AntSlope-v0"`` or ``"Hopper-v5"``.
        env_kwargs: keyword arguments for ``gymnasium.make``.
        num_envs: K, the environments stepped in lock-step by one worker.
        base_seed: env k of worker i is seeded ``base_seed + i * K + k`` (see :func:`env_seed_base`).
        algo: ``algo.name`` of the run (``cluster.config.registry``); its class builds the worker's policy.
        algo_config: the algorithm's config dataclass (only its network description is used here).
        exploration_config: ``algos.config.ExplorationConfig`` or None (no exploration).
        max_episode_steps: optional time limit passed to ``gymnasium.make``.
        torch_threads: torch intra-op threads in the worker; 1 because workers are parallel already.
        residual: build the policy copy with the transfer's residual head, as the learner's policy has
            after ``transfer.residual``.
    """

    env_id: str
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    num_envs: int = 1
    base_seed: int = 0
    algo: str = registry.DEFAULT
    algo_config: Any = None
    exploration_config: Any = None
    max_episode_steps: int | None = None
    torch_threads: int = 1
    residual: bool = False

    def __post_init__(self) -> None:
        if self.num_envs < 1:
            raise ValueError(f"WorkerSpec.num_envs: {self.num_envs} is outside [1, inf)")
        if self.algo not in registry.ALGORITHMS:
            raise ValueError(f"WorkerSpec.algo: {self.algo!r} is not one of "
                             f"{', '.join(map(repr, registry.ALGORITHMS))}")
        if self.torch_threads < 1:
            raise ValueError(f"WorkerSpec.torch_threads: {self.torch_threads} is outside [1, inf)")
        if self.algo_config is None:
            object.__setattr__(self, "algo_config", registry.entry(self.algo).config_class())

    @property
    def env_factory(self) -> EnvFactory:
        return EnvFactory(self.env_id, dict(self.env_kwargs), self.max_episode_steps)


@dataclass(frozen=True)
class LearnerSpec:
    """What the learner needs to build the algorithm.

    Attributes:
        algo: ``algo.name`` (``cluster.config.registry``).
        algo_config: that algorithm's config dataclass.
        obs_dim, act_dim: flat observation / action sizes.
        action_low, action_high: action box bounds, tuples of length ``act_dim``.
        device: ``"cpu"`` or ``"cuda"``; ``"cuda"`` falls back to CPU with a warning when no GPU is visible.
        torch_threads: torch intra-op threads for the updates.
        seed: seeds the algorithm's network initialisation and its generators.
        pretrained: optional checkpoint path for frozen-layer transfer, read by the learner itself.
            The driver instead sends the source state with ``Learner.load_pretrained`` (the learner may
            run on a node that cannot see the path).
        freeze, residual, load_critic, freeze_normalizer: the transfer of ``pretrained`` (see
            ``cluster.config.sections.TransferConfig``; ``load_critic`` is its ``critic``).
    """

    algo: str
    algo_config: Any
    obs_dim: int
    act_dim: int
    action_low: tuple[float, ...]
    action_high: tuple[float, ...]
    device: str = "cpu"
    torch_threads: int = 1
    seed: int = 0
    pretrained: str | None = None
    freeze: tuple[str, ...] = ()
    residual: bool = False
    load_critic: bool = True
    freeze_normalizer: bool | None = None

    def __post_init__(self) -> None:
        if self.algo not in registry.ALGORITHMS:
            raise ValueError(f"LearnerSpec.algo: {self.algo!r} is not one of "
                             f"{', '.join(map(repr, registry.ALGORITHMS))}")
        if self.device not in ("cpu", "cuda"):
            raise ValueError(f"LearnerSpec.device: {self.device!r} is not one of 'cpu', 'cuda'")
        if len(self.action_low) != self.act_dim or len(self.action_high) != self.act_dim:
            raise ValueError(
                f"LearnerSpec.action_low/action_high must have act_dim={self.act_dim} entries, got "
                f"{len(self.action_low)} and {len(self.action_high)}"
            )


def learner_spec(cfg: ExperimentConfig, spaces: tuple[int, int, np.ndarray, np.ndarray],
                 **overrides: Any) -> LearnerSpec:
    """The learner spec of a run (``overrides``: fields to set otherwise, e.g. ``device="cpu"``)."""
    obs_dim, act_dim, low, high = spaces
    fields: dict[str, Any] = dict(
        algo=cfg.algo.name, algo_config=cfg.algo.config, obs_dim=obs_dim, act_dim=act_dim,
        action_low=tuple(float(x) for x in low), action_high=tuple(float(x) for x in high),
        device=cfg.train.device, seed=cfg.train.seed, torch_threads=cfg.train.learner_threads,
    )
    return LearnerSpec(**{**fields, **overrides})


def worker_spec(cfg: ExperimentConfig, resumes: int = 0, residual: bool = False) -> WorkerSpec:
    """The spec every rollout worker of a run is built from (worker i adds its index)."""
    return WorkerSpec(
        env_id=cfg.env.id,
        env_kwargs=dict(cfg.env.kwargs),
        num_envs=cfg.workers.envs_per_worker,
        base_seed=env_seed_base(cfg.train.seed, resumes),
        algo=cfg.algo.name,
        algo_config=cfg.algo.config,
        exploration_config=cfg.exploration,
        max_episode_steps=cfg.env.max_episode_steps,
        torch_threads=cfg.workers.torch_threads,
        residual=residual,
    )


# -- algorithm and policy --------------------------------------------------------------------------------


def resolve_device(requested: str) -> str:
    """``"cuda"`` when asked for and visible, else ``"cpu"`` (with a warning if CUDA was asked for)."""
    if requested == "cuda":
        if torch.cuda.is_available():
            return "cuda"
        warnings.warn("train.device='cuda' but no CUDA device is visible to the learner; using CPU",
                      stacklevel=2)
    return "cpu"


def make_algorithm(spec: LearnerSpec, device: str = "cpu") -> Algorithm:
    """The algorithm of ``spec.algo`` (``cluster.config.registry``), built on ``device``."""
    cls = registry.entry(spec.algo).algorithm_class
    low = np.asarray(spec.action_low, dtype=np.float32)
    high = np.asarray(spec.action_high, dtype=np.float32)
    return cls(spec.obs_dim, spec.act_dim, low, high, spec.algo_config, device=device, seed=spec.seed)


def make_worker_policy(algo: str, algo_config: Any, spaces: tuple[int, int, np.ndarray, np.ndarray],
                       residual: bool = False, seed: int = 0,
                       weights: dict[str, np.ndarray] | None = None) -> WorkerPolicy:
    """The rollout-side policy copy of algorithm ``algo`` (no value net, optimizers or replay).

    ``weights`` (``Algorithm.policy_weights()``) are loaded when given, as writable copies (Ray hands
    out read-only views); the copy is strict, so a structure that differs from the learner's fails.
    Weights with the transfer's residual head give the policy that head (``load_weights`` adds it).
    """
    obs_dim, act_dim, low, high = spaces
    cls = registry.entry(algo).algorithm_class
    policy = cls.worker_policy(obs_dim, act_dim, np.asarray(low, np.float32), np.asarray(high, np.float32),
                               algo_config, residual=residual, seed=seed)
    if weights is not None:
        policy.load_weights({k: np.array(v) for k, v in weights.items()})
    return policy
