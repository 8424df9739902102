"""TensorBoard output of a run: scalars, the config as text, evaluation videos.

Event files go straight into the run folder, so ``tensorboard --logdir runs`` shows every run. The
tag names come from :mod:`cluster.outputs.tags`; the x axis is the total env-step count.

Videos: TensorBoard's own ``add_video`` needs moviepy, which we do not depend on. Instead
:meth:`TBLogger.video` writes an mp4 a person can watch to ``run_dir/videos/`` (imageio + ffmpeg) and
logs one still frame as an image (``eval/video_frame``) plus the mp4's path as text.

:func:`read_scalars` reads the event files back with TensorBoard's event reader (used by tests and
by anyone who wants the curves without starting TensorBoard).
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
from torch.utils.tensorboard import SummaryWriter
from torch.utils.tensorboard.summary import hparams as hparams_summary

from cluster.outputs import tags
from cluster.outputs.video import check_frames, write_mp4

__all__ = ["COPIED_FROM", "TBLogger", "copied_from", "episode_means", "read_scalars", "read_text",
           "write_copied_from"]

COPIED_FROM = "copied_from.json"
"""A run continued in a copy (``climb train --resume RUN --copy-to DEST``) does not copy RUN's event files:
TensorBoard would draw RUN's steps twice, once in each folder. DEST holds this file instead, naming RUN
(relative to DEST) and the env step the copy continues from; the readers below prepend RUN's events up to
that step, so DEST's curves read whole, while TensorBoard draws RUN up to the step and DEST from it on."""


def episode_means(episode_stats: Iterable[Mapping[str, Any]]) -> dict[str, float]:
    """Per-iteration means of the episode statistics that have a ``charts/`` tag.

    Args:
        episode_stats: dicts from the collector, e.g. ``{"return": 12.0, "length": 1000, "success": False,
            "max_height": 0.8, "max_distance": 4.2, ...}``.

    Returns:
        ``{tag: mean}`` for every key of :data:`cluster.outputs.tags.EPISODE_STAT_TAGS` present in at least
        one episode (``success`` becomes the success rate); empty when no episode finished.
    """
    sums: dict[str, float] = {}
    counts: dict[str, int] = {}
    for ep in episode_stats:
        for key, tag in tags.EPISODE_STAT_TAGS.items():
            if key in ep and ep[key] is not None:
                value = float(ep[key])
                if math.isfinite(value):
                    sums[tag] = sums.get(tag, 0.0) + value
                    counts[tag] = counts.get(tag, 0) + 1
    return {tag: sums[tag] / counts[tag] for tag in sums}


def _after_the_newest_event_file(run_dir: Path) -> None:
    """Wait, if need be, until the clock's second is past that of the newest event file in ``run_dir``.

    TensorBoard reads a folder's event files in name order, and a name is
    ``events.out.tfevents.<second>.<host>.<pid>.<counter>``: two files opened within one second sort by pid
    and counter as text (".10" before ".9"), so a resume's purge could be read before the events it purges.
    A resume within a second of the last start happens only in tests; it costs them at most a second.
    """
    fields = (p.name.split(".") for p in run_dir.glob("events.out.tfevents.*"))
    seconds = [int(f[3]) for f in fields if len(f) > 3 and f[3].isdigit()]
    if seconds and (wait := max(seconds) + 1 - time.time()) > 0:
        time.sleep(wait)


class TBLogger:
    """Thin wrapper around ``torch.utils.tensorboard.SummaryWriter`` writing into ``run_dir``.

    Args:
        run_dir: the run folder (created if needed).
        purge_step: when resuming from a checkpoint taken at env step ``s``, pass ``s`` so TensorBoard
            drops events a crashed run wrote after it; the resumed curves then continue cleanly.
        flush_secs: how often pending events are written to disk.
    """

    def __init__(self, run_dir: str | Path, purge_step: int | None = None, flush_secs: int = 10) -> None:
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        if purge_step is not None and (isinstance(purge_step, bool) or purge_step < 0):
            raise ValueError(f"purge_step: {purge_step!r} is outside [0, inf)")
        _after_the_newest_event_file(self.run_dir)
        self._writer = SummaryWriter(log_dir=str(self.run_dir), purge_step=purge_step, flush_secs=flush_secs)

    # scalars ------------------------------------------------------------------------------------

    def scalar(self, tag: str, value: float, step: int) -> None:
        """One scalar; non-finite values are skipped (TensorBoard would draw them as gaps anyway)."""
        value = float(value)
        if math.isfinite(value):
            self._writer.add_scalar(tag, value, global_step=int(step))

    def scalars(self, values: Mapping[str, float], step: int) -> None:
        """Several scalars at the same step: ``{tag: value}``."""
        for tag, value in values.items():
            self.scalar(tag, value, step)

    def metrics(self, metrics: Mapping[str, float], step: int) -> None:
        """The algorithm's ``update()`` metrics: ``losses/<name>``, counters under ``learner/<name>``."""
        for name, value in metrics.items():
            self.scalar(tags.metric_tag(name), value, step)

    def episodes(self, episode_stats: Iterable[Mapping[str, Any]], step: int) -> dict[str, float]:
        """Means of the finished episodes' statistics under ``charts/``; returns what was logged."""
        means = episode_means(episode_stats)
        self.scalars(means, step)
        return means

    # text ---------------------------------------------------------------------------------------

    def text(self, tag: str, text: str, step: int = 0) -> None:
        self._writer.add_text(tag, text, global_step=int(step))

    def config(self, config: Mapping[str, Any], step: int = 0) -> None:
        """The experiment config as YAML under the ``config`` tag (indented: markdown code block)."""
        body = yaml.safe_dump(dict(config), sort_keys=False, default_flow_style=False)
        self.text(tags.CONFIG_TEXT, "\n".join("    " + line for line in body.splitlines()), step)

    def hparams(self, hparams: Mapping[str, Any], metric_tags: Iterable[str]) -> None:
        """This run's row in TensorBoard's HParams dashboard: ``hparams`` (``{dotted key: value}``; None
        and other non-scalars become text) and the scalar tags shown as its metrics (TensorBoard reads
        their values from this run's own curves)."""
        clean = {k: v if isinstance(v, bool | int | float | str) else str(v) for k, v in hparams.items()}
        exp, ssi, sei = hparams_summary(clean, dict.fromkeys(metric_tags, 0.0))
        writer = self._writer._get_file_writer()
        for summary in (exp, ssi, sei):
            writer.add_summary(summary)

    # video --------------------------------------------------------------------------------------

    def video(self, frames: np.ndarray, step: int, fps: int = 30, name: str | None = None) -> Path:
        """Write ``frames`` as an mp4 to ``run_dir/videos/`` and log its middle frame as an image.

        Args:
            frames: uint8 array (T, H, W, 3), e.g. from ``env.render()`` with ``render_mode="rgb_array"``.
            step: env step for the image; also names the file ``step_<step>.mp4`` unless ``name`` is given.
            fps: frames per second of the mp4.

        Returns:
            The mp4 path.
        """
        frames = check_frames(frames)
        path = write_mp4(frames, self.run_dir / "videos" / (name or f"step_{int(step):09d}.mp4"), fps)
        self._writer.add_image(tags.EVAL_VIDEO_FRAME, frames[len(frames) // 2], int(step), dataformats="HWC")
        self.text(tags.EVAL_VIDEO_PATH, str(path), step)
        return path

    # lifecycle ----------------------------------------------------------------------------------

    def flush(self) -> None:
        self._writer.flush()

    def close(self) -> None:
        self._writer.close()

    def __enter__(self) -> TBLogger:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def write_copied_from(dest: Path, source: Path, step: int) -> None:
    """Record in the copy ``dest`` that its events before env step ``step`` are those of ``source``."""
    rel = os.path.relpath(Path(source).resolve(), Path(dest).resolve())
    (Path(dest) / COPIED_FROM).write_text(json.dumps({"run": rel, "step": int(step)}, indent=1) + "\n")


def copied_from(run_dir: str | Path) -> tuple[Path, int] | None:
    """``(the run folder this one was copied from, the step it continues from)``, or None when it was not
    copied, or when that folder is no longer there (the earlier part's curves are then not read)."""
    path = Path(run_dir) / COPIED_FROM
    if not path.is_file():
        return None
    info = json.loads(path.read_text())
    source = (Path(run_dir) / info["run"]).resolve()
    return (source, int(info["step"])) if source.is_dir() else None


def run_parts(run_dir: str | Path) -> list[tuple[Path, int | None]]:
    """The folders whose event files make up a run, oldest first, each with the last step of its events that
    counts: for a copied run (:data:`COPIED_FROM`) its sources, each up to the step its copy continued from (a
    copy of a copy: the step of each copy), then ``run_dir`` itself (``None``: all of it)."""
    parts, seen, here = [], {Path(run_dir).resolve()}, Path(run_dir)
    while (link := copied_from(here)) is not None and link[0] not in seen:
        parts.append(link)
        seen.add(link[0])
        here = link[0]
    return [*parts[::-1], (Path(run_dir), None)]


def _accumulator(run_dir: str | Path):
    acc = EventAccumulator(str(run_dir), size_guidance={"scalars": 0, "tensors": 0, "images": 0})
    acc.Reload()
    return acc


def read_scalars(run_dir: str | Path) -> dict[str, list[tuple[int, float]]]:
    """All scalars of the event files in ``run_dir``: ``{tag: [(step, value), ...]}`` in write order; for a
    copied run (:data:`COPIED_FROM`), the source's scalars up to the step the copy continued from first."""
    out: dict[str, list[tuple[int, float]]] = {}
    for folder, until in run_parts(run_dir):
        acc = _accumulator(folder)
        for tag in acc.Tags().get("scalars", []):
            # an earlier part's points after the step its copy continued from were redone by the copy
            points = [(e.step, e.value) for e in acc.Scalars(tag)]
            out.setdefault(tag, []).extend(p for p in points if until is None or p[0] <= until)
    return out


def read_text(run_dir: str | Path, tag: str = tags.CONFIG_TEXT) -> list[str]:
    """Text summaries of ``tag`` (e.g. the config) in the event files of ``run_dir`` in step order (a copied
    run's source first, as :func:`read_scalars`)."""
    out = []
    for folder, until in run_parts(run_dir):
        acc = _accumulator(folder)
        available = acc.Tags().get("tensors", [])
        # SummaryWriter.add_text stores tag "x" as "x/text_summary"
        name = tag if tag in available else f"{tag}/text_summary"
        if name not in available:
            continue
        # by step: TensorBoard reads a folder's event files in name order, and two files one process opened
        # within a second are named by a counter (".9" sorts after ".10")
        events = sorted(acc.Tensors(name), key=lambda e: (e.step, e.wall_time))
        for event in events:
            if until is None or event.step <= until:
                out.extend(v.decode() for v in event.tensor_proto.string_val)
    return out
