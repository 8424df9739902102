"""Import a script of the repository that is not in a package (docker/) as a module; the repository's root.

(benchmarks/ is a package: its tests import it, ``from benchmarks import level_grid``.)"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

REPO = Path(__file__).resolve().parents[1]


def load_script(path: str) -> ModuleType:
    """The module of ``REPO / path`` (e.g. ``docker/validate_kuberay.py``), registered in ``sys.modules``
    under its stem so that dataclasses and pickling inside it find it."""
    file = REPO / path
    spec = importlib.util.spec_from_file_location(file.stem, file)
    module = importlib.util.module_from_spec(spec)
    sys.modules[file.stem] = module
    spec.loader.exec_module(module)
    return module
