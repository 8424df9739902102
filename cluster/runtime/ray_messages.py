"""Ray's messages about its own processes, kept out of the user's terminal and in the run folder.

A Ray driver prints every error message that Ray's control plane pushes to it (a thread of
``ray._private.worker``), as ``(raylet) ...`` lines. When a node dies, that is a notice such as
``Raylet is terminated. Termination is unexpected. ...`` followed by the dead raylet's last log lines and a
state dump: about 80 lines in the middle of the progress bar, which say nothing the run's own one-line
warnings (``rollout worker 1 did not come back ...``) do not. :func:`keep_ray_messages` shortens each such
message on the terminal to its first line and the number of lines left out, and appends the whole message
to ``ray_messages.log`` in the run folder (Ray's own logs, ``/tmp/ray/session_*/logs``, keep them too).
Every other line the driver prints (the actors' own output) is left as it is.

It wraps a private function of Ray's; when Ray has no such function, nothing changes.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import ray._private.worker as ray_worker

__all__ = ["FIRST_LINE_CHARS", "keep_ray_messages"]

#: the most of a message's first line shown on the terminal
FIRST_LINE_CHARS = 200


def keep_ray_messages(path: Path) -> Callable[[], None]:
    """Shorten the ``(raylet)`` messages this driver prints, keep them whole in ``path``; returns the
    function that puts Ray's printing back."""
    original = getattr(ray_worker, "print_to_stdstream", None)
    if not callable(original):
        return lambda: None
    path = Path(path)

    def shortened(data: dict[str, Any], *args: Any, **kwargs: Any) -> Any:
        if data.get("pid") != "raylet":
            return original(data, *args, **kwargs)
        lines = [line for message in data.get("lines", ()) for line in str(message).splitlines()]
        try:
            with path.open("a", encoding="utf-8") as f:
                f.write("\n".join(lines) + "\n\n")
        except OSError:  # nowhere to keep it: print it whole
            return original(data, *args, **kwargs)
        return original({**data, "lines": [_summary(lines, path)]}, *args, **kwargs)

    ray_worker.print_to_stdstream = shortened

    def restore() -> None:
        with contextlib.suppress(AttributeError):
            if ray_worker.print_to_stdstream is shortened:
                ray_worker.print_to_stdstream = original

    return restore


def _summary(lines: list[str], path: Path) -> str:
    """A message's first non-empty line (cut to :data:`FIRST_LINE_CHARS`) and where the rest went."""
    shown = [line.strip() for line in lines if line.strip()]
    if not shown:
        return ""
    first = shown[0] if len(shown[0]) <= FIRST_LINE_CHARS else shown[0][:FIRST_LINE_CHARS - 3] + "..."
    if len(shown) == 1 and first == shown[0]:
        return first
    return f"{first} [the whole message, {len(shown)} lines: {path}]"
