"""The training modules import downwards only: no module imports one that imports it."""

from __future__ import annotations

import ast
from pathlib import Path

import neural_homeostat

PACKAGE = Path(neural_homeostat.__file__).parent


def _imports(module: str) -> set[str]:
    """The ``neural_homeostat`` modules that ``module`` imports, anywhere in its body."""
    tree = ast.parse((PACKAGE / module.replace(".", "/")).with_suffix(".py")
                     .read_text())
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module:
            found.add(node.module)
        elif isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
    return {name for name in found if name.startswith("neural_homeostat.")}


def test_the_policy_module_does_not_import_the_factories_that_import_it():
    assert "neural_homeostat.training.policy" in _imports("training.factories")
    assert "neural_homeostat.training.factories" not in _imports("training.policy")
