"""What a run records to explain its own speed afterwards: process CPU and memory, the host's load and CPU
steal, and the per-iteration split of the driver's time (the ``perf/`` tags of :mod:`cluster.outputs.tags`).

A long run that is slower than a short one can have slowed itself (memory growth, a costlier level, a
slower evaluation) or been slowed by the machine (other work on the cores, a busy host taking CPU from
the VM). The event files alone could not tell these apart; these readings can:

* every actor reports its own process CPU seconds and resident memory with its results
  (``time.process_time()`` and :func:`rss_bytes`: the workers in the sample's meta, the learner in its
  metrics; :func:`process_usage` reads both at once);
* the driver reads its host's ``/proc/loadavg`` and the delta of ``/proc/stat``'s first line
  (:class:`HostSampler`): the share of all CPUs busy, and the share the hypervisor stole;
* the driver times the parts of an iteration (collection, the blocking learner step, the overlapped value
  fit, logging, checkpoint, starting an evaluation) and each evaluation job (wall and CPU seconds);
* :class:`CpuShares` adds the CPU seconds up over the run, so that the learner's and the evaluations' shares
  of the run's compute are curves of their own.

Off Linux (no ``/proc``) the host readings are left out and memory comes from ``resource`` (peak rather
than current). Nothing here imports Ray or torch; :class:`PerfRecorder` turns the readings into tagged
scalars.
"""

from __future__ import annotations

import math
import os
import resource
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from cluster.outputs import tags

__all__ = ["CpuShares", "HostSampler", "PerfRecorder", "process_usage", "rss_bytes"]

_PAGE = os.sysconf("SC_PAGE_SIZE") if hasattr(os, "sysconf") else 4096


def rss_bytes() -> int:
    """This process's resident memory in bytes (``/proc/self/statm``; elsewhere the peak, from
    ``resource``)."""
    try:
        with open("/proc/self/statm", "rb") as f:
            return int(f.read().split()[1]) * _PAGE
    except (OSError, IndexError, ValueError):
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        return int(peak if sys.platform == "darwin" else peak * 1024)


def process_usage() -> tuple[float, int]:
    """``(CPU seconds of this process so far, user + system, all threads; resident bytes)``."""
    return time.process_time(), rss_bytes()


def _read_stat(path: Path) -> tuple[int, int, int] | None:
    """(total, idle + iowait, steal) jiffies of all CPUs from ``/proc/stat``'s first line, or None."""
    try:
        with open(path) as f:
            fields = f.readline().split()
    except OSError:
        return None
    if not fields or fields[0] != "cpu" or len(fields) < 5:
        return None
    ticks = [int(v) for v in fields[1:]]
    # user nice system idle iowait irq softirq steal guest guest_nice; guest time is counted in user too
    total = sum(ticks[:8])
    idle = ticks[3] + (ticks[4] if len(ticks) > 4 else 0)
    steal = ticks[7] if len(ticks) > 7 else 0
    return total, idle, steal


@dataclass
class HostSampler:
    """The host's load and CPU shares since the previous :meth:`sample` (one per driver iteration).

    ``sample()`` returns ``{"load1": ..., "busy": ..., "steal": ...}``: the 1-minute load average, the share
    of all CPUs' time that was busy (not idle or waiting on I/O) and the share stolen by the hypervisor,
    both in [0, 1] over the interval. Keys whose source is missing are left out.
    """

    proc: Path = Path("/proc")

    def __post_init__(self) -> None:
        self._last = _read_stat(self.proc / "stat")

    def sample(self) -> dict[str, float]:
        out: dict[str, float] = {}
        try:
            out["load1"] = float((self.proc / "loadavg").read_text().split()[0])
        except (OSError, IndexError, ValueError):
            pass
        now = _read_stat(self.proc / "stat")
        if now is not None and self._last is not None:
            total = now[0] - self._last[0]
            if total > 0:
                out["busy"] = 1.0 - (now[1] - self._last[1]) / total
                out["steal"] = (now[2] - self._last[2]) / total
        self._last = now
        return out


@dataclass
class CpuShares:
    """CPU seconds of the run's parts, added up over the run (a resumed run starts again from zero).

    :meth:`add` takes one iteration's seconds (the workers' sampling, the learner) and returns the learner's
    share of them; :meth:`add_evaluation` takes a finished evaluation job's and returns the evaluations'
    share of all the CPU seconds counted so far. Shares are in [0, 1], NaN before any CPU was counted.
    """

    workers: float = 0.0
    learner: float = 0.0
    evaluation: float = 0.0

    def add(self, workers: float, learner: float) -> float:
        self.workers += workers
        self.learner += learner
        it = workers + learner
        return learner / it if it > 0 else float("nan")

    def add_evaluation(self, seconds: float) -> float:
        self.evaluation += seconds
        run = self.workers + self.learner + self.evaluation
        return self.evaluation / run if run > 0 else float("nan")


_HOST_TAGS = (("load1", tags.HOST_LOAD), ("busy", tags.HOST_BUSY), ("steal", tags.HOST_STEAL))


@dataclass
class PerfRecorder:
    """The driver's per-iteration ``perf/`` scalars beyond steps/s: one per run (its logger,
    :class:`cluster.runtime.run_logger.RunLogger`)."""

    host: HostSampler = field(default_factory=HostSampler)
    cpu: CpuShares = field(default_factory=CpuShares)

    def iteration(self, metas: list[dict], learner_rss: float | None, learner_cpu: float,
                  timings: dict[str, float] | None = None) -> dict[str, float]:
        """Tagged scalars of one iteration: the loop's ``timings`` (already tagged), the workers' CPU and
        memory from their samples' ``metas`` (``cpu_time``, ``rss``, ``sample_time``), the learner's CPU
        seconds and resident bytes, the driver's memory and the host's load, busy and steal shares."""
        worker_cpu = float(sum(m.get("cpu_time", 0.0) for m in metas))
        share = self.cpu.add(worker_cpu, learner_cpu if math.isfinite(learner_cpu) else 0.0)
        out = {**(timings or {}), tags.WORKER_CPU_SEC: worker_cpu, tags.LEARNER_CPU_SEC: learner_cpu,
               tags.LEARNER_CPU_SHARE: share, tags.DRIVER_RSS_MB: rss_bytes() / 2**20}
        if metas and "sample_time" in metas[0]:
            out[tags.SAMPLE_SEC] = max(float(m["sample_time"]) for m in metas)
        rss = [float(m["rss"]) for m in metas if "rss" in m]
        if rss:
            out[tags.WORKER_RSS_MB] = max(rss) / 2**20
        if learner_rss is not None:
            out[tags.LEARNER_RSS_MB] = learner_rss / 2**20
        host = self.host.sample()
        out.update({tag: host[key] for key, tag in _HOST_TAGS if key in host})
        return out
