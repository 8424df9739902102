"""Every TensorBoard tag name, defined once (design rule 4).

Namespaces follow CleanRL: ``charts/`` for episode outcomes, ``losses/`` for whatever the
algorithm's ``update()`` returns, plus ``perf/``, ``curriculum/``, ``workers/``, ``env/`` and
``eval/``. The x axis of every scalar is the total number of env steps so far (``global_step``), so
curves of runs with different worker counts line up, and a resumed run continues its curves.
"""

from __future__ import annotations

# Episode outcomes (means over the episodes that finished during the iteration).
EPISODIC_RETURN = "charts/episodic_return"
EPISODIC_LENGTH = "charts/episodic_length"
MAX_HEIGHT = "charts/max_height"
"""Highest torso height reached in the episode (m), the thesis' main climbing metric (section 4.8)."""
MAX_DISTANCE = "charts/max_distance"
"""Furthest progress along the course (m)."""
SUCCESS_RATE = "charts/success_rate"
"""Fraction of episodes that reached the top of the course."""
PROGRESS = "charts/progress"
"""Furthest distance reached as a fraction of the course from the spawn (climb envs), episode mean."""
EPISODES = "charts/episodes"
"""Cumulative number of finished episodes."""

# Curriculum (``curriculum.value_key`` of each env's level, e.g. the slope angle in degrees).
CURRICULUM_LEVEL_MEAN = "curriculum/level_mean"
"""Mean over the envs of their current level's value."""
CURRICULUM_LEVEL_MIN = "curriculum/level_min"
CURRICULUM_LEVEL_MAX = "curriculum/level_max"
CURRICULUM_HIGHEST_PASSED = "curriculum/highest_passed"
"""The highest level value at which a training episode has succeeded so far."""
CURRICULUM_PREFIX = "curriculum/"


def _level(level: float | str) -> str:
    return level if isinstance(level, str) else f"{level:g}"


def curriculum_success_tag(level: float | str) -> str:
    """Success rate of the last episodes at the level of this value or name (``curricula.base.level_names``:
    the value, and the options that tell two levels of one value apart): ``curriculum/success_rate/18``,
    ``curriculum/success_rate/36_groove_depth_0.2``."""
    return f"{CURRICULUM_PREFIX}success_rate/{_level(level)}"


def curriculum_first_passed_tag(level: float | str) -> str:
    """Written once, when an episode at this level (value or name) first succeeds; its value is that env
    step."""
    return f"{CURRICULUM_PREFIX}first_passed_step/{_level(level)}"


def curriculum_metric_tag(name: str) -> str:
    """A curriculum kind's own metric (``Curriculum.metrics()``): ``curriculum/<name>``."""
    return CURRICULUM_PREFIX + name

# Speed.
ENV_STEPS_PER_SEC = "perf/env_steps_per_sec"
"""Env steps per wall-clock second over the iteration (collection and learning together)."""
LEARNER_UPDATE_SEC = "perf/learner_update_sec"
"""Wall-clock seconds of the learner's update() in the iteration."""
ITERATION_SEC = "perf/iteration_sec"
"""Wall-clock seconds of the whole driver iteration."""

# What explains the speed (cluster.runtime.perf): the parts of an iteration, CPU shares, the host, memory.
COLLECT_SEC = "perf/collect_sec"
"""Wall seconds from sending the weights to the last accepted batch (on-policy loop)."""
SAMPLE_SEC = "perf/sample_sec"
"""The slowest worker's own seconds in ``sample`` (``perf/collect_sec`` minus this: Ray and waiting)."""
LEARNER_STEP_SEC = "perf/learner_step_sec"
"""Wall seconds the driver blocked on the learner's update (on-policy loop; transfer of the batches
included)."""
VALUE_FIT_SEC = "perf/value_fit_sec"
"""Learner seconds of the previous update's deferred work (TRPO's value fit), overlapped with collection."""
LOGGING_SEC = "perf/logging_sec"
"""Driver seconds spent writing the iteration's scalars (curriculum and TensorBoard included)."""
CHECKPOINT_SEC = "perf/checkpoint_sec"
"""Driver seconds of the iteration's checkpoint (0 when none was due)."""
EVAL_START_SEC = "perf/eval_start_sec"
"""Driver seconds spent starting evaluations and videos and writing finished ones (the jobs themselves run
in a background thread)."""
EVAL_SEC = "perf/eval_sec"
"""Wall seconds of an evaluation job (written at the step it started, once it has finished)."""
EVAL_CPU_SEC = "perf/eval_cpu_sec"
"""CPU seconds of that job's thread."""
EVAL_CPU_SHARE = "perf/eval_cpu_share"
"""Evaluations' (and videos') CPU seconds so far over all the run's CPU seconds counted so far (workers,
learner, evaluations), written with each evaluation at the step it started."""
LEARNER_CPU_SHARE = "perf/learner_cpu_share"
"""The learner's CPU seconds over the learner's and workers' in the iteration."""
WORKER_CPU_SEC = "perf/worker_cpu_sec"
"""CPU seconds of all the workers' processes during their samples of the iteration."""
LEARNER_CPU_SEC = "perf/learner_cpu_sec"
"""CPU seconds of the learner's process in its update and the overlapped deferred work."""
HOST_LOAD = "perf/host_load1"
"""The driver's host: 1-minute load average (``/proc/loadavg``)."""
HOST_BUSY = "perf/host_busy"
"""The driver's host: share of all its CPUs' time busy over the iteration (``/proc/stat``), [0, 1]."""
HOST_STEAL = "perf/host_steal"
"""The driver's host: share of all its CPUs' time stolen by the hypervisor over the iteration, [0, 1]."""
DRIVER_RSS_MB = "perf/driver_rss_mb"
"""Resident memory of the driver process (MiB)."""
WORKER_RSS_MB = "perf/worker_rss_mb"
"""Resident memory of the largest rollout-worker process (MiB)."""
LEARNER_RSS_MB = "perf/learner_rss_mb"
"""Resident memory of the learner process (MiB)."""

# Fault tolerance.
WORKERS_ALIVE = "workers/alive"
"""Rollout workers that answered in this iteration."""
WORKERS_RESTARTS = "workers/restarts"
"""Cumulative number of rollout-worker restarts (Ray ``max_restarts``) seen by the driver."""
ENV_UNSTABLE_RESETS = "env/unstable_resets"
"""Cumulative number of env resets caused by non-finite physics (info["unstable"])."""

# Evaluation (``logging.eval_every``: deterministic episodes with the current weights, in the driver).
EVAL_RETURN = "eval/episodic_return"
"""Mean return of the evaluation episodes (policy mean / deterministic actor, no exploration)."""
EVAL_LENGTH = "eval/episodic_length"
EVAL_MAX_HEIGHT = "eval/max_height"
EVAL_MAX_DISTANCE = "eval/max_distance"
EVAL_PROGRESS = "eval/progress"
EVAL_SUCCESS_RATE = "eval/success_rate"
"""Fraction of evaluation episodes that reached the top (written only for envs that report success)."""
EVAL_MAX_LEVEL_CLIMBED = "eval/max_level_climbed"
"""The highest evaluated level value at which at least half of the evaluation episodes succeeded."""


def eval_level_tag(stat: str, level: float | str) -> str:
    """An evaluation statistic at one of the curriculum's evaluation levels, by value or name (as
    :func:`curriculum_success_tag`): ``eval/success_rate/36``."""
    return f"{EVAL_STAT_TAGS[stat]}/{_level(level)}"


EVAL_STAT_TAGS: dict[str, str] = {
    "return": EVAL_RETURN,
    "length": EVAL_LENGTH,
    "max_height": EVAL_MAX_HEIGHT,
    "max_distance": EVAL_MAX_DISTANCE,
    "progress": EVAL_PROGRESS,
    "success": EVAL_SUCCESS_RATE,
}
"""Evaluation episode-stat key (cluster.runtime.evaluate.run_episodes) -> tag of its mean."""
EVAL_VIDEO_FRAME = "eval/video_frame"
"""A still frame of the latest evaluation video (the mp4 itself is written to run_dir/videos)."""
EVAL_VIDEO_PATH = "eval/video_path"
"""The path of that mp4 (TensorBoard's TEXT tab)."""

#: The metrics of a run's row in TensorBoard's HParams dashboard (read from its own curves).
HPARAMS_METRICS = (EVAL_MAX_LEVEL_CLIMBED, CURRICULUM_HIGHEST_PASSED, CURRICULUM_LEVEL_MEAN,
                   EVAL_SUCCESS_RATE, EVAL_RETURN, EPISODIC_RETURN, ENV_STEPS_PER_SEC)

# Text.
CONFIG_TEXT = "config"
"""The experiment config as YAML text (TensorBoard's TEXT tab)."""

# What the algorithm's update() returns.
LOSSES_PREFIX = "losses/"
LEARNER_PREFIX = "learner/"
LEARNER_COUNTERS = frozenset({"buffer_size", "exploration_buffer_size", "grad_steps", "value_epochs"})
"""Metrics of ``update()`` that count things rather than measure learning: logged under ``learner/``."""
UPDATE_CPU = "learner/update_cpu"
"""Key of the learner process's CPU seconds in that dict (``perf/learner_cpu_sec``)."""
LEARNER_RSS = "learner/rss"
"""Key of the learner process's resident bytes in the dict ``update()`` returns (``perf/learner_rss_mb``)."""
UPDATE_TIME = "learner/update_time"
"""Key of the learner's seconds in the metrics dict a ``Learner`` call returns; the driver takes it out
and logs the iteration's total as ``perf/learner_update_sec``."""


def loss_tag(metric: str) -> str:
    """Tag of one algorithm metric returned by ``update()``: ``"kl"`` -> ``"losses/kl"``."""
    if not isinstance(metric, str) or not metric:
        raise ValueError(f"metric: {metric!r} must be a non-empty string")
    return metric if metric.startswith(LOSSES_PREFIX) else LOSSES_PREFIX + metric


def metric_tag(metric: str) -> str:
    """Tag of one ``update()`` metric: a counter (:data:`LEARNER_COUNTERS`) under ``learner/``, the rest
    under ``losses/`` (``"kl"`` -> ``"losses/kl"``, ``"buffer_size"`` -> ``"learner/buffer_size"``)."""
    return LEARNER_PREFIX + metric if metric in LEARNER_COUNTERS else loss_tag(metric)


SCALAR_TAGS: tuple[str, ...] = (
    EPISODIC_RETURN,
    EPISODIC_LENGTH,
    MAX_HEIGHT,
    MAX_DISTANCE,
    SUCCESS_RATE,
    PROGRESS,
    EPISODES,
    CURRICULUM_LEVEL_MEAN,
    CURRICULUM_LEVEL_MIN,
    CURRICULUM_LEVEL_MAX,
    ENV_STEPS_PER_SEC,
    LEARNER_UPDATE_SEC,
    ITERATION_SEC,
    WORKERS_ALIVE,
    WORKERS_RESTARTS,
    ENV_UNSTABLE_RESETS,
)
"""Scalar tags the training driver writes every iteration (``losses/*`` come on top)."""

EPISODE_STAT_TAGS: dict[str, str] = {
    "return": EPISODIC_RETURN,
    "length": EPISODIC_LENGTH,
    "max_height": MAX_HEIGHT,
    "max_distance": MAX_DISTANCE,
    "progress": PROGRESS,
    "success": SUCCESS_RATE,
}
"""Episode-stat key (algos.collector) -> tag of its per-iteration mean."""
