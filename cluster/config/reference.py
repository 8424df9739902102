"""The config reference (docs/config.md), generated from the config dataclasses' field docstrings.

Field docstrings (the string literal under each field, in ``cluster.config.sections`` and ``algos.config``)
are not kept at runtime, so they are read with :mod:`ast`. ``python -m cluster.config.reference`` rewrites the
part of docs/config.md between its two marker lines; ``python -m cluster.config.reference --check`` (and a
test) fails when that part is stale.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import sys
import textwrap
from pathlib import Path
from typing import Any

import yaml

from algos import config as algos_config
from cluster.config import registry
from cluster.config.sections import (
    CheckpointConfig,
    CurriculumConfig,
    EnvConfig,
    LoggingConfig,
    TrainConfig,
    TransferConfig,
    WorkersConfig,
)
from cluster.config.typed import field_default, to_plain

__all__ = ["DOC", "field_docs", "main", "reference_markdown", "render_doc"]

DOC = Path(__file__).resolve().parents[2] / "docs" / "config.md"
BEGIN = "<!-- BEGIN GENERATED: python -m cluster.config.reference -->"
END = "<!-- END GENERATED -->"


def field_docs(cls: type) -> dict[str, tuple[str, Any, str]]:
    """``{field: (type text, default, docstring)}`` of a config dataclass, read from its source.

    A field without a docstring has ``""``; ClassVars (e.g. ``RENAMED_KEYS``) are not fields.
    """
    tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    body = tree.body[0].body
    docs: dict[str, str] = {}
    for node, nxt in zip(body, body[1:] + [None], strict=True):
        if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            is_doc = (isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant)
                      and isinstance(nxt.value.value, str))
            docs[node.target.id] = " ".join(nxt.value.value.split()) if is_doc else ""
    return {f.name: (str(f.type), field_default(f), docs.get(f.name, "")) for f in dataclasses.fields(cls)}


def _md_default(value: Any) -> str:
    if value is dataclasses.MISSING:
        return "(required)"
    if value is None:
        return "`null`"
    if isinstance(value, bool):
        return f"`{str(value).lower()}`"
    if isinstance(value, (tuple, list, dict)):  # as a YAML flow value, the way a config file writes it
        return f"`{yaml.safe_dump(to_plain(value), default_flow_style=True, width=10**6).strip()}`"
    if isinstance(value, str):
        return f"`{value}`" if value else "`''`"
    return f"`{value!r}`"


def _md_text(doc: str) -> str:
    """Docstring text -> one markdown table cell (RST ``code`` -> `code`, pipes escaped)."""
    return doc.replace("``", "`").replace("|", "\\|")


def _md_rows(cls: type, prefix: str, default: Any = None) -> list[str]:
    """One table row per field; a nested dataclass gives one row per field of its own (recursively)."""
    rows = []
    for name, (_type, declared, doc) in field_docs(cls).items():
        value = declared if default is None else getattr(default, name)
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            rows.extend(_md_rows(type(value), f"{prefix}{name}.", value))
        else:
            rows.append(f"| `{prefix}{name}` | {_md_default(value)} | {_md_text(doc)} |")
    return rows


def reference_markdown() -> str:
    """Markdown tables of every config field (key, default, documentation), generated from the source."""
    header = ["| key | default | meaning |", "|---|---|---|"]
    names = ", ".join(f"`{n}`" for n in registry.ALGORITHMS)
    parts = ["#### top level\n\n" + "\n".join(header + [
        "| `name` | `experiment` | Experiment name (run folder prefix and TensorBoard text). |",
        f"| `algo.name` | `{registry.DEFAULT}` | The algorithm: one of {names} "
        "(cluster/config/registry.py). |",
    ])]
    sections: list[tuple[str, type, str]] = [("env", EnvConfig, "env.")]
    sections += [(f"algo (name: {n})", e.config_class, "algo.") for n, e in registry.ALGORITHMS.items()]
    sections += [
        ("exploration", algos_config.ExplorationConfig, "exploration."),
        ("workers", WorkersConfig, "workers."),
        ("train", TrainConfig, "train."),
        ("checkpoint", CheckpointConfig, "checkpoint."),
        ("logging", LoggingConfig, "logging."),
        ("curriculum", CurriculumConfig, "curriculum."),
        ("transfer", TransferConfig, "transfer."),
    ]
    for title, cls, prefix in sections:
        parts.append(f"#### {title}\n\n" + "\n".join(header + _md_rows(cls, prefix)))
    return "\n\n".join(parts) + "\n"


def render_doc(text: str) -> str:
    """``text`` (docs/config.md) with the part between the marker lines replaced by the reference."""
    try:
        head, rest = text.split(BEGIN, 1)
        _, tail = rest.split(END, 1)
    except ValueError:
        raise ValueError(f"{DOC}: the marker lines {BEGIN!r} and {END!r} are missing") from None
    return f"{head}{BEGIN}\n\n{reference_markdown()}\n{END}{tail}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m cluster.config.reference",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="exit 1 when docs/config.md is stale")
    args = parser.parse_args(argv)
    text = DOC.read_text()
    fresh = render_doc(text)
    if args.check:
        if fresh != text:
            print(f"{DOC} is stale: run python -m cluster.config.reference", file=sys.stderr)
            return 1
        return 0
    DOC.write_text(fresh)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
