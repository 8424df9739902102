"""The sections of an experiment config: one frozen, documented dataclass per section.

Each field is documented by the string literal right under it (CleanRL style): that text is what
``docs/config.md`` shows (``cluster.config.reference`` reads it with :mod:`ast`). Values are checked in
``__post_init__`` with :mod:`algos.checks`; the messages start with the field name and the loader
(``cluster.config.typed``) puts the section in front: ``workers.num_workers: 0 is outside [1, 1024]``.

The sections owned by the algorithms (``algo`` and ``exploration``) are dataclasses of
:mod:`algos.config`; which algorithm config goes with which ``algo.name`` is said in
:mod:`cluster.config.registry`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

from algos.checks import check_choice, check_range
from algos.config import ExplorationConfig
from cluster.config import registry
from curricula.base import VALUE_KEY
from curricula.config import (
    FixedConfig,
    LearningProgressConfig,
    ScheduleConfig,
    TerrainLevelsConfig,
    ThresholdConfig,
)
from curricula.factory import KINDS as CURRICULUM_KINDS

__all__ = [
    "AlgoSection",
    "CheckpointConfig",
    "CurriculumConfig",
    "EnvConfig",
    "ExperimentConfig",
    "LoggingConfig",
    "TrainConfig",
    "TransferConfig",
    "WorkersConfig",
]


@dataclass(frozen=True)
class EnvConfig:
    """Which Gymnasium environment every worker builds, and how."""

    id: str = "climb/AntClimb-v0"
    """Gymnasium id passed to ``gymnasium.make``. ``climb/...`` ids are registered by ``import climb``
    (AntFlat, AntSteps, AntSlope, AntGroovedSlope, AntMultiSlope, AntPotholes, AntClimb); any other
    registered id (``Hopper-v5``, ``Ant-v5``) works too."""
    kwargs: dict[str, Any] = field(default_factory=dict)
    """Keyword arguments for ``gymnasium.make`` (e.g. ``{course: multi-slope, reward_mode: climb}``
    or ``{slope_deg: 9.0}``). Values must be plain YAML scalars, lists or mappings."""
    max_episode_steps: int | None = None
    """Time limit in env steps (truncation, not termination). ``null`` keeps the env's registered
    default (1000 for the Ant and Hopper ids)."""

    def __post_init__(self) -> None:
        if not self.id:
            raise ValueError("id: '' is empty; give a registered Gymnasium id such as climb/AntSlope-v0")
        if self.max_episode_steps is not None:
            check_range("max_episode_steps", self.max_episode_steps, 1, None)


@dataclass(frozen=True)
class AlgoSection:
    """The learning algorithm: its name plus the algorithm's own config dataclass.

    In YAML the section is flat: ``algo: {name: trpo, max_kl: 0.01, ...}``; every key other than
    ``name`` is a field of ``algos.config.TRPOConfig`` (``name: trpo``), ``algos.config.PPOConfig``
    (``name: ppo``) or ``algos.config.DDPGConfig`` (``name: ddpg``). ``config`` holds that built dataclass.
    """

    name: str = registry.DEFAULT
    """Algorithm: ``trpo`` or ``ppo`` (on-policy, synchronous driver) or ``ddpg`` (off-policy, asynchronous
    driver)."""
    config: Any = None
    """The built ``TRPOConfig``, ``PPOConfig`` or ``DDPGConfig`` (see algos/config.py for its documented
    fields); ``None`` means that class's defaults."""

    def __post_init__(self) -> None:
        check_choice("name", self.name, registry.ALGORITHMS)
        if self.config is None:
            object.__setattr__(self, "config", registry.entry(self.name).config_class())


@dataclass(frozen=True)
class WorkersConfig:
    """Rollout-worker actors: how many, how many envs each, and their resources."""

    num_workers: int = 2
    """Number of RolloutWorker actors (each one Ray process)."""
    envs_per_worker: int = 1
    """Environments stepped in lock-step inside each worker (K in the design); total envs =
    num_workers * envs_per_worker."""
    torch_threads: int = 1
    """``torch.set_num_threads`` inside each worker: the policy forward pass is tiny, more threads only
    fight the simulator for cores."""
    cpus_per_worker: float = 1.0
    """Ray CPU resource reserved per worker actor (fractional values let more workers share a core)."""
    max_restarts: int = 3
    """Ray ``max_restarts`` of each worker actor: a worker process that dies is restarted this many
    times (then the run fails). -1 means unlimited. A worker whose node is lost is restarted the same
    way, on a node that has room."""
    recovery_timeout_s: float = 30.0
    """How long the driver waits for a restarted worker to answer (its constructor builds its envs; a worker
    whose node is gone waits for room on another), logging the time left every 15 s. After that the run goes
    on with the other workers (fewer envs and steps per iteration, as many steps per env; said in the log
    and in ``workers/alive``) and takes the worker back once Ray has restarted it (when a node has room
    again); with no other worker left it stops with a checkpoint. In [1, 86400]."""
    placement: str = "spread"
    """Where Ray puts the worker actors: ``spread`` (Ray's ``SPREAD`` strategy: over all the nodes that
    have room, in turn) or ``default`` (Ray's default: the driver's node first, others when it is busy).
    The learner goes where its resources are: a GPU node with ``train.device: cuda``, else the driver's
    node when it has room (a worker node's loss then never takes the learner along)."""
    resources: dict[str, float] = field(default_factory=dict)
    """Custom Ray resources each worker actor requests besides its CPUs, e.g. ``{rollout: 1}`` to keep the
    workers on the nodes started with ``ray start --resources='{"rollout": 8}'``. The run is refused
    before any actor starts when the cluster's nodes cannot hold ``num_workers`` of them."""

    PLACEMENTS: ClassVar[tuple[str, ...]] = ("spread", "default")

    def __post_init__(self) -> None:
        check_range("num_workers", self.num_workers, 1, 1024)
        check_range("envs_per_worker", self.envs_per_worker, 1, 4096)
        check_range("torch_threads", self.torch_threads, 1, 256)
        check_range("cpus_per_worker", self.cpus_per_worker, 0.0, 256.0, low_open=True)
        check_range("max_restarts", self.max_restarts, -1, None)
        check_range("recovery_timeout_s", self.recovery_timeout_s, 1.0, 86400.0)
        check_choice("placement", self.placement, self.PLACEMENTS)
        for name, amount in self.resources.items():
            if not isinstance(name, str) or not name or name in ("CPU", "GPU", "memory"):
                raise ValueError(f"resources: {name!r} is not a custom resource name (CPUs come from "
                                 "cpus_per_worker; the learner alone takes a GPU)")
            check_range(f"resources.{name}", amount, 0.0, None, low_open=True)

    @property
    def num_envs(self) -> int:
        """Total number of environments over all workers."""
        return self.num_workers * self.envs_per_worker


@dataclass(frozen=True)
class TrainConfig:
    """Length of the run, batch sizes of the driver loops, seeding and the learner's device."""

    total_steps: int = 1_000_000
    """Environment steps (summed over all envs) after which training stops."""
    steps_per_iteration: int = 8192
    """Env steps per driver iteration, summed over all envs. TRPO: the on-policy batch of one update
    (split evenly over the envs, so it must be a multiple of workers.num_workers * envs_per_worker).
    DDPG: env steps between two logging/checkpoint iterations of the asynchronous loop."""
    seed: int = 0
    """Base seed. Env k of worker i is reset with ``seed + i * K + k`` (K = ``workers.envs_per_worker``);
    every other random stream (policy noise, exploration, the learner, evaluation) is a named stream of
    this seed (algos/seeding.py). No global random state."""
    chunk_steps: int = 64
    """DDPG only: steps per env a worker collects before handing a chunk to the learner."""
    weight_sync_every: int = 1
    """DDPG only: a worker pulls fresh actor weights every this many chunks."""
    device: str = "cpu"
    """Learner device: ``cpu`` or ``cuda`` (falls back to cpu with a warning when no GPU exists)."""
    learner_threads: int = 1
    """torch intra-op threads of the learner. 1 suits TRPO (workers use the cores); DDPG is learner-bound
    (one gradient step per env step), so a machine with a spare core should give it 2, and so may PPO with
    large networks (its workers wait during the update: 512-256-128 on 2 cores, 1.7 s -> 1.1-1.6 s). Only
    on a machine the run has to itself: with other work on the cores, threads wait for each other (the same
    update took 8-10 s with 2 threads beside a sweep)."""

    def __post_init__(self) -> None:
        check_range("total_steps", self.total_steps, 1, None)
        check_range("learner_threads", self.learner_threads, 1, 256)
        check_range("steps_per_iteration", self.steps_per_iteration, 1, None)
        check_range("seed", self.seed, 0, 2**31 - 1)
        check_range("chunk_steps", self.chunk_steps, 1, None)
        check_range("weight_sync_every", self.weight_sync_every, 1, None)
        check_choice("device", self.device, ("cpu", "cuda"))


@dataclass(frozen=True)
class CheckpointConfig:
    """When checkpoints are written and how many are kept (see cluster/outputs/checkpoint.py)."""

    every: int = 10
    """Write a checkpoint every this many driver iterations (0: only at the end and on Ctrl-C)."""
    every_minutes: float = 10.0
    """Also write one at the end of the first iteration that ends this many minutes of wall time after the
    last one (0: off): the most a lost learner, node or driver costs, whatever the iteration length."""
    keep: int = 3
    """Keep the newest this many checkpoints in run_dir/checkpoints; older ones are deleted."""
    save_replay_buffer: bool = False
    """DDPG only: also store the replay buffer (large: obs_dim * capacity * 8 bytes and more) so a
    resumed run continues with the same data."""

    def __post_init__(self) -> None:
        check_range("every", self.every, 0, None)
        check_range("every_minutes", self.every_minutes, 0.0, None)
        check_range("keep", self.keep, 1, None)


@dataclass(frozen=True)
class LoggingConfig:
    """Run folder and TensorBoard output."""

    logdir: str = "runs"
    """Parent folder of the run folders (``runs/<name>-<timestamp>/``); ``tensorboard --logdir runs``."""
    run_name: str | None = None
    """Run folder name; ``null`` uses ``<name>-<UTC timestamp>``."""
    video_every: int = 0
    """Record an evaluation video (mp4 in run_dir/videos plus a frame image in TensorBoard) every this
    many iterations; 0 disables videos."""
    video_steps: int = 500
    """Length in env steps of each evaluation video."""
    eval_every: int = 0
    """Every this many iterations, run ``eval_episodes`` deterministic episodes (no exploration) with the
    current weights at each of the curriculum's evaluation levels and write ``eval/*`` curves at that
    iteration's env step; 0 disables. The evaluation runs in a background thread of the driver, so
    training goes on."""
    eval_episodes: int = 5
    """Episodes per evaluation; episode e is reset with seed ``s + e``, where ``s`` is drawn from the named
    evaluation stream of ``train.seed`` (algos/seeding.py: far from every training env's seed). The seeds
    are the same every time, so successive evaluations compare the policies on the same start states."""

    def __post_init__(self) -> None:
        if not self.logdir:
            raise ValueError("logdir: '' is empty; give a folder such as runs")
        if self.run_name is not None and (not self.run_name or "/" in self.run_name):
            raise ValueError(f"run_name: {self.run_name!r} must be a non-empty name without '/'")
        check_range("video_every", self.video_every, 0, None)
        check_range("video_steps", self.video_steps, 1, None)
        check_range("eval_every", self.eval_every, 0, None)
        check_range("eval_episodes", self.eval_episodes, 1, 10_000)


@dataclass(frozen=True)
class CurriculumConfig:
    """Difficulty schedule: which curriculum the driver builds (curricula/), and one sub-section of
    parameters per kind (only ``kind``'s is used). A level is an env reset-options dict such as
    ``{slope_deg: 18.0}``; every level a curriculum can hand out is checked against the env before any
    actor starts.

    The kinds are those registered in ``curricula.factory.KINDS``; each has one typed field here, named
    after it, of its ``config_class`` (so that the reference documents it and the loader builds it).
    tests/cluster/test_config.py fails while the fields and the registered kinds differ."""

    RENAMED_KEYS: ClassVar[dict[str, str]] = {"options": "fixed.level", "params": "<kind> (one sub-section "
                                              "per kind, e.g. curriculum.threshold.window)"}

    kind: str = "fixed"
    """Curriculum kind: ``fixed`` (one level for every env), ``threshold`` (advance through a list of
    levels when a statistic reaches a threshold), ``terrain_levels`` (a level per env, promoted and
    demoted by its own episodes), ``schedule`` (levels by env step) or ``learning_progress`` (continuous
    levels where the learning progress is high, ALP-GMM)."""
    value_key: str = VALUE_KEY
    """The level option that ``curriculum/level_*`` curves, the per-level statistics and the progress bar
    show (a level without it counts as 0)."""
    fixed: FixedConfig = field(default_factory=FixedConfig)
    """Parameters of kind ``fixed``."""
    threshold: ThresholdConfig = field(default_factory=ThresholdConfig)
    """Parameters of kind ``threshold``."""
    terrain_levels: TerrainLevelsConfig = field(default_factory=TerrainLevelsConfig)
    """Parameters of kind ``terrain_levels``."""
    schedule: ScheduleConfig = field(default_factory=ScheduleConfig)
    """Parameters of kind ``schedule``."""
    learning_progress: LearningProgressConfig = field(default_factory=LearningProgressConfig)
    """Parameters of kind ``learning_progress``."""

    def __post_init__(self) -> None:
        check_choice("kind", self.kind, sorted(CURRICULUM_KINDS))
        if not isinstance(self.value_key, str) or not self.value_key:
            raise ValueError(f"value_key: {self.value_key!r} must be an option name such as slope_deg")

    @property
    def params(self) -> Any:
        """The config dataclass of ``kind``."""
        return getattr(self, self.kind)


@dataclass(frozen=True)
class TransferConfig:
    """Frozen-layer transfer from another run (thesis section 4.9; see :mod:`algos.transfer`).

    The thesis' last experiment started from the multi-slope policy (4.8), froze its initial layers
    ("we preserve the intermediate representation of the environment learned previously") and trained
    only an output part that sees both the frozen features and the raw observation (the residual
    head). Example (TRPO): ``transfer: {checkpoint: runs/multi_slope, freeze: [pi.net.trunk],
    residual: true}``.

    The fields are checked when the YAML is loaded (types, names' network prefixes); the checkpoint
    itself (exists, same algorithm, same observation/action sizes, layer names that exist, same hidden
    sizes) by :func:`check_transfer`, which ``climb train`` runs before Ray starts and the driver again
    before any actor starts. It is *not* read at YAML load time so that ``climb eval`` and ``--resume``
    of a transferred run do not need the source run any more (its weights live in the new checkpoints).
    """

    checkpoint: str | None = None
    """Source of the pretrained weights: another run's folder (its newest ``checkpoints/ckpt_*.pt``) or a
    checkpoint file written by ``cluster/outputs/checkpoint.py``, of the same algorithm and the same
    observation and action sizes. Relative paths are relative to the working directory. ``null``: no
    transfer."""
    freeze: tuple[str, ...] = ()
    """Layers whose parameters never change in this run, by name (prefix match). TRPO: ``pi.net.trunk``
    (all hidden layers of the policy), ``pi.net.trunk.0`` (its first Linear), ``pi.net.out``, ``pi.log_std``,
    ``vf.net.trunk``, ...; with ``residual`` the policy's output layer is ``pi.net.head``. DDPG:
    ``actor.net.trunk``, ``critic.net.trunk.0``, ... Unknown names fail, listing the available ones."""
    residual: bool = False
    """Thesis 4.9 residual input: the policy's output becomes ``head([trunk(obs), obs])`` (DDPG: actor and
    critic), initialised to reproduce the pretrained network exactly, so the trainable head also sees the
    raw (normalized) observation. Rollout workers build the same structure."""
    critic: bool = True
    """Also start the value function (TRPO) / critic (DDPG) from the checkpoint; ``false`` trains a fresh
    one (its layers cannot then be frozen)."""
    freeze_normalizer: bool | None = None
    """Keep the observation statistics copied from the checkpoint fixed during this run, so a frozen layer
    keeps computing the same features of an observation; ``false`` lets them adapt to the new course.
    ``null`` (default): fixed exactly when ``freeze`` freezes something. Stored in the run's checkpoints."""

    def __post_init__(self) -> None:
        if self.checkpoint is not None and not str(self.checkpoint).strip():
            raise ValueError("checkpoint: '' is empty; give a run folder or a ckpt_*.pt file, or null")
        if self.checkpoint is None and (self.freeze or self.residual):
            raise ValueError(
                f"freeze: {list(self.freeze)!r} / transfer.residual: {self.residual} need "
                "transfer.checkpoint (a run folder or ckpt_*.pt file to start from); it is null"
            )
        if self.checkpoint is None and self.freeze_normalizer is not None:
            raise ValueError(
                f"freeze_normalizer: {self.freeze_normalizer} needs transfer.checkpoint (the statistics "
                "come from it); it is null"
            )
        for i, name in enumerate(self.freeze):
            if not name or name.startswith(".") or name.endswith(".") or " " in name:
                raise ValueError(f"freeze[{i}]: {name!r} is not a layer name such as pi.net.trunk")
        if len(set(self.freeze)) != len(self.freeze):
            raise ValueError(f"freeze: {list(self.freeze)!r} names a layer twice")

    @property
    def enabled(self) -> bool:
        """Whether this run starts from a checkpoint."""
        return self.checkpoint is not None


@dataclass(frozen=True)
class ExperimentConfig:
    """The whole experiment. ``algo`` and ``exploration`` hold dataclasses from :mod:`algos.config`."""

    name: str = "experiment"
    """Experiment name (run folder prefix and TensorBoard text)."""
    env: EnvConfig = field(default_factory=EnvConfig)
    """Environment section."""
    algo: AlgoSection = field(default_factory=AlgoSection)
    """Algorithm section (``name`` plus TRPOConfig/PPOConfig/DDPGConfig fields)."""
    exploration: ExplorationConfig = field(default_factory=ExplorationConfig)
    """``algos.config.ExplorationConfig``: ``kind`` (``none``, ``gaussian``, ``ou`` or ``polyrl``) and one
    sub-section of parameters per kind."""
    workers: WorkersConfig = field(default_factory=WorkersConfig)
    """Rollout-worker section."""
    train: TrainConfig = field(default_factory=TrainConfig)
    """Training-loop section."""
    checkpoint: CheckpointConfig = field(default_factory=CheckpointConfig)
    """Checkpoint section."""
    logging: LoggingConfig = field(default_factory=LoggingConfig)
    """Logging section."""
    curriculum: CurriculumConfig = field(default_factory=CurriculumConfig)
    """Curriculum section."""
    transfer: TransferConfig = field(default_factory=TransferConfig)
    """Transfer section (start from another run's weights, freeze layers; off by default)."""

    @property
    def num_envs(self) -> int:
        """Total number of environments over all workers."""
        return self.workers.num_envs

    @property
    def steps_per_env(self) -> int:
        """The synchronous loop: steps each env collects per iteration (steps_per_iteration / num_envs)."""
        return self.train.steps_per_iteration // self.workers.num_envs


