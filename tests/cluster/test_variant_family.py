"""benchmarks.variant_family: the interval and the report, from real episodes of a committed checkpoint."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

from benchmarks import variant_family as mod
from tests.script_module import REPO

CKPT = REPO / "benchmarks/results/grooved_headline/curriculum_std037_lip/checkpoints/ckpt_000611.pt"


def test_seed_lists_are_parsed_and_bad_ones_refused():
    assert mod.parse_seeds("1000-1003") == [1000, 1001, 1002, 1003] and mod.parse_seeds("3,7") == [3, 7]
    for bad in ("x", "5-2", "-3,1", ""):
        with pytest.raises(argparse.ArgumentTypeError, match="--seeds"):
            mod.parse_seeds(bad)


def test_the_two_level_interval_holds_the_mean_and_widens_with_the_spread_between_variants():
    same = np.tile([1.0, 0.0, 1.0, 0.0], (6, 1))  # every variant alike: only episodes vary
    apart = np.array([[1.0] * 4] * 3 + [[0.0] * 4] * 3)  # the same mean, all of it between variants
    m1, lo1, hi1 = mod.bootstrap_mean(same, reps=2000)
    m2, lo2, hi2 = mod.bootstrap_mean(apart, reps=2000)
    assert m1 == m2 == 0.5 and lo1 <= 0.5 <= hi1 and lo2 <= 0.5 <= hi2
    assert hi2 - lo2 > hi1 - lo1
    assert mod.bootstrap_mean(np.ones((3, 2)), reps=100) == (1.0, 1.0, 1.0)


def test_family_report_from_real_episodes(tmp_path):
    out = tmp_path / "variants.md"
    assert mod.main([str(CKPT), "--angles", "10", "--seeds", "1000,1001", "--episodes", "1",
                     "--out", str(out)]) == 0
    text = out.read_text()
    assert "Command: `python -m benchmarks.variant_family " in text and "--angles 10" in text
    row = next(line for line in text.splitlines() if line.startswith("| 10 | 2 x 1 |"))
    assert row.count("[") == 2
    per_variant = [line for line in text.splitlines() if line.startswith("| 10 |")][-1]
    assert len([c for c in per_variant.strip("|").split("|")][1:]) == 2
