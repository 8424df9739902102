"""Curriculum kinds by name, for the config's ``curriculum`` section.

``KINDS`` maps a kind to ``"module:Class"``; classes are imported lazily so that adding a scheduler
is one line here. Each class is constructed as ``Class(options, **params)``.
"""

from __future__ import annotations

import importlib
from typing import Any

from curricula.base import Curriculum

KINDS: dict[str, str] = {
    "fixed": "curricula.fixed:FixedLevel",
}


def make_curriculum(kind: str, options: dict[str, Any] | None = None,
                    params: dict[str, Any] | None = None) -> Curriculum:
    """Build the curriculum ``kind`` with its initial level ``options`` and extra ``params``.

    Raises:
        ValueError: unknown kind, or parameters the class rejects.
    """
    if kind not in KINDS:
        raise ValueError(f"kind: {kind!r} is not one of {', '.join(map(repr, sorted(KINDS)))}")
    module_name, class_name = KINDS[kind].split(":")
    cls = getattr(importlib.import_module(module_name), class_name)
    try:
        return cls(options or {}, **(params or {}))
    except TypeError as err:
        raise ValueError(f"params: {params!r} are not accepted by curriculum kind {kind!r}: {err}") from None
