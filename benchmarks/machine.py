"""What the benchmark reports say of the machine they ran on: CPU model, core count, load, versions."""

from __future__ import annotations

import os
import platform
from collections.abc import Sequence
from importlib import metadata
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


def version(package: str) -> str:
    """The installed version of a distribution (``stable-baselines3``), read without importing it."""
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return "not installed"


def machine() -> dict:
    """``nproc``, ``cpu``, ``python``, ``torch`` version and the 1/5/15-minute ``load`` average, now."""
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    return {"nproc": os.cpu_count(), "cpu": cpu_model(), "python": platform.python_version(),
            "torch": version("torch"), "load": load}


def fmt_load(m: dict) -> str:
    """``machine()["load"]`` as ``0.93/1.00/1.00``."""
    return "/".join(f"{x:.2f}" for x in m["load"])


def describe(m: dict, packages: Sequence[str] = ()) -> str:
    """``nproc=2, CPU: <model>; Python 3.12.3, torch 2.13.0`` and the versions of ``packages`` after them."""
    versions = [f"Python {m['python']}", f"torch {m['torch']}", *(f"{p} {version(p)}" for p in packages)]
    return f"nproc={m['nproc']}, CPU: {m['cpu']}; " + ", ".join(versions)
