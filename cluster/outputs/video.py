"""Writing rendered frames as an mp4 a person can watch (imageio + the ffmpeg inside imageio-ffmpeg)."""

from __future__ import annotations

from pathlib import Path

import imageio.v2 as imageio
import numpy as np

__all__ = ["check_frames", "write_mp4"]


def check_frames(frames: np.ndarray) -> np.ndarray:
    """``frames`` as a uint8 array (T, H, W, 3) with T >= 1, or ValueError naming what is wrong."""
    frames = np.asarray(frames)
    if frames.ndim != 4 or frames.shape[-1] != 3 or frames.shape[0] < 1:
        raise ValueError(f"frames: shape {frames.shape} must be (T, H, W, 3) with T >= 1")
    if frames.dtype != np.uint8:
        raise ValueError(f"frames: dtype {frames.dtype} must be uint8")
    return frames


def write_mp4(frames: np.ndarray, path: str | Path, fps: float) -> Path:
    """Write uint8 frames (T, H, W, 3) as an H.264 mp4; returns the path (parent folders are made).

    H.264 needs even frame sizes: odd ones are padded by repeating the last row / column.
    ``macro_block_size=1``: no resizing to multiples of 16 (and no warning about it).
    """
    frames = check_frames(frames)
    pad_h, pad_w = frames.shape[1] % 2, frames.shape[2] % 2
    if pad_h or pad_w:
        frames = np.pad(frames, ((0, 0), (0, pad_h), (0, pad_w), (0, 0)), mode="edge")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    imageio.mimwrite(path, list(frames), fps=fps, macro_block_size=1)
    return path
