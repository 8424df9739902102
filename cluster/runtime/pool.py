"""The rollout-worker actors as the driver sees them: submit, notice restarts, re-synchronise.

:class:`WorkerPool` holds the *current* weight reference and levels, so that any worker that comes back
from a restart can be brought up to date before its next sample. It reaches the actors through a
backend (``cluster.runtime.backend``: Ray, or in-process), and is the only place that handles their faults:

* a sample that raised ``RayActorError`` (the worker died): wait until Ray has restarted it, hand it
  back its last checkpointed state and what it delivered since (``RolloutWorker.restore_after_restart``),
  re-send weights and levels; the batch is dropped and the caller asks again;
* a sample from a new incarnation (it died and came back between two calls): the same;
* a sample taken with other weights than expected: re-send the weights, drop the batch.

A worker whose node is lost fails the same way (``RayActorError``) and Ray restarts it on a node that has
room (``workers.placement``: Ray's ``SPREAD`` strategy by default), so the same re-synchronisation covers
it. When no node has room, the restart stays pending: after ``workers.recovery_timeout_s`` the pool goes on
without that worker (it is *away*: :meth:`WorkerPool.active` leaves it out, so an iteration has fewer envs
and fewer steps, the same steps per env) and takes it back, re-synchronised, as soon as Ray has restarted
it (:meth:`WorkerPool.readmit_returned`, called by the loops before they submit). Only when no worker is
left does the run stop (``WorkersLostError``, and the driver checkpoints).

The batches a lost worker had already delivered lived in its node's object store: an accepted batch of a
worker on another node than the learner's is handed at once to ``keep_batch`` (the run sends it to
``Learner.prefetch``, which copies it onto the learner's node while the other workers still sample).
"""

from __future__ import annotations

import collections
import contextlib
import logging
import time
from dataclasses import dataclass, field
from typing import Any

from cluster.errors import LevelRejectedError, WorkersLostError
from cluster.runtime.actors import SAMPLE_NUM_RETURNS, RolloutWorker
from cluster.runtime.backend import RayBackend
from cluster.runtime.factory import WorkerSpec

__all__ = ["RECOVERY_LOG_EVERY_S", "WorkerPool"]

log = logging.getLogger(__name__)

#: While a restarted worker is awaited (``workers.recovery_timeout_s``), the time left is logged this often.
RECOVERY_LOG_EVERY_S = 15.0


@dataclass
class _Slot:
    index: int
    actor: Any
    incarnation: str = ""
    pid: int = -1
    hostname: str = ""
    #: the Ray node the current incarnation runs on (None outside Ray)
    node_id: str | None = None
    restarts: int = 0
    #: the worker's last known state (``RolloutWorker.get_state`` at the last checkpoint or resume) ...
    state: dict | None = None
    #: ... and the env steps it delivered since, and the episodes each of its envs finished since (what a
    #: restart has to make up for)
    steps_since_state: int = 0
    episodes_since_state: collections.Counter = field(default_factory=collections.Counter)
    #: while the worker is away (its restart outlasted ``recovery_timeout_s``): its pending ``info`` call
    away_ref: Any = None

    def set_state(self, state: dict | None) -> None:
        self.state, self.steps_since_state, self.episodes_since_state = state, 0, collections.Counter()


class WorkerPool:
    """The rollout-worker actors as seen from the driver: submit, detect restarts, re-synchronise.

    Only the driver side (this pool, the loops, the run) calls the backend's ``get`` / ``wait`` / ``put``.

    Args:
        spec: what every worker is built from (worker i adds its index).
        num_workers, max_restarts, cpus_per_worker: see ``cluster.config.sections.WorkersConfig``.
        on_change: called with the pool whenever a worker's pid changes (the run writes workers.json).
        backend: ``cluster.runtime.backend.RayBackend`` (default) or ``InlineBackend``.
        spread, resources: Ray's ``SPREAD`` strategy for the workers, and the custom resources each one
            requests (``workers.placement`` and ``workers.resources``).
        keep_batch: called with ``(batch_ref, node_id)`` of every accepted sample, ``node_id`` being its
            worker's node (see the module docstring).
        wait: wait here until every worker is built (its constructor builds K envs). False: the workers
            build while the caller does something else (the run builds its learner meanwhile), and
            :meth:`wait_ready` waits for them; the pool is usable only after that.
    """

    def __init__(self, spec: WorkerSpec, num_workers: int, max_restarts: int, cpus_per_worker: float,
                 on_change=None, backend=None, spread: bool = False,
                 resources: dict[str, float] | None = None, keep_batch=None, wait: bool = True,
                 recovery_timeout_s: float = 120.0):
        self.backend = backend if backend is not None else RayBackend()
        self.recovery_timeout_s = float(recovery_timeout_s)
        self.spec = spec
        self.k = spec.num_envs
        self.slots = [_Slot(i, self.backend.start_actor(RolloutWorker, spec, i, max_restarts=max_restarts,
                                                        num_cpus=cpus_per_worker, resources=resources,
                                                        spread=spread))
                      for i in range(num_workers)]
        self._keep_batch = keep_batch
        #: meta ref -> batch ref of the samples submitted and not fetched yet
        self._batches: dict[Any, Any] = {}
        self.restarts = 0
        self.weights_ref = None
        self.version_ref: Any = None
        self.levels: list[list[dict]] | None = None
        self._on_change = on_change
        try:
            # calls are queued behind each actor's constructor: these arrive once the worker is built
            self._info_refs: list | None = [s.actor.info.remote() for s in self.slots]
        except BaseException:
            self.shutdown()
            raise
        if wait:
            self.wait_ready()

    def wait_ready(self) -> None:
        """Wait until every worker is built, note its pid, host and node (``on_change`` hears of them).

        Raises what a worker's constructor raised (e.g. the env cannot be built: the error says why),
        after stopping all the workers. Does nothing the second time.
        """
        refs, self._info_refs = self._info_refs, None
        if refs is None:
            return
        try:
            infos = self.backend.get(refs)
        except BaseException:  # leave no actors behind
            self.shutdown()
            raise
        for slot, info in zip(self.slots, infos, strict=True):
            self._adopt(slot, info)
        self._changed()

    def __len__(self) -> int:
        return len(self.slots)

    def _adopt(self, slot: _Slot, info: dict) -> None:
        slot.incarnation, slot.pid, slot.hostname = info["incarnation"], info["pid"], info["hostname"]
        slot.node_id = info.get("node_id")

    def _changed(self) -> None:
        if self._on_change is not None:
            self._on_change(self)

    def describe(self) -> list[dict]:
        return [{"index": s.index, "pid": s.pid, "incarnation": s.incarnation, "hostname": s.hostname,
                 "node_id": s.node_id, "away": s.away_ref is not None} for s in self.slots]

    def active(self) -> list[int]:
        """The workers that take part in sampling now: all but those away (see the module docstring)."""
        return [s.index for s in self.slots if s.away_ref is None]

    def is_active(self, i: int) -> bool:
        return self.slots[i].away_ref is None

    # -- broadcast --------------------------------------------------------------------------------
    def set_weights(self, weights_ref, version_ref, indices=None) -> None:
        """Send one weights object (by reference: it is stored once) to the given workers (default all)."""
        self.weights_ref, self.version_ref = weights_ref, version_ref
        for i in self.active() if indices is None else indices:
            self.slots[i].actor.set_weights.remote(weights_ref, version_ref)

    def set_levels(self, levels: list[dict]) -> None:
        """Curriculum levels for all ``num_workers * K`` envs; worker i gets ``levels[i*K:(i+1)*K]``."""
        per_worker = [levels[i * self.k:(i + 1) * self.k] for i in range(len(self.slots))]
        if per_worker == self.levels:
            return
        self.levels = per_worker
        for i in self.active():  # one away gets its levels when it is back (resync)
            self.slots[i].actor.set_levels.remote(per_worker[i])

    # -- sampling ---------------------------------------------------------------------------------
    def submit(self, i: int, num_steps: int):
        """``(batch_ref, meta_ref)`` of ``worker_i.sample(num_steps)``."""
        sample = self.slots[i].actor.sample.options(num_returns=SAMPLE_NUM_RETURNS)
        batch_ref, meta_ref = sample.remote(num_steps)
        self._batches[meta_ref] = batch_ref
        return batch_ref, meta_ref

    def fetch_meta(self, i: int, meta_ref, expect_version: int | None = None) -> dict | None:
        """The meta of a finished sample, or None when the batch must be dropped (worker restarted).

        A dropped batch means the worker has already been re-synchronised; the caller re-submits. The batch
        of an accepted sample goes to ``keep_batch`` before this returns.

        Raises:
            LevelRejectedError: the worker's env refused its curriculum level (one line, without the
                remote traceback Ray puts around it).
        """
        batch_ref = self._batches.pop(meta_ref, None)
        try:
            meta = self.backend.get(meta_ref)
        except LevelRejectedError as err:
            raise LevelRejectedError(str(getattr(err, "cause", err))) from None
        except self.backend.exceptions.RayActorError as err:
            log.warning("worker %d failed during sample (%s); waiting for its restart", i, type(err).__name__)
            self.recover(i)
            return None
        slot = self.slots[i]
        if meta["incarnation"] != slot.incarnation:
            # The actor died and came back between two calls: it ran this sample without the levels it
            # should have (and maybe without weights). Count it, bring it up to date, drop the batch.
            log.warning("worker %d restarted between calls (pid %s -> %s)", i, slot.pid, meta["pid"])
            self.recover(i)
            return None
        slot.steps_since_state += int(meta["steps"])
        slot.episodes_since_state.update(int(ep["env_index"]) for ep in meta["episodes"])
        held = meta["weights_version"]
        if held < 0 or (expect_version is not None and held != expect_version):
            log.warning("worker %d sampled with weights v%s, expected %s; resending", i,
                        meta["weights_version"], expect_version)
            self.resync(i)
            return None
        if self._keep_batch is not None and batch_ref is not None:
            self._keep_batch(batch_ref, slot.node_id)
        return meta

    def recover(self, i: int) -> None:
        """Wait for worker i's restart (Ray re-runs its constructor), count it, re-send weights and levels.

        A restart that takes longer than ``recovery_timeout_s`` (no node has room for it) leaves the worker
        away: the run goes on with the others (:meth:`readmit_returned` takes it back later), or stops with
        ``WorkersLostError`` when it was the last one.
        """
        info = self._await_return(i, self.slots[i].actor.info.remote())
        if info is None:
            self._leave_away(i)
        else:
            self._readmit(i, info)

    def _await_return(self, i: int, ref: Any) -> dict | None:
        """Worker i's ``info`` once it answers ``ref``, or None after ``recovery_timeout_s`` (the time left
        logged every :data:`RECOVERY_LOG_EVERY_S` meanwhile); the call still pending is then
        ``slots[i].away_ref``."""
        exc = self.backend.exceptions
        limit = self.recovery_timeout_s
        start = time.monotonic()
        deadline, next_log = start + limit, start + RECOVERY_LOG_EVERY_S
        while True:
            now = time.monotonic()
            if now >= next_log:
                log.warning("waiting for rollout worker %d to come back: %.0f s of %.0f s left "
                            "(workers.recovery_timeout_s)", i, max(0.0, deadline - now), limit)
                next_log += RECOVERY_LOG_EVERY_S
            if now >= deadline:
                self.slots[i].away_ref = ref
                return None
            try:
                return self.backend.get(ref, timeout=max(0.5, min(next_log, deadline) - now))
            except exc.ActorUnavailableError:
                # "temporarily unavailable: the actor is restarting": ask again until it is back.
                time.sleep(0.2)
                ref = self.slots[i].actor.info.remote()
            except exc.RayActorError as err:
                raise self._gone(i, err) from None
            except exc.GetTimeoutError:
                continue  # still pending (e.g. no node has room yet): keep the same call, say the time left

    def _gone(self, i: int, err: BaseException) -> WorkersLostError:
        return WorkersLostError(
            f"rollout worker {i} died and could not be restarted (workers.max_restarts exhausted or "
            f"its node is gone): {' '.join(str(err).split())[:300]}"
        )

    def _leave_away(self, i: int) -> None:
        limit, active = self.recovery_timeout_s, self.active()
        if not active:
            raise WorkersLostError(f"rollout worker {i} did not come back within {limit:.0f} s "
                                   "(workers.recovery_timeout_s), and no other worker is left")
        k, n = self.k, len(self.slots)
        log.warning("rollout worker %d did not come back within %.0f s (workers.recovery_timeout_s): the run "
                    "goes on with %d of %d workers (%d of %d envs: fewer steps per iteration, as many per "
                    "env) and takes it back once Ray has restarted it", i, limit, len(active), n,
                    len(active) * k, n * k)
        self._changed()

    def readmit_returned(self) -> list[int]:
        """Take back every away worker whose restart has finished (re-synchronised); their indices."""
        exc, back = self.backend.exceptions, []
        for slot in self.slots:
            if slot.away_ref is None:
                continue
            ready, _ = self.backend.wait([slot.away_ref], num_returns=1, timeout=0)
            if not ready:
                continue
            try:
                info = self.backend.get(slot.away_ref)
            except exc.ActorUnavailableError:
                slot.away_ref = slot.actor.info.remote()
                continue
            except exc.RayActorError as err:
                raise self._gone(slot.index, err) from None
            slot.away_ref = None
            self._readmit(slot.index, info)
            log.warning("rollout worker %d is back (pid %s on %s): the run has %d of %d workers", slot.index,
                        slot.pid, slot.hostname, len(self.active()), len(self.slots))
            back.append(slot.index)
        return back

    def _readmit(self, i: int, info: dict) -> None:
        """Worker i answered after a failure: a new incarnation gets its state back; either is
        re-synchronised."""
        slot = self.slots[i]
        if info["incarnation"] != slot.incarnation:
            self.restarts += 1
            slot.restarts += 1
            # calls are ordered per actor: this runs before the next sample
            episodes = [slot.episodes_since_state[e] for e in range(self.spec.num_envs)]
            slot.actor.restore_after_restart.remote(slot.state, slot.restarts, slot.steps_since_state,
                                                    episodes)
        self._adopt(slot, info)
        self.resync(i)
        self._changed()

    def resync(self, i: int) -> None:
        slot = self.slots[i]
        if self.weights_ref is not None:
            slot.actor.set_weights.remote(self.weights_ref, self.version_ref)
        if self.levels is not None:
            slot.actor.set_levels.remote(self.levels[i])

    # -- checkpoint -------------------------------------------------------------------------------
    def get_states(self) -> list[dict | None]:
        out: list[dict | None] = []
        for slot in self.slots:
            if slot.away_ref is not None:  # restarting: its state is saved as lost (shifted seeds on resume)
                out.append(None)
                continue
            try:
                state = self.backend.get(slot.actor.get_state.remote(), timeout=120)
            except (self.backend.exceptions.RayActorError, self.backend.exceptions.GetTimeoutError):
                state = None
            else:
                slot.set_state(state)
            out.append(state)
        return out

    def load_states(self, states: list[dict | None]) -> None:
        if len(states) != len(self.slots):
            log.warning("checkpoint has %d worker states, run has %d workers: exploration and env RNG states "
                        "not restored (the workers start from shifted seeds)", len(states), len(self.slots))
            return
        pairs = zip(self.slots, states, strict=True)
        refs = {i: slot.actor.load_state.remote(st) for i, (slot, st) in enumerate(pairs) if st}
        for slot, st in zip(self.slots, states, strict=True):
            if st:
                slot.set_state(st)
        for i, ref in refs.items():
            for part, reason in self.backend.get(ref).items():
                log.warning("worker %d: %s state not restored (%s); it starts from shifted seeds",
                            i, part, reason)

    def shutdown(self) -> None:
        self._batches.clear()
        for slot in self.slots:
            with contextlib.suppress(Exception):
                self.backend.kill(slot.actor)
