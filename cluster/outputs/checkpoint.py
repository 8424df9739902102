"""Atomic, safely loadable training checkpoints.

Layout of a run folder::

    run_dir/checkpoints/ckpt_000010.pt     the state (torch.save of plain containers and tensors)
    run_dir/checkpoints/ckpt_000010.json   sidecar for people and tools: iteration, format version,
                                           creation time, byte size of the .pt, and the state's
                                           ``config`` / ``counters`` entries when present

Writing: the payload goes to a temporary file in the same folder, is flushed and ``fsync``-ed, then
``os.replace``-d onto its final name (atomic on POSIX), and the folder is ``fsync``-ed. A crash or a
Ctrl-C (KeyboardInterrupt) during the write therefore leaves either the previous checkpoints or the
complete new one, never half a file; the temporary file is removed. Only the newest ``keep`` are kept.
When a run writes one (every N iterations, every M minutes) is :class:`CheckpointSchedule`'s to say.

Reading: ``torch.load(weights_only=True)`` only, so loading a checkpoint never runs arbitrary pickled
code. The state may therefore only hold dict, list, tuple, str, int, float, bool, None, bytes and
torch tensors. NumPy arrays are accepted when saving: they are stored as tensors in a small tagged
dict and come back as NumPy arrays of the same dtype and shape; NumPy scalars become Python numbers.
Anything else (a dataclass, a module, an RNG object) is refused at save time with the path of the
offending entry: convert it first (``cluster.config.loader.config_to_dict``,
``Generator.bit_generator.state``).

A missing file, a truncated file, a file that is not a checkpoint of this project ("foreign"), or one
from a newer format version raises :class:`CheckpointError` with a message that says which.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import re
import tempfile
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

from cluster.errors import CheckpointError

__all__ = [
    "FORMAT_MARKER",
    "FORMAT_VERSION",
    "CheckpointError",
    "CheckpointSchedule",
    "checkpoint_info",
    "checkpoint_path",
    "latest_checkpoint",
    "list_checkpoints",
    "load_checkpoint",
    "save_checkpoint",
    "set_aside_newer",
]

FORMAT_MARKER = "climb-rl-checkpoint"
"""Written into every checkpoint; a file without it is foreign."""
FORMAT_VERSION = 1
"""Bumped when the payload layout changes; files from a newer version are refused."""
CHECKPOINT_DIR = "checkpoints"

_NDARRAY_TAG = "__climb_ndarray__"
_NAME_RE = re.compile(r"^ckpt_(\d{6,})\.pt$")
_PLAIN = (str, int, float, bool, bytes, type(None))


# ------------------------------------------------------------------------------------------------
# encoding to / from weights_only-safe containers
# ------------------------------------------------------------------------------------------------


def _encode(value: Any, where: str) -> Any:

    if isinstance(value, torch.Tensor):
        return value.detach().cpu()
    if isinstance(value, np.ndarray):
        if value.dtype == object or value.dtype.kind in "USVM":
            raise CheckpointError(f"{where}: a numpy array of dtype {value.dtype} cannot be stored")
        # copy only when torch cannot share the buffer (np.ascontiguousarray would turn 0-d into 1-d)
        if not value.flags.c_contiguous or not value.flags.writeable:
            value = value.copy(order="C")
        return {_NDARRAY_TAG: torch.from_numpy(value)}
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, _PLAIN):
        return value
    if isinstance(value, Mapping):
        out = {}
        for k, v in value.items():
            if not isinstance(k, (str, int)):
                raise CheckpointError(f"{where}: key {k!r} must be a str or int")
            out[k] = _encode(v, f"{where}[{k!r}]")
        return out
    if isinstance(value, tuple):
        return tuple(_encode(v, f"{where}[{i}]") for i, v in enumerate(value))
    if isinstance(value, list):
        return [_encode(v, f"{where}[{i}]") for i, v in enumerate(value)]
    raise CheckpointError(
        f"{where}: a {type(value).__module__}.{type(value).__qualname__} cannot be stored safely; "
        "convert it to tensors, numpy arrays, lists or plain numbers first"
    )


def _decode(value: Any) -> Any:
    if isinstance(value, dict):
        if len(value) == 1 and _NDARRAY_TAG in value:
            return value[_NDARRAY_TAG].numpy()
        return {k: _decode(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_decode(v) for v in value]
    if isinstance(value, tuple):
        return tuple(_decode(v) for v in value)
    return value


# ------------------------------------------------------------------------------------------------
# paths
# ------------------------------------------------------------------------------------------------


def checkpoint_path(run_dir: str | Path, iteration: int) -> Path:
    """``run_dir/checkpoints/ckpt_<iteration:06d>.pt``."""
    return Path(run_dir) / CHECKPOINT_DIR / f"ckpt_{iteration:06d}.pt"


def _checkpoint_dir(path: Path) -> Path:
    """A run folder's checkpoints/ subfolder, or the folder itself when it holds checkpoints."""
    sub = path / CHECKPOINT_DIR
    return sub if sub.is_dir() else path


def list_checkpoints(run_dir: str | Path) -> list[Path]:
    """Checkpoint files of a run folder (or of a checkpoints folder), oldest iteration first."""
    folder = _checkpoint_dir(Path(run_dir))
    if not folder.is_dir():
        return []
    found = []
    for p in folder.iterdir():
        m = _NAME_RE.match(p.name)
        if m and p.is_file():
            found.append((int(m.group(1)), p))
    return [p for _, p in sorted(found)]


def latest_checkpoint(run_dir: str | Path) -> Path | None:
    """The newest checkpoint file of a run folder, or None when there is none."""
    found = list_checkpoints(run_dir)
    return found[-1] if found else None


def set_aside_newer(run_dir: str | Path, iteration: int) -> Path | None:
    """Move the checkpoints of iterations after ``iteration`` into ``checkpoints/superseded-<UTC time>/``.

    Resuming from an older checkpoint starts a new branch of the run: without this, the abandoned
    branch's newer files would outrank the resumed run's own (``latest_checkpoint``, pruning to
    ``keep``). They are moved, not deleted. Returns the folder they went to, or None if there were none.
    """
    newer = [p for p in list_checkpoints(run_dir) if int(_NAME_RE.match(p.name).group(1)) > int(iteration)]
    if not newer:
        return None
    stamp = _dt.datetime.now(_dt.UTC).strftime("%Y%m%d-%H%M%S")
    dest = newer[0].parent / f"superseded-{stamp}"
    suffix = 1
    while dest.exists():
        suffix += 1
        dest = newer[0].parent / f"superseded-{stamp}-{suffix}"
    dest.mkdir()
    for p in newer:
        for f in (p, p.with_suffix(".json")):
            if f.exists():
                os.replace(f, dest / f.name)
    _fsync_dir(newer[0].parent)
    return dest


# ------------------------------------------------------------------------------------------------
# save
# ------------------------------------------------------------------------------------------------


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:  # some filesystems do not allow opening folders; the rename is still atomic
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _atomic_write(final: Path, write) -> None:
    """Write through ``write(file_object)`` into a temp file beside ``final``, fsync, then rename."""
    fd, tmp_name = tempfile.mkstemp(prefix=f".{final.name}.", suffix=".tmp", dir=final.parent)
    tmp = Path(tmp_name)
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, final)
    except BaseException:  # includes KeyboardInterrupt: never leave a partial file behind
        tmp.unlink(missing_ok=True)
        raise
    _fsync_dir(final.parent)


def save_checkpoint(run_dir: str | Path, iteration: int, state: Mapping[str, Any], keep: int = 3) -> Path:
    """Write ``state`` as checkpoint ``iteration`` of ``run_dir`` atomically; keep the newest ``keep``.

    Args:
        run_dir: run folder; the file goes to ``run_dir/checkpoints/ckpt_<iteration>.pt``.
        iteration: driver iteration (>= 0); saving the same iteration again replaces the file.
        state: mapping of plain containers, tensors and numpy arrays (see module docstring). Entries
            ``config`` (a plain dict) and ``counters`` (a dict of numbers) are copied to the JSON sidecar.
        keep: how many checkpoints to keep (>= 1); older files and their sidecars are deleted.

    Returns:
        The path of the written ``.pt`` file.

    Raises:
        ValueError: bad ``iteration`` or ``keep``.
        CheckpointError: the state holds something that cannot be loaded with ``weights_only=True``.
    """
    if isinstance(iteration, bool) or not isinstance(iteration, (int, np.integer)) or iteration < 0:
        raise ValueError(f"iteration: {iteration!r} is outside [0, inf)")
    if isinstance(keep, bool) or not isinstance(keep, int) or keep < 1:
        raise ValueError(f"keep: {keep!r} is outside [1, inf)")
    if not isinstance(state, Mapping):
        raise ValueError(f"state: {type(state).__name__} must be a dict")
    iteration = int(iteration)
    created = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
    payload = {
        "format": FORMAT_MARKER,
        "format_version": FORMAT_VERSION,
        "iteration": iteration,
        "created": created,
        "state": _encode(state, "state"),
    }
    final = checkpoint_path(run_dir, iteration)
    final.parent.mkdir(parents=True, exist_ok=True)
    _atomic_write(final, lambda f: torch.save(payload, f))

    sidecar = {
        "format": FORMAT_MARKER,
        "format_version": FORMAT_VERSION,
        "iteration": iteration,
        "created": created,
        "file": final.name,
        "bytes": final.stat().st_size,
    }
    for key in ("config", "counters"):
        if key in state:
            sidecar[key] = _json_safe(state[key])
    text = json.dumps(sidecar, indent=2, sort_keys=True)
    _atomic_write(final.with_suffix(".json"), lambda f: f.write(text.encode()))

    for old in list_checkpoints(final.parent)[:-keep]:
        old.unlink(missing_ok=True)
        old.with_suffix(".json").unlink(missing_ok=True)
    for stale in final.parent.glob(".ckpt_*.tmp"):  # left by a process killed with SIGKILL mid-write
        stale.unlink(missing_ok=True)
    return final


def _json_safe(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (torch.Tensor, np.ndarray)):
        return f"<array shape={tuple(value.shape)}>"
    if isinstance(value, float) and not np.isfinite(value):
        return str(value)
    if isinstance(value, bytes):
        return f"<{len(value)} bytes>"
    return value if isinstance(value, _PLAIN) else repr(value)


class CheckpointSchedule:
    """When a run writes its next checkpoint, and the writing.

    A checkpoint is due at the end of every ``every``-th iteration (0: never by count), and at the end of the
    first iteration that ends ``every_minutes`` of wall time after the last one was written, or after the
    schedule was made (0: never by time). :meth:`save` writes one (:func:`save_checkpoint`, keeping the newest
    ``keep``) and starts the minutes again.
    """

    def __init__(self, run_dir: str | Path, every: int, every_minutes: float, keep: int) -> None:
        self.run_dir, self.every, self.every_minutes, self.keep = Path(run_dir), every, every_minutes, keep
        #: ``time.monotonic()`` of the last write (or of the schedule's start)
        self.saved_at = time.monotonic()

    def due(self, iteration: int) -> bool:
        """Whether the iteration that has just ended (``iteration``, counted from 1) writes a checkpoint."""
        minutes = self.every_minutes
        overdue = bool(minutes) and time.monotonic() - self.saved_at >= 60.0 * minutes
        return overdue or (bool(self.every) and iteration % self.every == 0)

    def save(self, iteration: int, state: Mapping[str, Any]) -> Path:
        """Write ``state`` as checkpoint ``iteration``; its path."""
        path = save_checkpoint(self.run_dir, iteration, state, keep=self.keep)
        self.saved_at = time.monotonic()
        return path


# ------------------------------------------------------------------------------------------------
# load
# ------------------------------------------------------------------------------------------------


def _resolve(path_or_run_dir: str | Path) -> Path:
    path = Path(path_or_run_dir)
    if path.is_dir():
        found = latest_checkpoint(path)
        if found is None:
            raise CheckpointError(f"{path}: no checkpoint (ckpt_*.pt) here or in {CHECKPOINT_DIR}/")
        return found
    if not path.exists():
        raise CheckpointError(f"{path}: checkpoint file does not exist")
    return path


def _sidecar_size_note(path: Path) -> str:
    """`` (N bytes, the sidecar says M)`` when the sidecar records another size, else ``""``."""
    try:
        expected = json.loads(path.with_suffix(".json").read_text()).get("bytes")
    except (OSError, ValueError, AttributeError):
        return ""
    size = path.stat().st_size
    if isinstance(expected, int) and size != expected:
        return f" ({size} bytes, the sidecar says {expected})"
    return ""


def _read_payload(path: Path, mmap: bool = False) -> dict[str, Any]:
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True, mmap=mmap)
    except Exception as err:  # torch raises RuntimeError, UnpicklingError, EOFError, ... depending on damage
        text = " ".join(str(err).split())
        if "weights_only" in text or "Unsupported global" in text:
            reason = "it contains pickled objects that are not allowed (refusing to unpickle arbitrary code)"
            raise CheckpointError(f"{path}: cannot load checkpoint: {reason} ({text[:200]})") from None
        # The sidecar's byte count tells a truncated checkpoint (a copy cut short, a full disk) apart
        # from a file that never was one. It is only consulted on failure: a sidecar left stale by a
        # crash between the two renames must not block a checkpoint that loads fine.
        note = _sidecar_size_note(path)
        if note:
            raise CheckpointError(f"{path}: truncated or modified checkpoint{note}") from None
        reason = "the file is truncated, corrupted or not a torch file"
        raise CheckpointError(f"{path}: cannot load checkpoint: {reason} ({text[:200]})") from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT_MARKER:
        raise CheckpointError(f"{path}: foreign file, not a climb-rl checkpoint (no {FORMAT_MARKER} marker)")
    version = payload.get("format_version")
    if not isinstance(version, int) or version > FORMAT_VERSION:
        raise CheckpointError(
            f"{path}: checkpoint format version {version!r} is newer than this code's {FORMAT_VERSION}"
        )
    if not isinstance(payload.get("state"), dict):
        raise CheckpointError(f"{path}: checkpoint has no state dict")
    return payload


def load_checkpoint(path_or_run_dir: str | Path) -> dict[str, Any]:
    """Load a checkpoint file, or the newest checkpoint of a run folder, and return its state dict.

    NumPy arrays saved in the state come back as NumPy arrays, tensors as CPU tensors.

    Raises:
        CheckpointError: missing, truncated, foreign or newer-format file.
    """
    path = _resolve(path_or_run_dir)
    return _decode(_read_payload(path)["state"])


def checkpoint_info(path_or_run_dir: str | Path) -> dict[str, Any]:
    """Header of a checkpoint without its state: ``{path, iteration, created, format_version}``.

    Validates the file like :func:`load_checkpoint` but memory-maps the tensors instead of reading
    them, so checking a checkpoint with a large replay buffer is cheap.
    """
    path = _resolve(path_or_run_dir)
    payload = _read_payload(path, mmap=True)
    return {
        "path": path,
        "iteration": payload["iteration"],
        "created": payload["created"],
        "format_version": payload["format_version"],
    }
