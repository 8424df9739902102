"""Machine description shared by the benchmark reports (benchmarks/ is not a package: scripts import this
module from their own folder, which Python puts first on sys.path when a script is run)."""

from __future__ import annotations

import platform
from pathlib import Path


def cpu_model() -> str:
    """The CPU's model name from /proc/cpuinfo (``platform.processor()`` where there is none)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine() -> dict:
    """``nproc``, ``cpu``, ``python``, ``torch`` version and the 1/5/15-minute ``load`` average, now."""
    import os

    import torch

    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    return {"nproc": os.cpu_count(), "cpu": cpu_model(), "python": platform.python_version(),
            "torch": torch.__version__, "load": load}


def fmt_load(m: dict) -> str:
    """``machine()["load"]`` as ``0.93/1.00/1.00``."""
    return "/".join(f"{x:.2f}" for x in m["load"])


def write_report(out: str | Path, lines: list[str]) -> None:
    """Write a report's markdown lines to ``out`` (creating its folder) and print them."""
    text = "\n".join(lines) + "\n"
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    Path(out).write_text(text)
    print(text, end="")
