"""Evaluations and videos in one background thread of the driver (the driver itself mostly waits on its
actors), written in the order they were started, each with its own wall and CPU seconds."""

from __future__ import annotations

import collections
import logging
import time
from concurrent.futures import ThreadPoolExecutor

__all__ = ["BackgroundJobs"]

log = logging.getLogger(__name__)


def _timed(fn, *args, **kwargs):
    """``(fn(...), wall seconds, CPU seconds of this thread)``."""
    t0, cpu0 = time.perf_counter(), time.thread_time()
    result = fn(*args, **kwargs)
    return result, time.perf_counter() - t0, time.thread_time() - cpu0


class BackgroundJobs:
    """Evaluations and videos in one background thread of the driver, written in the order started."""

    def __init__(self) -> None:
        self._pool: ThreadPoolExecutor | None = None
        #: (kind, env step, future) of the jobs started and not yet written
        self._jobs: collections.deque = collections.deque()

    def start(self, kind: str, step: int, fn, *args, **kwargs) -> None:
        if self._pool is None:
            self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="climb-eval")
        self._jobs.append((kind, step, self._pool.submit(_timed, fn, *args, **kwargs)))

    def finished(self, wait: bool = False):
        """Yield ``(kind, step, result, wall seconds, CPU seconds)`` of the finished jobs, oldest first
        (``wait``: all of them). A job that raised is logged and skipped: an evaluation or a video must not
        end the run."""
        while self._jobs:
            kind, step, future = self._jobs[0]
            if not wait and not future.done():
                return
            self._jobs.popleft()
            try:
                result, wall, cpu = future.result()
            except Exception as err:  # noqa: BLE001
                log.warning("%s at env step %d failed: %s", kind, step, err)
                continue
            yield kind, step, result, wall, cpu

    def close(self) -> None:
        """Drop the jobs that have not started (an interrupted run)."""
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
