"""A run folder's config file: ``config.yaml`` beside the event files and ``checkpoints/``.

``climb train`` and every trial of ``climb sweep`` write it before the run starts, so that the folder says
how it was made (``climb train RUN/config.yaml --resume RUN`` continues it).
"""

from __future__ import annotations

import datetime as _dt
import os
from pathlib import Path
from typing import Any

import yaml

from cluster.config.loader import config_to_dict

__all__ = ["write_run_config"]


def write_run_config(run_dir: Path, cfg: Any, where: str) -> None:
    """Create the run folder and write its config.yaml, keeping an earlier part's config under
    ``config.until-<time>.yaml`` when it differs.

    Raises:
        ValueError: the folder cannot be written (one line naming ``where``, the setting that chose it).
    """
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
        probe = run_dir / f".write-test-{os.getpid()}"
        probe.write_text("")
        probe.unlink()
    except OSError as err:
        raise ValueError(f"{where}: cannot write the run folder {run_dir}: {err.strerror or err}") from None
    config_file, text = run_dir / "config.yaml", yaml.safe_dump(config_to_dict(cfg), sort_keys=False)
    if config_file.is_file() and config_file.read_text() != text:
        # a resume with other settings: keep the config the earlier part of the run used
        stamp = _dt.datetime.fromtimestamp(config_file.stat().st_mtime, _dt.UTC).strftime("%Y%m%d-%H%M%S")
        kept, n = run_dir / f"config.until-{stamp}.yaml", 1
        while kept.exists():
            n += 1
            kept = run_dir / f"config.until-{stamp}-{n}.yaml"
        config_file.replace(kept)
    config_file.write_text(text)
