"""cluster.outputs.tb and cluster.outputs.tags: real event files, read back with TensorBoard's own event
reader."""

from __future__ import annotations

import math

import imageio.v3 as iio
import numpy as np
import pytest

from cluster.outputs import tags
from cluster.outputs.tb import (
    TBLogger,
    copied_from,
    episode_means,
    read_scalars,
    read_text,
    write_copied_from,
)

EPISODES = [
    {"return": 10.0, "length": 100, "success": False, "max_height": 0.5, "max_distance": 2.0, "unstable": 0},
    {"return": 30.0, "length": 300, "success": True, "max_height": 1.5, "max_distance": 6.0, "unstable": 0},
]


def test_tag_names_are_unique_and_namespaced():
    assert len(set(tags.SCALAR_TAGS)) == len(tags.SCALAR_TAGS)
    for tag in tags.SCALAR_TAGS:
        assert tag.split("/")[0] in {"charts", "curriculum", "perf", "workers", "env"}, tag
    assert tags.EPISODIC_RETURN == "charts/episodic_return"
    assert tags.loss_tag("kl") == "losses/kl" and tags.loss_tag("losses/kl") == "losses/kl"
    with pytest.raises(ValueError, match="metric"):
        tags.loss_tag("")
    assert set(tags.EPISODE_STAT_TAGS.values()) <= set(tags.SCALAR_TAGS)


def test_episode_means_average_each_stat_and_turn_success_into_a_rate():
    means = episode_means(EPISODES)
    assert means == {
        tags.EPISODIC_RETURN: 20.0,
        tags.EPISODIC_LENGTH: 200.0,
        tags.SUCCESS_RATE: 0.5,
        tags.MAX_HEIGHT: 1.0,
        tags.MAX_DISTANCE: 4.0,
    }
    assert episode_means([]) == {}
    # a Hopper episode has no climbing stats; a NaN height (unstable episode) is left out of the mean
    hopper = [{"return": 1.0, "length": 5}, {"return": 3.0, "length": 7, "max_height": math.nan}]
    assert episode_means(hopper) == {tags.EPISODIC_RETURN: 2.0, tags.EPISODIC_LENGTH: 6.0}


def test_scalars_metrics_episodes_and_config_land_in_event_files(tmp_path):
    with TBLogger(tmp_path) as tb:
        tb.config({"name": "t", "algo": {"name": "trpo", "max_kl": 0.01}})
        for step in (1000, 2000):
            tb.episodes(EPISODES, step)
            tb.scalars({tags.ENV_STEPS_PER_SEC: step / 10, tags.WORKERS_ALIVE: 2}, step)
            tb.metrics({"kl": 0.005, "value_loss": 1.5}, step)
        tb.scalar(tags.CURRICULUM_LEVEL_MEAN, float("nan"), 3000)  # skipped, not written as NaN
    assert list(tmp_path.glob("events.out.tfevents.*"))
    scalars = read_scalars(tmp_path)
    assert scalars[tags.EPISODIC_RETURN] == [(1000, 20.0), (2000, 20.0)]
    assert scalars[tags.SUCCESS_RATE] == [(1000, 0.5), (2000, 0.5)]
    assert scalars[tags.WORKERS_ALIVE] == [(1000, 2.0), (2000, 2.0)]
    assert [s for s, _ in scalars["losses/kl"]] == [1000, 2000]
    assert scalars["losses/value_loss"][0][1] == pytest.approx(1.5)
    assert tags.CURRICULUM_LEVEL_MEAN not in scalars
    text = read_text(tmp_path)
    assert len(text) == 1 and "max_kl: 0.01" in text[0] and text[0].startswith("    name: t")


def test_video_writes_a_watchable_mp4_and_logs_a_frame(tmp_path):
    rng = np.random.default_rng(0)
    frames = rng.integers(0, 256, size=(12, 35, 48, 3), dtype=np.uint8)  # odd height: padded for H.264
    with TBLogger(tmp_path) as tb:
        path = tb.video(frames, step=500, fps=20)
    assert path == tmp_path / "videos" / "step_000000500.mp4"
    decoded = iio.imread(path)
    assert decoded.shape == (12, 36, 48, 3)
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(tmp_path), size_guidance={"images": 0})
    acc.Reload()
    images = acc.Images(tags.EVAL_VIDEO_FRAME)
    assert [im.step for im in images] == [500] and images[0].width == 48
    assert read_text(tmp_path, tags.EVAL_VIDEO_PATH) == [str(path)]


@pytest.mark.parametrize(
    "frames, match",
    [
        (np.zeros((4, 8, 8), np.uint8), r"frames: shape \(4, 8, 8\) must be \(T, H, W, 3\)"),
        (np.zeros((0, 8, 8, 3), np.uint8), "T >= 1"),
        (np.zeros((2, 8, 8, 3), np.float32), "frames: dtype float32 must be uint8"),
    ],
)
def test_video_rejects_bad_frames(tmp_path, frames, match):
    with TBLogger(tmp_path) as tb, pytest.raises(ValueError, match=match):
        tb.video(frames, step=0)


def test_purge_step_drops_events_written_after_the_resumed_checkpoint(tmp_path):
    with TBLogger(tmp_path) as tb:
        for step in (100, 200, 300):
            tb.scalar(tags.EPISODIC_RETURN, step / 100, step)
    # the run crashed after step 300 but its last checkpoint was at step 200: resume purges 300
    with TBLogger(tmp_path, purge_step=201) as tb:
        tb.scalar(tags.EPISODIC_RETURN, 9.0, 300)
    assert read_scalars(tmp_path)[tags.EPISODIC_RETURN] == [(100, 1.0), (200, 2.0), (300, 9.0)]
    with pytest.raises(ValueError, match="purge_step"):
        TBLogger(tmp_path, purge_step=-1)


def test_a_copied_run_reads_its_source_up_to_the_copied_step_and_a_copy_of_a_copy_reads_both(tmp_path):
    def part(folder, steps, value, text):
        with TBLogger(folder) as tb:
            tb.text(tags.CONFIG_TEXT, text, steps[0])
            for step in steps:
                tb.scalar(tags.EPISODIC_RETURN, value, step)

    run, copy, again = tmp_path / "run", tmp_path / "branches" / "copy", tmp_path / "again"
    part(run, [100, 200, 300], 1.0, "run")  # stopped after 300; its newest checkpoint at 200
    part(copy, [300, 400], 2.0, "copy")
    write_copied_from(copy, run, 200)
    part(again, [500], 3.0, "again")
    write_copied_from(again, copy, 400)
    assert copied_from(copy) == (run.resolve(), 200)
    assert read_scalars(copy)[tags.EPISODIC_RETURN] == [(100, 1.0), (200, 1.0), (300, 2.0), (400, 2.0)]
    assert read_scalars(again)[tags.EPISODIC_RETURN] == [(100, 1.0), (200, 1.0), (300, 2.0), (400, 2.0),
                                                         (500, 3.0)]
    assert read_text(again) == ["run", "copy", "again"]
    # the source moved away: the copy reads as what it holds
    run.rename(tmp_path / "elsewhere")
    assert copied_from(copy) is None
    assert read_scalars(copy)[tags.EPISODIC_RETURN] == [(300, 2.0), (400, 2.0)]
