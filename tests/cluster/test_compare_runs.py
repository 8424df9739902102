"""benchmarks.compare_runs on real event files: a resumed run's wall time leaves out the gap, a copied run
reads its source."""

from __future__ import annotations

import time
from pathlib import Path

from torch.utils.tensorboard import SummaryWriter

from benchmarks import compare_runs as mod


def _segment(run: Path, steps: range, start: float) -> None:
    """One event file (one start or resume of a run) with a point every 60 s from ``start``."""
    writer = SummaryWriter(str(run), filename_suffix=f".{int(start)}")
    for i, step in enumerate(steps):
        writer.add_scalar("charts/episodic_return", float(step), step, walltime=start + 60.0 * i)
    writer.close()


def test_wall_minutes_sums_the_segments_of_a_resumed_run(tmp_path):
    now = time.time()
    _segment(tmp_path, range(0, 1100, 100), now)                  # 10 minutes of points
    _segment(tmp_path, range(1100, 1600, 100), now + 3600.0)      # resumed an hour later: 4 minutes
    assert len(list(tmp_path.glob("events.out.tfevents.*"))) == 2
    assert abs(mod.wall_minutes(tmp_path, None) - 14.0) < 1e-6
    assert abs(mod.wall_minutes(tmp_path, 1000) - 10.0) < 1e-6   # cut at a step: the second file drops out
    row = mod.summary("run", mod.load(tmp_path, None), None, None, mod.wall_minutes(tmp_path, None))
    assert abs(row["wall min"] - 14.0) < 1e-6 and row["env steps"] == 1500
    span = mod.summary("run", mod.load(tmp_path, None), None)["wall min"]
    assert abs(span - 64.0) < 1e-6  # without wall_minutes: the span of the points, the gap included
    second = next(tmp_path.glob(f"events.out.tfevents.*.{int(now + 3600.0)}"))
    assert abs(mod.wall_minutes(second, None) - 4.0) < 1e-6  # one event file: one part of a run


def test_a_copied_run_is_compared_with_its_source_up_to_the_copied_step(tmp_path):
    from cluster.outputs.tb import write_copied_from

    now = time.time()
    run, copy = tmp_path / "run", tmp_path / "copy"
    _segment(run, range(0, 1100, 100), now)              # 10 minutes; its newest checkpoint at 600
    _segment(copy, range(700, 1200, 100), now + 3600.0)  # the copy redid 700-1000: 4 minutes
    write_copied_from(copy, run, 600)
    points = mod.load(copy, None)["charts/episodic_return"]
    assert [s for s, _, _ in points] == [*range(0, 700, 100), *range(700, 1200, 100)]
    assert abs(mod.wall_minutes(copy, None) - (6.0 + 4.0)) < 1e-6
    assert [s for s, _, _ in mod.load(copy, 300)["charts/episodic_return"]] == [0, 100, 200, 300]
    assert abs(mod.wall_minutes(copy, 300) - 3.0) < 1e-6
