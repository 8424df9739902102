"""The two driver loops, each a class whose ``step()`` does one unit of work (a test can drive it).

Both work on a run (``cluster.runtime.run.Run``: the learner and worker pool, counters, curriculum, logger,
checkpoints) and reach the actors only through it, so with ``cluster.runtime.backend.InlineBackend`` they run
without Ray. Which loop an algorithm uses is said in ``cluster.config.registry``.

:class:`SyncLoop`, for on-policy algorithms (every sample must come from the current weights); one
``step()`` is one iteration::

    weights = learner.get_weights()          one object in the store, its ref sent to every worker
    learner.finish_update()                  previous deferred work, overlapping the collection below
    (batch_i, meta_i) = worker_i.sample(T)   T = steps_per_iteration / (num_workers * envs_per_worker)
    metrics = learner.update(batch_0, ..., batch_W-1, defer=True)   batch refs go straight to the
                                             learner; the policy step is final
    curriculum, TensorBoard, evaluation, checkpoint every N iterations

    The deferred work of update k (TRPO's value fit) only changes what update k + 1 reads first, so
    running it while the workers collect batch k + 1 is bitwise the same as running it inside update k
    (algos/trpo.py, "Deferred value fit"); its metrics are logged at update k's step.

:class:`AsyncLoop`, for off-policy algorithms (slightly stale weights are fine); one ``step()`` handles
one finished chunk::

    every worker always has one sample(train.chunk_steps) in flight
    first finished chunk -> learner.update(chunk) (queued on the learner) -> that worker samples the
    next chunk at once; every train.weight_sync_every chunks of a worker it gets the latest weights.
    An "iteration" (logging, checkpoints) ends every train.steps_per_iteration env steps.

Step accounting: only accepted batches count (the pool drops a batch from a worker that died or
restarted, re-synchronises it, and the loop asks again). The synchronous loop therefore ends at
``ceil(total / steps_per_iteration) * steps_per_iteration`` steps and the asynchronous one at the first
multiple of ``chunk_steps * envs_per_worker`` that reaches the total, with or without restarts. While a
worker is away (its restart outlasted ``workers.recovery_timeout_s``: ``cluster.runtime.pool``), the
loops go on with the others: a synchronous iteration then has its envs' share of steps fewer (the run takes
more iterations to reach the total, and may end past it by less than an iteration).
"""

from __future__ import annotations

import collections
import math
import time
from typing import Any

from cluster.errors import ConfigError
from cluster.outputs import tags

__all__ = ["AsyncLoop", "SyncLoop"]


class SyncLoop:
    """Synchronous on-policy loop (see the module docstring)."""

    on_policy = True

    def __init__(self, run: Any) -> None:
        self.run = run
        cfg = run.cfg
        self.steps_per_env = cfg.train.steps_per_iteration // cfg.workers.num_envs
        #: env step of the update whose deferred work is still pending on the learner
        self._pending_step: int | None = None

    @staticmethod
    def check_config(cfg: Any) -> None:
        """The batch is split evenly over the envs."""
        num_envs = cfg.workers.num_envs
        if cfg.train.steps_per_iteration % num_envs:
            raise ConfigError(
                f"train.steps_per_iteration: {cfg.train.steps_per_iteration} is not a multiple of "
                f"workers.num_workers * workers.envs_per_worker = {num_envs} (the on-policy loop splits the "
                "batch evenly over the envs)"
            )

    def done(self) -> bool:
        return self.run.counters.total_steps >= self.run.cfg.train.total_steps

    def step(self) -> None:
        """One iteration: broadcast, collect one batch from every worker, update, log."""
        run = self.run
        t0 = time.perf_counter()
        version_ref, weights_ref = run.weights()
        # Queued behind get_weights on the learner: the previous update's deferred work runs while the
        # workers collect with the new weights (the weights do not depend on it).
        finish_ref = run.learner.finish_update.remote()
        version = run.learner_get(version_ref)
        run.pool.set_weights(weights_ref, version)
        t_collect = time.perf_counter()
        accepted = self._collect(version)
        t_update = time.perf_counter()
        # The previous update's deferred work ran during this collection: log it at that update's step.
        deferred_time, deferred_cpu = run.log_deferred(finish_ref, self._pending_step)
        metrics = run.learner_get(run.learner.update.remote(*[batch for batch, _ in accepted], defer=True))
        t_done = time.perf_counter()
        # learner time spent in this iteration: this update plus the overlapped deferred work
        update_time = metrics.pop(tags.UPDATE_TIME, float("nan")) + deferred_time
        learner_cpu = metrics.pop(tags.UPDATE_CPU, float("nan")) + deferred_cpu
        metas = [meta for _, meta in accepted]
        run.counters.iteration += 1
        run.counters.updates += 1
        episodes = run.account(metas)
        run.curriculum_step(episodes)
        timings = {tags.COLLECT_SEC: t_update - t_collect, tags.LEARNER_STEP_SEC: t_done - t_update,
                   tags.VALUE_FIT_SEC: deferred_time}
        run.log_iteration(episodes, metrics, update_time, time.perf_counter() - t0,
                          steps=sum(m["steps"] for m in metas), alive=len(metas), metas=metas,
                          timings=timings, learner_cpu=learner_cpu)
        self._pending_step = run.counters.total_steps
        run.after_iteration()

    def _collect(self, version: int) -> list[tuple[Any, dict]]:
        """``(batch_ref, meta)`` of one accepted sample per worker, in worker order."""
        run, pool = self.run, self.run.pool
        pool.readmit_returned()  # after set_weights: one that is back has the current weights
        pending = {i: pool.submit(i, self.steps_per_env) for i in pool.active()}
        accepted: dict[int, tuple[Any, dict]] = {}
        while pending:
            by_meta = {meta_ref: i for i, (_, meta_ref) in pending.items()}
            ready, _ = run.backend.wait(list(by_meta), num_returns=1)
            i = by_meta[ready[0]]
            batch_ref, meta_ref = pending.pop(i)
            meta = pool.fetch_meta(i, meta_ref, expect_version=version)
            if meta is None:  # dropped: the worker was re-synchronised (ask again) or is away
                if pool.is_active(i):
                    pending[i] = pool.submit(i, self.steps_per_env)
                continue
            accepted[i] = (batch_ref, meta)
            run.show_progress(sum(m["steps"] for _, m in accepted.values()))
        return [accepted[i] for i in sorted(accepted)]

    def finish(self) -> None:
        """Log the last update's deferred work (the run has reached its total)."""
        if self._pending_step is not None:
            self.run.log_deferred(self.run.learner.finish_update.remote(), self._pending_step)
            self._pending_step = None


class AsyncLoop:
    """Asynchronous off-policy loop (see the module docstring)."""

    on_policy = False

    def __init__(self, run: Any) -> None:
        self.run = run
        cfg, pool = run.cfg, run.pool
        self.chunk = cfg.train.chunk_steps
        self.chunk_total = self.chunk * cfg.workers.envs_per_worker
        # Bound on queued learner updates: beyond it the driver waits for the learner, which is what keeps
        # the update-to-data ratio honest when collection outruns learning.
        self.max_pending = 2 * len(pool)
        self.latest = run.weights()  # (version_ref, weights_ref)
        pool.set_weights(self.latest[1], self.latest[0])
        self.stale = False  # updates were queued since `latest` was taken
        self.in_flight: dict[Any, tuple[int, Any]] = {}  # meta_ref -> (worker, batch_ref)
        self.committed = run.counters.total_steps  # steps of accepted plus in-flight chunks
        self.chunks_of = [0] * len(pool)
        self.updates: collections.deque = collections.deque()
        spi = cfg.train.steps_per_iteration
        self.next_boundary = (run.counters.total_steps // spi + 1) * spi
        self._start_iteration()
        for i in range(len(pool)):
            self._submit(i)

    @staticmethod
    def check_config(cfg: Any) -> None:
        """Nothing beyond the sections' own rules."""

    def done(self) -> bool:
        return not self.in_flight

    def _start_iteration(self) -> None:
        self.it_metas: list[dict] = []
        self.it_episodes: list[dict] = []
        self.it_metrics: list[dict] = []
        self.it_alive: set[int] = set()
        self.t_iter = time.perf_counter()

    def _submit(self, i: int) -> None:
        if self.committed >= self.run.cfg.train.total_steps:
            return
        batch_ref, meta_ref = self.run.pool.submit(i, self.chunk)
        self.in_flight[meta_ref] = (i, batch_ref)
        self.committed += self.chunk_total

    def _drain(self, keep: int) -> None:
        while len(self.updates) > keep:
            self.it_metrics.append(self.run.learner_get(self.updates.popleft()))

    def step(self) -> None:
        """Hand the first finished chunk to the learner, keep its worker busy, log at iteration ends."""
        run = self.run
        for i in run.pool.readmit_returned():  # back (with the latest weights) from a long restart
            self._submit(i)
        ready, _ = run.backend.wait(list(self.in_flight), num_returns=1)
        i, batch_ref = self.in_flight.pop(ready[0])
        meta = run.pool.fetch_meta(i, ready[0])
        if meta is None:  # lost or stale chunk: not counted, ask again (unless the worker is away)
            self.committed -= self.chunk_total
            if run.pool.is_active(i):
                self._submit(i)
            return
        self.chunks_of[i] += 1
        if self.chunks_of[i] % run.cfg.train.weight_sync_every == 0:
            if self.stale:
                self.latest, self.stale = run.weights(), False
            run.pool.set_weights(self.latest[1], self.latest[0], indices=[i])
        self._submit(i)  # before anything blocks: the worker keeps collecting while the learner works
        self.updates.append(run.learner.update.remote(batch_ref))
        self.stale = True
        self.it_metas.append(meta)
        self.it_alive.add(i)
        self._drain(self.max_pending)
        episodes = run.account([meta])
        run.curriculum_step(episodes)
        self.it_episodes.extend(episodes)
        run.show_progress(0)
        if run.counters.total_steps >= self.next_boundary or not self.in_flight:
            self._end_iteration()

    def _end_iteration(self) -> None:
        run = self.run
        self._drain(0)
        metrics = mean_metrics(self.it_metrics)
        update_time = float(sum(m.get(tags.UPDATE_TIME, 0.0) for m in self.it_metrics))
        learner_cpu = float(sum(m.get(tags.UPDATE_CPU, 0.0) for m in self.it_metrics))
        metrics.pop(tags.UPDATE_TIME, None)
        metrics.pop(tags.UPDATE_CPU, None)
        run.counters.iteration += 1
        run.counters.updates += len(self.it_metrics)
        run.log_iteration(self.it_episodes, metrics, update_time, time.perf_counter() - self.t_iter,
                          steps=sum(m["steps"] for m in self.it_metas), alive=len(self.it_alive),
                          metas=self.it_metas, learner_cpu=learner_cpu)
        spi = run.cfg.train.steps_per_iteration
        while self.next_boundary <= run.counters.total_steps:
            self.next_boundary += spi
        run.after_iteration()
        self._start_iteration()

    def finish(self) -> None:
        """Wait for the learner's queued updates."""
        self._drain(0)


def mean_metrics(metrics: list[dict[str, float]]) -> dict[str, float]:
    """Per-key means over a list of metric dicts, skipping non-finite values."""
    sums: dict[str, float] = {}
    counts: dict[str, int] = {}
    for m in metrics:
        for k, v in m.items():
            if math.isfinite(v):
                sums[k] = sums.get(k, 0.0) + v
                counts[k] = counts.get(k, 0) + 1
    return {k: sums[k] / counts[k] for k in sums}
