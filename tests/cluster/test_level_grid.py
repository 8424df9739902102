"""benchmarks.level_grid on the committed fourth headline run's checkpoint: real episodes per cell."""

from __future__ import annotations

import argparse

import pytest

from benchmarks import level_grid as mod
from tests.script_module import REPO

CKPT = REPO / "benchmarks/results/grooved_headline/curriculum_std037_lip/checkpoints/ckpt_000611.pt"


def test_groove_specs_are_parsed_and_bad_ones_refused():
    assert mod.parse_groove("preset") is None
    assert mod.parse_groove("0.3x0.2") == (0.3, 0.2)
    for bad in ("0.3", "deep", "0x0.2", "0.2x-1"):
        with pytest.raises(argparse.ArgumentTypeError, match="--grooves"):
            mod.parse_groove(bad)
    assert mod.cell_level(36.0, None) == {"slope_deg": 36.0}
    assert mod.cell_level(30.0, (0.3, 0.3)) == {"slope_deg": 30.0, "groove_depth": 0.3, "groove_width": 0.3}


def test_grid_report_from_real_episodes(tmp_path):
    out = tmp_path / "grid.md"
    assert mod.main([str(CKPT), "--slopes", "36", "--grooves", "preset", "0.3x0.2", "0.1x0.2",
                     "--episodes", "1", "--out", str(out)]) == 0
    text = out.read_text()
    assert "Command: `python -m benchmarks.level_grid " in text and "--slopes 36" in text
    row = next(line for line in text.splitlines() if line.startswith("| 36 |"))
    cells = [c.strip() for c in row.strip("|").split("|")][1:]
    assert len(cells) == 3 and all(c.endswith("/1") for c in cells)
    # 36 degrees' preset grooves are 0.3 m deep x 0.2 m wide: the same terrain, the same deterministic episode
    assert cells[0] == cells[1]
    assert cells[2] != cells[0]  # the shallow notches of the gentler slopes are another terrain


def test_bad_episodes_refused(capsys):
    with pytest.raises(SystemExit):
        mod.main([str(CKPT), "--episodes", "0", "--out", "unused.md"])
    assert "--episodes" in capsys.readouterr().err
