"""The house's rules, read from the imports of every module (see
docs/architecture.md): each layer imports only those below it, and no two modules import
each other, directly or round a circle."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import neural_homeostat

PACKAGE = Path(neural_homeostat.__file__).parent


def _modules() -> dict[str, Path]:
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = path
    return out


MODULES = _modules()


def _imports(path: Path) -> set[str]:
    """The package's modules that the file imports, anywhere in its body (a name
    imported from a package counts as its submodule where one is so called)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
            found.update(f"{node.module}.{a.name}" for a in node.names
                         if f"{node.module}.{a.name}" in MODULES)
        elif isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
    return {name for name in found if name in MODULES}


GRAPH = {name: _imports(path) for name, path in MODULES.items()}


def _in(name: str, package: str) -> bool:
    return name == package or name.startswith(package + ".")


# (package, what it must not import)
RULES = [
    ("neural_homeostat.runs", ["neural_homeostat.training", "neural_homeostat.experiments",
                               "neural_homeostat.envs", "neural_homeostat.composer",
                               "neural_homeostat.agents", "neural_homeostat.cli",
                               "neural_homeostat.hydra_cli",
                               "neural_homeostat.diagnostics"]),
    ("neural_homeostat.training", ["neural_homeostat.cli", "neural_homeostat.hydra_cli",
                                   "neural_homeostat.experiments",
                                   "neural_homeostat.diagnostics"]),
    ("neural_homeostat.homeostasis", ["neural_homeostat.composer", "neural_homeostat.envs",
                                      "neural_homeostat.training",
                                      "neural_homeostat.runs"]),
    ("neural_homeostat.envs", ["neural_homeostat.training", "neural_homeostat.experiments",
                               "neural_homeostat.runs"]),
]


@pytest.mark.parametrize("package, forbidden", RULES, ids=[r[0] for r in RULES])
def test_a_layer_imports_none_above_it(package, forbidden):
    wrong = sorted(f"{m} -> {i}" for m, imported in GRAPH.items() if _in(m, package)
                   for i in imported if any(_in(i, f) for f in forbidden))
    assert wrong == []


def test_nothing_but_the_tools_imports_the_tools():
    wrong = sorted(f"{m} -> {i}" for m, imported in GRAPH.items()
                   if not _in(m, "neural_homeostat.diagnostics")
                   for i in imported if _in(i, "neural_homeostat.diagnostics"))
    assert wrong == []


def test_no_import_circle():
    """No module reaches itself through the modules it imports (a package's
    ``__init__`` re-exporting its own modules is no circle of its own)."""
    def reach(start: str) -> set[str]:
        seen, todo = set(), [start]
        while todo:
            for nxt in GRAPH[todo.pop()]:
                if nxt not in seen and not _in(start, nxt):  # (a package's own face)
                    seen.add(nxt)
                    todo.append(nxt)
        return seen
    circles = sorted(m for m in GRAPH if m in reach(m))
    assert circles == []


def test_the_rules_see_the_imports():
    """The reading above is not blind: it finds imports that are there."""
    assert "neural_homeostat.runs.layout" in GRAPH["neural_homeostat.runs.checkpoint"]
    assert "neural_homeostat.runs.checkpoint" in GRAPH["neural_homeostat.training.run_state"]
