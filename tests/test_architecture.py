"""The shape of the code (shared/DESIGN.md): import arrows, no cycles, short functions and files.

These read the sources with :mod:`ast`; nothing is imported or run.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("climb", "algos", "curricula", "cluster")
#: Longest function (lines, decorators excluded) outside the pure maths listed in LONG_FUNCTIONS.
MAX_FUNCTION_LINES = 60
#: Longest module without a reason stated in its docstring (a paragraph that starts with "Long file:").
MAX_FILE_LINES = 500
#: Functions allowed to be longer, each with its reason.
LONG_FUNCTIONS: dict[str, str] = {
    "climb.geometry.upper_envelope": "pure maths: the vectorised upper envelope of the terrain boxes, one "
                                     "NumPy pass that reads best in one piece",
}


def modules() -> dict[str, Path]:
    """``{"cluster.runtime.run": path, ...}`` of every module of the four packages."""
    out = {}
    for package in PACKAGES:
        for path in sorted((REPO / package).rglob("*.py")):
            parts = path.relative_to(REPO).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            out[name] = path
    return out


MODULES = modules()


def imported_project_modules(path: Path, module: str, top_level_only: bool = False) -> set[str]:
    """Project modules that ``module`` imports (``from cluster.outputs import tags`` counts as
    cluster.outputs.tags)."""
    tree = ast.parse(path.read_text())
    nodes = tree.body if top_level_only else list(ast.walk(tree))
    found: set[str] = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative import
                pkg = module.split(".")[: len(module.split(".")) - node.level]
                base = ".".join(pkg + ([base] if base else []))
            found.add(base)
            found.update(f"{base}.{alias.name}" for alias in node.names)
    return {name for name in found if name in MODULES and name != module}


def import_graph() -> dict[str, set[str]]:
    return {name: imported_project_modules(path, name) for name, path in MODULES.items()}


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle ``[a, b, ..., a]``, or None."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state:
                cycle = visit(nxt)
                if cycle:
                    return cycle
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state:
            cycle = visit(node)
            if cycle:
                return cycle
    return None


def test_the_cycle_finder_finds_a_cycle():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set(), "c": {"a", "b"}}) is None


def test_no_import_cycle_in_the_project():
    """Imports inside functions count too: a cycle hidden in a function is still a cycle."""
    graph = import_graph()
    assert len(graph) > 40
    assert find_cycle(graph) is None, " -> ".join(find_cycle(graph))


@pytest.mark.parametrize("package, allowed", [
    ("climb", {"climb"}),
    ("curricula", {"curricula"}),
    ("algos", {"algos"}),
    ("cluster", {"cluster", "algos", "curricula", "climb"}),
])
def test_arrows_between_the_packages_point_one_way(package, allowed):
    """cluster -> algos, curricula, climb; the other three import nothing of the rest."""
    for name, deps in import_graph().items():
        if name.split(".")[0] == package:
            wrong = {d for d in deps if d.split(".")[0] not in allowed}
            assert not wrong, f"{name} imports {sorted(wrong)}"


@pytest.mark.parametrize("room, allowed", [
    ("config", {"config", "errors"}),
    ("outputs", {"outputs", "config", "errors"}),
    ("runtime", {"runtime", "outputs", "config", "errors"}),
])
def test_the_rooms_of_cluster_point_one_way(room, allowed):
    """Inside cluster: commands -> runtime -> outputs -> config (and errors, which all may use)."""
    for name, deps in import_graph().items():
        if name.startswith(f"cluster.{room}."):
            wrong = {d for d in deps if d.startswith("cluster.") and d.split(".")[1] not in allowed}
            assert not wrong, f"{name} imports {sorted(wrong)}"


def test_cluster_modules_import_at_the_top():
    """Only the CLI imports inside functions (its docstring says why: `climb --help` without torch)."""
    for name, path in MODULES.items():
        if not name.startswith("cluster.") or name == "cluster.commands.cli":
            continue
        tree = ast.parse(path.read_text())
        top = set(map(id, tree.body))
        inner = [n.lineno for n in ast.walk(tree)
                 if isinstance(n, ast.Import | ast.ImportFrom) and id(n) not in top]
        assert not inner, f"{path.relative_to(REPO)}: imports inside functions at lines {inner}"


def test_algorithm_names_appear_in_cluster_only_in_the_registry():
    pattern = re.compile(r"""["'](trpo|ddpg)["']""")
    offenders = [f"{path.relative_to(REPO)}:{i}" for name, path in MODULES.items()
                 if name.startswith("cluster.") and name != "cluster.config.registry"
                 for i, line in enumerate(path.read_text().splitlines(), 1) if pattern.search(line)]
    assert not offenders, offenders


#: The fields that hold a name the code spells, per node type (a string constant counts when it could be one).
NAME_FIELDS = {ast.Name: ("id",), ast.Attribute: ("attr",), ast.FunctionDef: ("name",),
               ast.AsyncFunctionDef: ("name",), ast.ClassDef: ("name",), ast.arg: ("arg",),
               ast.keyword: ("arg",), ast.alias: ("name", "asname"), ast.Constant: ("value",)}


def _identifiers(tree: ast.AST):
    """``(line, name)`` of every name the code spells: variables, attributes, definitions, arguments,
    keywords, imports, and string constants that could be one (dict keys such as ``"level"``)."""
    for node in ast.walk(tree):
        for field in NAME_FIELDS.get(type(node), ()):
            value = getattr(node, field)
            if isinstance(value, str) and value.isidentifier():
                yield getattr(node, "lineno", 0), value


def test_the_algorithms_know_no_levels():
    """algos/ collects with generic per-env reset options; levels are the curricula's word, and the
    cluster's worker hands the options on as each episode's ``level``."""
    offenders = [f"{path.relative_to(REPO)}:{line} {name}" for module, path in MODULES.items()
                 if module.split(".")[0] == "algos"
                 for line, name in _identifiers(ast.parse(path.read_text())) if "level" in name.lower()]
    assert not offenders, offenders


def _functions(tree: ast.AST, prefix: str = ""):
    for node in ast.iter_child_nodes(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            yield f"{prefix}{node.name}", node
            yield from _functions(node, f"{prefix}{node.name}.")
        elif isinstance(node, ast.ClassDef):
            yield from _functions(node, f"{prefix}{node.name}.")


def test_no_long_functions():
    long = []
    for name, path in MODULES.items():
        for qual, node in _functions(ast.parse(path.read_text())):
            lines = node.end_lineno - node.lineno + 1
            key = f"{name}.{qual}"
            if lines > MAX_FUNCTION_LINES and key not in LONG_FUNCTIONS:
                long.append(f"{key} ({lines} lines)")
    assert not long, f"functions over {MAX_FUNCTION_LINES} lines: {long}"


def test_long_files_say_why():
    for path in MODULES.values():
        text = path.read_text()
        lines = len(text.splitlines())
        if lines > MAX_FILE_LINES:
            doc = ast.get_docstring(ast.parse(text)) or ""
            assert "Long file:" in doc, f"{path.relative_to(REPO)}: {lines} lines, no 'Long file:' reason"


SKIP_CALLS = re.compile(r"\bpytest\.(importorskip|skip)\(|\bmark\.(skip|skipif)\b")


def test_no_test_skips_itself():
    # The dev extras (sb3-contrib and SB3 for the lockstep tests, matplotlib, ...) are part of `make test`:
    # a missing one must fail the suite, not skip the tests that compare against it.
    offenders = [f"{path.relative_to(REPO)}:{n}" for path in sorted((REPO / "tests").rglob("*.py"))
                 for n, line in enumerate(path.read_text().splitlines(), 1)
                 if SKIP_CALLS.search(line) and path.name != "test_architecture.py"]
    assert not offenders, f"tests that skip: {offenders}"
