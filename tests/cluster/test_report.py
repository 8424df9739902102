"""climb report: the statistics against rliable's, and real reports of committed runs (one slope, one
episode per run)."""

from __future__ import annotations

import numpy as np
import pytest

from cluster.commands import cli
from cluster.commands.report import interval_estimates, iqm, parse_seeds, runs_in, steepest_climbed
from tests.script_module import REPO

HEADLINE = REPO / "benchmarks/results/grooved_headline"


@pytest.mark.filterwarnings("ignore:random_state is deprecated:FutureWarning")
def test_iqm_and_its_intervals_are_rliables():
    from rliable import library as rly
    from rliable import metrics

    rng = np.random.default_rng(0)
    for n in (3, 5, 10, 17):
        x = rng.normal(size=n)
        assert iqm(x) == pytest.approx(float(metrics.aggregate_iqm(x[:, None])))
        est = interval_estimates(x, reps=4000)
        _, ci = rly.get_interval_estimates({"a": x[:, None]}, lambda s: np.array([metrics.aggregate_iqm(s)]),
                                           reps=4000, random_state=np.random.RandomState(1))
        lo, hi = ci["a"][:, 0]
        assert est["iqm"][1] == pytest.approx(lo, abs=0.2) and est["iqm"][2] == pytest.approx(hi, abs=0.2)
        assert est["mean"][0] == pytest.approx(float(x.mean()))


def test_steepest_climbed_stops_at_the_first_slope_it_forgot():
    grid = {s: {"success_rate": r} for s, r in ((0.0, 1.0), (10.0, 0.8), (20.0, 0.6), (25.0, 1.0))}
    assert steepest_climbed(grid) == 10.0  # 25 is topped, but 20 is forgotten
    assert steepest_climbed({0.0: {"success_rate": 0.4}}) is None
    assert parse_seeds("3-5") == [3, 4, 5] and parse_seeds("7,1") == [7, 1]
    with pytest.raises(ValueError, match="LOW-HIGH"):
        parse_seeds("x")


def test_report_of_one_committed_run_has_its_curves_facts_and_final_policy(tmp_path, capsys):
    run = HEADLINE / "curriculum_coarse"
    code = cli.main(["report", str(run), "--out", str(tmp_path), "--slopes", "10", "--episodes", "1",
                     "--variants", "1000", "--angles", "10"])
    assert code == 0, capsys.readouterr().err
    text = (tmp_path / "report.md").read_text()
    assert (tmp_path / "curves.png").stat().st_size > 10_000
    assert "10,010,624 env steps" in text and "first topped 0 at 0.67M, 10 at 3.69M" in text
    assert "| slope (deg) | 10 |" in text and "| tops | " in text
    assert "Variant family" in text and text.count("[") >= 2


def test_report_of_a_folder_of_runs_aggregates_over_them(tmp_path, capsys):
    sweep = tmp_path / "seeds"
    sweep.mkdir()
    for name in ("curriculum_coarse", "curriculum_coarse_seed1"):
        (sweep / name).symlink_to(HEADLINE / name)
    assert [p.name for p in runs_in(sweep)] == ["curriculum_coarse", "curriculum_coarse_seed1"]
    code = cli.main(["report", str(sweep), "--out", str(tmp_path / "out"), "--slopes", "0",
                     "--episodes", "1"])
    assert code == 0, capsys.readouterr().err
    text = (tmp_path / "out" / "report.md").read_text()
    assert "## curriculum_coarse_seed1" in text and "## Across the runs" in text
    assert "| steepest climbed | 2 |" in text and "| grid success | 2 |" in text


def test_report_of_something_else_is_one_line(tmp_path, capsys):
    code = cli.main(["report", str(tmp_path)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "neither a run folder" in err[0]
