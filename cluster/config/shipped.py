"""The experiments that ship with the package (``cluster/configs/*.yaml``, package data of the wheel).

In the repository ``configs/`` is a link to that folder, so ``climb train configs/default.yaml`` and
``climb train default`` read the same file. After ``pip install climb-rl`` only the name works::

    climb configs                       # list them, with the first line of each file's header
    climb configs show default > my.yaml
    climb train default                 # a name ...
    climb train my.yaml                 # ... or a path

A path that exists always wins over a shipped name, so a local ``default.yaml`` is never shadowed.
"""

from __future__ import annotations

from pathlib import Path

from cluster.errors import ConfigError

__all__ = ["CONFIG_DIR", "describe", "names", "path_of", "resolve"]

CONFIG_DIR = Path(__file__).resolve().parents[1] / "configs"
"""Folder of the shipped experiment files."""

_SUFFIXES = (".yaml", ".yml")


def names() -> list[str]:
    """Names of the shipped experiments (file names without ``.yaml``), sorted."""
    return sorted(p.stem for p in CONFIG_DIR.iterdir() if p.suffix in _SUFFIXES and p.is_file())


def _lookup(name: str) -> Path | None:
    stem = name[: -len(Path(name).suffix)] if name.endswith(_SUFFIXES) else name
    if not stem or "/" in stem or "\\" in stem:
        return None
    for suffix in _SUFFIXES:
        candidate = CONFIG_DIR / f"{stem}{suffix}"
        if candidate.is_file():
            return candidate
    return None


def path_of(name: str) -> Path:
    """File of the shipped experiment ``name`` (``default`` or ``default.yaml``).

    Raises:
        ConfigError: no shipped experiment has that name (the message lists them).
    """
    found = _lookup(name)
    if found is None:
        raise ConfigError(f"config: {name!r} is not a shipped experiment; they are: {', '.join(names())}")
    return found


def resolve(config: str | Path) -> Path:
    """The file that ``climb train CONFIG`` reads: CONFIG itself when it exists, else a shipped name.

    Raises:
        ConfigError: neither a file nor a shipped name (the message lists the names).
    """
    path = Path(config)
    if path.is_file():
        return path
    found = _lookup(str(config))
    if found is not None:
        return found
    raise ConfigError(
        f"config: file {str(config)!r} does not exist, and it is not the name of a shipped experiment "
        f"(`climb configs` lists them: {', '.join(names())})"
    )


def describe(name: str) -> str:
    """First line of the experiment file's leading comment ('' when it has none)."""
    for line in path_of(name).read_text().splitlines():
        stripped = line.strip()
        if not stripped:
            continue
        return stripped.lstrip("#").strip() if stripped.startswith("#") else ""
    return ""
