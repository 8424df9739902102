"""cluster.runtime.perf: the readings a run records to explain its speed, against files written here."""

from __future__ import annotations

import math
import os

import pytest

from cluster.runtime.perf import CpuShares, HostSampler, process_usage, rss_bytes


def _proc(tmp_path, load: str, stat: str):
    (tmp_path / "loadavg").write_text(f"{load} 0.50 0.40 2/300 12345\n")
    (tmp_path / "stat").write_text(f"cpu  {stat}\ncpu0 1 2 3 4\n")


def test_host_sampler_gives_busy_and_steal_shares_of_the_interval(tmp_path):
    # user nice system idle iowait irq softirq steal guest guest_nice
    _proc(tmp_path, "1.50", "100 0 50 800 50 0 0 0 0 0")
    sampler = HostSampler(tmp_path)
    _proc(tmp_path, "2.25", "160 0 70 880 60 0 0 30 20 0")  # +60 user +20 sys +80 idle +10 iowait +30 steal
    out = sampler.sample()
    assert out["load1"] == 2.25
    assert out["busy"] == pytest.approx(1 - 90 / 200) and out["steal"] == pytest.approx(30 / 200)
    assert sampler.sample() == {"load1": 2.25}  # no time passed: no shares


def test_host_sampler_leaves_out_what_the_host_does_not_have(tmp_path):
    assert HostSampler(tmp_path / "missing").sample() == {}
    (tmp_path / "stat").write_text("garbage\n")
    assert HostSampler(tmp_path).sample() == {}


def test_process_usage_is_this_process():
    cpu0, rss = process_usage()
    sum(i * i for i in range(300_000))
    cpu1, _ = process_usage()
    assert cpu1 > cpu0
    if os.path.exists("/proc/self/status"):
        vm = dict(line.split(":", 1) for line in open("/proc/self/status") if ":" in line)
        kib = int(vm["VmRSS"].split()[0])
        assert abs(rss_bytes() / 1024 - kib) < 0.2 * kib  # the same reading, a moment apart
    assert rss > 10 * 2**20


def test_cpu_shares_learner_per_iteration_and_evaluation_over_the_run():
    shares = CpuShares()
    assert math.isnan(shares.add(0.0, 0.0)) and math.isnan(CpuShares().add_evaluation(0.0))
    assert shares.add(9.0, 1.0) == 0.1
    assert shares.add(18.0, 2.0) == 0.1
    assert shares.add_evaluation(10.0) == pytest.approx(10 / 40)
