"""Rollout workers and the learner: plain classes, plus thin ``ray.remote`` shells.

The plain classes know nothing of Ray (they can be driven in one process, which is how the collection
benchmark measures its baseline, how ``cluster.runtime.backend.InlineBackend`` runs them and how the tests
exercise them without a cluster). The Ray shells (``cluster.runtime.backend.RayBackend.start_actor``, and
:func:`remote_worker_class` for tests and benchmarks that start a worker alone) add only placement and
restart policy. Neither class knows which algorithm it serves: the learner talks to it through
``algos.base.Algorithm``, the worker builds its policy through ``cluster.runtime.factory``.

Constructor arguments are small frozen dataclasses (``cluster.runtime.factory.WorkerSpec`` /
``LearnerSpec``): Ray restarts a dead actor by re-running its constructor with the same arguments, so nothing
that changes during training (weights, levels, exploration state) may live in them. After a restart the driver
sees a new :attr:`RolloutWorker.incarnation` in the next sample's metadata (or a ``RayActorError``) and
re-sends the current weights and levels before using the worker again.

Data that travels per call (see ``algos.storage.TransitionBatch`` for the batch layout):

============================  =============================================================================
``RolloutWorker.sample(T)``   ``(TransitionBatch with arrays (T, K, ...), meta dict)``; meta carries the
                              weight version used, the worker's incarnation token and pid, env steps
                              (``T * K``), finished-episode records (``curricula.base.EpisodeRecord``: the
                              collector's stats with the reset options as ``level`` and a run-wide
                              ``env_id``) and the unstable-reset delta.
``Learner.update(*b)``        batches from W workers are joined along the env axis into (T, W*K, ...);
                              returns the algorithm's metrics plus ``tags.UPDATE_TIME``.
``Learner.get_weights()``     ``(version, weights)``: weights is the algorithm's ``policy_weights()``
                              (actor parameters + observation-normalizer statistics, numpy arrays).
============================  =============================================================================
"""

from __future__ import annotations

import dataclasses
import os
import time
import uuid
from typing import Any

import numpy as np
import ray
import torch

from algos import seeding
from algos.collector import Collector, ResetOptionsRejected
from algos.exploration import make_exploration
from algos.storage import TransitionBatch
from cluster.errors import LevelRejectedError
from cluster.outputs import tags
from cluster.runtime.factory import (
    LearnerSpec,
    WorkerSpec,
    env_spaces,
    make_algorithm,
    make_worker_policy,
    resolve_device,
)
from cluster.runtime.perf import rss_bytes

#: ``num_returns`` for :meth:`RolloutWorker.sample` when called through Ray: the batch and the small meta dict
#: travel as separate objects, so the driver can read the meta without pulling the batch through itself and
#: hand the batch reference straight to the learner.
SAMPLE_NUM_RETURNS = 2


def concat_batches(batches):
    """Join TransitionBatches of equal T along the env axis: (T, N1, ..) + (T, N2, ..) -> (T, N1+N2, ..)."""
    batches = list(batches)
    return batches[0] if len(batches) == 1 else TransitionBatch.concatenate(batches)


class RolloutWorker:
    """K environments, a policy copy and per-env exploration around ``algos.collector.Collector``.

    Args:
        spec: :class:`WorkerSpec` (small; re-used verbatim when Ray restarts the actor).
        worker_index: i in ``0..W-1``; determines the seeds ``base_seed + i*K + k``.
    """

    def __init__(self, spec: WorkerSpec, worker_index: int):
        if worker_index < 0:
            raise ValueError(f"worker_index: {worker_index} is outside [0, inf)")
        # Workers run side by side on the cores; intra-op threads would only oversubscribe them.
        torch.set_num_threads(spec.torch_threads)
        os.environ.setdefault("OMP_NUM_THREADS", str(spec.torch_threads))
        self.spec = spec
        self.worker_index = worker_index
        #: A fresh token per process: a restarted actor reports a different one, which is how the driver
        #: notices a restart even when it happened between two calls.
        self.incarnation = uuid.uuid4().hex
        self.weights_version = -1
        self._levels: list[dict] | None = None
        self._reported_unstable = 0

        spaces = env_spaces(spec.env_id, spec.env_kwargs)
        self.obs_dim, self.act_dim, low, high = spaces
        seed = spec.base_seed + worker_index * spec.num_envs
        # the collector seeds the policy's noise generator (a stream of its own; algos/collector.py)
        self.policy = make_worker_policy(spec.algo, spec.algo_config, spaces, residual=spec.residual)
        self.exploration = None
        if spec.exploration_config is not None:
            # named streams of this worker's seed (algos/seeding.py), apart from its envs' seeds
            self.exploration = make_exploration(spec.exploration_config, spec.num_envs, low, high, seed=seed)
        self.collector = Collector([spec.env_factory] * spec.num_envs, self.policy,
                                   exploration=self.exploration, seed=seed)

    # -- handshake -----------------------------------------------------------------------------------------
    def get_pid(self) -> int:
        return os.getpid()

    def info(self) -> dict:
        """``{"pid", "incarnation", "weights_version", "levels", "worker_index", "num_envs", "hostname",
        "node_id"}``; ``node_id`` is the Ray node's (None outside Ray)."""
        return {
            "levels": self._levels,
            "pid": os.getpid(),
            "incarnation": self.incarnation,
            "weights_version": self.weights_version,
            "worker_index": self.worker_index,
            "num_envs": self.spec.num_envs,
            "hostname": os.uname().nodename,
            "node_id": ray_node_id(),
        }

    # -- driver -> worker ----------------------------------------------------------------------------------
    def set_weights(self, weights: dict, version: int) -> int:
        """Load policy weights (actor params + normalizer stats); returns the version now held."""
        # Ray hands over read-only zero-copy views of the stored object; torch wants writable arrays.
        self.collector.set_weights({k: np.array(v) for k, v in weights.items()})
        self.weights_version = int(version)
        return self.weights_version

    def set_levels(self, levels: list[dict] | dict | None) -> None:
        """Curriculum levels (env reset-options dicts), one per env or one for all; applied at next reset."""
        if isinstance(levels, list) and len(levels) != self.spec.num_envs:
            raise ValueError(
                f"set_levels: expected {self.spec.num_envs} level dicts (one per env), got {len(levels)}"
            )
        self._levels = levels
        self.collector.set_reset_options(levels)

    # -- work ----------------------------------------------------------------------------------------------
    def sample(self, num_steps: int):
        """Step every env ``num_steps`` times.

        Returns:
            ``(batch, meta)``: ``batch`` a TransitionBatch with arrays of shape (num_steps, K, ...);
            ``meta`` a small dict (see module docstring).
        """
        if num_steps < 1:
            raise ValueError(f"sample: num_steps must be >= 1, got {num_steps}")
        t0, cpu0 = time.perf_counter(), time.process_time()
        first_env = self.worker_index * self.spec.num_envs
        try:
            batch, episodes = self.collector.collect(num_steps)
        except ResetOptionsRejected as err:  # the options were this env's curriculum level
            raise LevelRejectedError(
                f"curriculum: {self.spec.env_id} rejected the level {err.options!r} of env "
                f"{first_env + err.env_index} (worker {self.worker_index}): {err.cause}") from None
        unstable_total = int(self.collector.unstable_resets)
        meta = {
            "worker_index": self.worker_index,
            "incarnation": self.incarnation,
            "pid": os.getpid(),
            "weights_version": self.weights_version,
            "steps": int(num_steps * self.spec.num_envs),
            "episodes": [_episode_record(e, first_env + int(e["env_index"])) for e in episodes],
            "unstable_resets": unstable_total - self._reported_unstable,
            "sample_time": time.perf_counter() - t0,
            "cpu_time": time.process_time() - cpu0,  # the process's CPU (cluster.runtime.perf): sampling, Ray
            "rss": rss_bytes(),
        }
        self._reported_unstable = unstable_total
        return batch, meta

    # -- checkpoint ----------------------------------------------------------------------------------------
    def get_state(self) -> dict:
        """Per-worker state worth checkpointing: the exploration chains (PolyRL/OU state and RNG) and the
        generators of the envs and of the policy's noise (``algos.collector.Collector.rng_state``)."""
        state: dict[str, Any] = {"worker_index": self.worker_index, "rng": self.collector.rng_state()}
        if self.exploration is not None:
            state["exploration"] = self.exploration.state_dict()
        return state

    def load_state(self, state: dict) -> dict[str, str]:
        """Restore :meth:`get_state` of the worker with the same index; returns what it skipped.

        The envs start new episodes from the restored generators (running episodes are not saved).
        A part that does not fit this worker (another env count or exploration kind: the config changed
        between the run and its resume) is skipped, and so is a part the state lacks (an older
        checkpoint): the worker keeps what its own seeds gave it. Returns ``{part: reason}`` for every
        skipped part (``"exploration"``, ``"rng"``), empty when everything was restored.
        """
        skipped: dict[str, str] = {}
        ex_state = state.get("exploration")
        if self.exploration is not None:
            if ex_state is None:
                skipped["exploration"] = "the checkpoint holds no exploration state"
            else:
                mine = self.exploration.state_dict()
                try:
                    self.exploration.load_state_dict(ex_state)  # checks kind and env count
                except (ValueError, KeyError, TypeError) as err:
                    self.exploration.load_state_dict(mine)  # undo a partial load
                    skipped["exploration"] = str(err)
        rng = state.get("rng")
        envs = rng.get("envs") if isinstance(rng, dict) else None
        if envs is None:
            skipped["rng"] = "the checkpoint holds no env generator states"
        elif len(envs) != self.spec.num_envs:
            skipped["rng"] = (f"checkpoint has generators for {len(envs)} envs, this worker has "
                              f"{self.spec.num_envs}")
        else:
            self.collector.load_rng_state(rng)
        return skipped

    def restore_after_restart(self, state: dict | None, restart: int, steps_since_state: int,
                              episodes_since_state: list[int] | None = None) -> dict[str, str]:
        """Bring a worker that Ray restarted (its constructor ran again) back to where the run is.

        Args:
            state: the driver's last :meth:`get_state` of this worker (its last checkpoint or resume), or
                None: exploration progress such as PolyRL's chain statistics comes back from it.
            restart: how many times this worker has been restarted (1 for the first restart).
            steps_since_state: env steps the worker delivered after ``state`` was taken (after the
                driver started, without a state): the uniform warm-up counts them as done, so it does not
                run again in the middle of training.
            episodes_since_state: per env, the episodes it finished after ``state`` was taken: PolyRL
                counts them as started, so its restart probability goes on decaying from where it was.

        Every generator (envs, policy noise, exploration) is then replaced by a fresh stream keyed by
        ``(worker index, restart)``, so the restarted worker does not replay numbers it already drew.
        Returns what :meth:`load_state` skipped.
        """
        skipped = self.load_state(state) if state else {}
        if self.exploration is not None:
            self.exploration.skip_calls(int(steps_since_state) // self.spec.num_envs)
            if episodes_since_state is not None:
                self.exploration.count_episodes(episodes_since_state)
        seq = seeding.stream(self.spec.base_seed, seeding.RESTART, self.worker_index, int(restart))
        own, explore = seq.spawn(2)
        self.collector.reseed(own)
        if self.exploration is not None:
            self.exploration.reseed(explore)
        return skipped

    def close(self) -> None:
        self.collector.close()


class Learner:
    """Holds the run's algorithm (``algos.base.Algorithm``) and a weight version, one more per update."""

    def __init__(self, spec: LearnerSpec):
        torch.set_num_threads(spec.torch_threads)
        self.spec = spec
        self.device = resolve_device(spec.device)
        self.algo = make_algorithm(spec, device=self.device)
        self.version = 0
        self.num_updates = 0
        #: metrics of a deferred fit that state_dict() had to finish early, for the next finish_update()
        self._finished: dict[str, float] = {}
        if spec.pretrained:
            self.load_pretrained(spec.pretrained, spec.freeze, spec.residual, spec.load_critic,
                                 spec.freeze_normalizer)

    def get_pid(self) -> int:
        return os.getpid()

    def get_device(self) -> str:
        return self.device

    def info(self) -> dict:
        """``{"pid", "device", "hostname", "node_id"}`` (``node_id``: the Ray node's, None outside Ray)."""
        return {"pid": os.getpid(), "device": self.device, "hostname": os.uname().nodename,
                "node_id": ray_node_id()}

    def prefetch(self, *batches) -> int:
        """Nothing, on batches that Ray has copied onto this actor's node to call it.

        Ray fetches the arguments of an actor call when the call arrives, even while an earlier call still
        runs. The driver sends every accepted batch of a worker on another node here as soon as it arrives
        (``cluster.runtime.pool.WorkerPool``), so that it is on this node before the update asks for it:
        the update does not wait for the transfer, and the batch outlives its worker's node. Returns how many
        came.
        """
        return len(batches)

    def load_pretrained(self, source, freeze=(), residual: bool = False,
                        load_critic: bool = True, freeze_normalizer: bool | None = None) -> list[str]:
        """Frozen-layer transfer (thesis 4.9): start from ``source`` and freeze the named layers.

        Args:
            source: a checkpoint path/run folder, or an already loaded algorithm state (what the driver
                sends: ``cluster.runtime.transfer.TransferSource.algo_state``).
            freeze, residual, load_critic, freeze_normalizer: see ``cluster.config.sections.TransferConfig``
                (``load_critic`` is its ``critic``).

        Returns the full names of the frozen parameters. Only before the first update.
        """
        if self.num_updates:
            raise RuntimeError("Learner.load_pretrained: the learner has already been updated")
        return self.algo.load_pretrained(source, freeze=list(freeze), residual=bool(residual),
                                         load_critic=bool(load_critic), freeze_normalizer=freeze_normalizer)

    def frozen_parameters(self) -> list[str]:
        """Sorted names of the parameters no update changes (empty without transfer)."""
        return sorted(self.algo.frozen_parameters())

    def update(self, *batches, defer: bool = False) -> dict[str, float]:
        """One algorithm update on the joined batches; returns its metrics plus ``tags.UPDATE_TIME``.

        ``defer``: leave deferrable work (TRPO's value fit) for :meth:`finish_update`, which the driver
        queues right after fetching the new weights, so that it runs while the workers collect.
        """
        cpu0 = time.process_time()
        batch = _writable(concat_batches(batches))
        t0 = time.perf_counter()
        metrics = self.algo.update(batch, defer=defer)
        elapsed = time.perf_counter() - t0
        self.version += 1
        self.num_updates += 1
        out = _numbers(metrics)
        out[tags.UPDATE_TIME] = elapsed
        out[tags.UPDATE_CPU] = time.process_time() - cpu0  # the batches' join included
        out[tags.LEARNER_RSS] = float(rss_bytes())
        return out

    def finish_update(self) -> dict[str, float]:
        """Finish the deferred part of the last update; its metrics plus ``tags.UPDATE_TIME`` (``{}`` when
        nothing was pending)."""
        out, self._finished = self._finished, {}
        t0, cpu0 = time.perf_counter(), time.process_time()
        metrics = self.algo.finish_update()
        if metrics:
            out.update(_numbers(metrics))
            out[tags.UPDATE_TIME] = out.get(tags.UPDATE_TIME, 0.0) + time.perf_counter() - t0
            out[tags.UPDATE_CPU] = out.get(tags.UPDATE_CPU, 0.0) + time.process_time() - cpu0
        return out

    def get_weights(self) -> tuple[int, dict]:
        """``(version, policy_weights)``; the driver ``ray.put``s the weights once per broadcast."""
        return self.version, self.algo.policy_weights()

    def state_dict(self, include_replay: bool = False) -> dict:
        """The algorithm's state (networks, optimizers, normalizer, counters, RNG) and the version;
        ``include_replay``: with the replay data of an algorithm that has some (large)."""
        # A checkpoint holds the finished update; its metrics still reach the driver's next finish_update.
        self._finished = self.finish_update()
        return {
            # CPU copies: the driver that receives this may have no GPU (a CUDA tensor would not unpickle
            # there), and a copy cannot change under the caller when the learner trains on
            "algo": _cpu_copy(self.algo.state_dict(include_replay=include_replay)),
            "version": self.version,
            "num_updates": self.num_updates,
            "torch_rng": torch.get_rng_state(),
        }

    def load_state_dict(self, state: dict) -> None:
        self.algo.load_state_dict(state["algo"])
        self.version = int(state.get("version", 0))
        self.num_updates = int(state.get("num_updates", 0))
        if state.get("torch_rng") is not None:
            torch.set_rng_state(state["torch_rng"])


def remote_worker_class(max_restarts: int = 3, num_cpus: float = 1.0):
    """``ray.remote`` shell of :class:`RolloutWorker` with restart policy.

    ``max_task_retries=0`` on purpose: Ray would otherwise silently re-run ``sample`` on the restarted,
    weightless actor. The driver instead catches the error, re-sends weights and levels, then re-submits.
    """
    return ray.remote(RolloutWorker).options(max_restarts=max_restarts, max_task_retries=0, num_cpus=num_cpus)


# ----------------------------------------------------------------------------------------------------------
def ray_node_id() -> str | None:
    """The Ray node this process runs on (hex id), or None when this process is not part of a Ray cluster."""
    return ray.get_runtime_context().get_node_id() if ray.is_initialized() else None


def _cpu_copy(obj):
    """``obj`` with every torch tensor inside (dicts, lists, tuples) replaced by a detached CPU copy."""
    if isinstance(obj, torch.Tensor):
        return obj.detach().to("cpu", copy=True)
    if isinstance(obj, dict):
        return {k: _cpu_copy(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return type(obj)(_cpu_copy(v) for v in obj)
    return obj


def _writable(batch):
    """The batch with writable copies of its read-only arrays.

    A batch that arrives through Ray is a zero-copy, read-only view of the object store; ``torch.as_tensor``
    on it warns "The given NumPy array is not writable" (and a write through the tensor would be undefined).
    Joined batches (several workers) are fresh arrays already and pass through without a copy.
    """
    if not dataclasses.is_dataclass(batch):
        return batch
    ro = {f.name: np.array(getattr(batch, f.name), copy=True) for f in dataclasses.fields(batch)
          if isinstance(getattr(batch, f.name), np.ndarray) and not getattr(batch, f.name).flags.writeable}
    return dataclasses.replace(batch, **ro) if ro else batch


def _is_number(v) -> bool:
    if isinstance(v, bool | int | float | np.integer | np.floating):
        return True
    return isinstance(v, np.ndarray) and v.size == 1


def _numbers(metrics: dict | None) -> dict[str, float]:
    """The numeric entries of an algorithm's metrics, as floats."""
    return {k: float(v) for k, v in dict(metrics or {}).items() if _is_number(v)}


def _episode_record(d: dict, env_id: int) -> dict:
    """A collector's episode-stat dict as the driver and the curricula read it
    (``curricula.base.EpisodeRecord``): numpy scalars turned into Python numbers (cheap to ship, safe to
    checkpoint), the ``reset_options`` the episode started with as its ``level``, and its env's
    run-wide ``env_id``."""
    out = {}
    for k, v in d.items():
        if isinstance(v, np.generic):
            v = v.item()
        out["level" if k == "reset_options" else k] = v
    out["env_id"] = env_id
    return out
