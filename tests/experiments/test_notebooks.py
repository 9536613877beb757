"""The notebooks execute headless on the tiny run's results and draw their figures."""

from __future__ import annotations

import ast
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = Path(__file__).resolve().parents[2] / "notebooks"
EXPECTED = ["behaviour_trace.ipynb", "thermal_clamping.ipynb", "training_curves.ipynb",
            "trp_clamping.ipynb"]


def test_there_is_one_notebook_per_figure_family():
    assert sorted(p.name for p in NOTEBOOKS.glob("*.ipynb")) == EXPECTED


@pytest.mark.parametrize("name", EXPECTED)
def test_a_notebook_defines_no_logic_of_its_own(name):
    book = nbformat.read(NOTEBOOKS / name, as_version=4)
    for cell in book.cells:
        if cell.cell_type != "code" or cell.source.startswith("%"):
            continue
        for node in ast.walk(ast.parse(cell.source)):
            assert not isinstance(node, (ast.FunctionDef, ast.ClassDef, ast.Lambda,
                                         ast.For, ast.While, ast.If)), (name, cell.source)


@pytest.mark.parametrize("name", EXPECTED)
def test_a_notebook_executes_on_the_results_and_shows_its_figures(results_dir, name,
                                                                  monkeypatch):
    monkeypatch.setenv("NH_RESULTS", str(results_dir))
    monkeypatch.setenv("MPLBACKEND", "module://matplotlib_inline.backend_inline")
    book = nbformat.read(NOTEBOOKS / name, as_version=4)
    NotebookClient(book, timeout=180, kernel_name="python3",
                   resources={"metadata": {"path": str(NOTEBOOKS)}}).execute()
    outputs = [o for c in book.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(images) >= (2 if name in ("thermal_clamping.ipynb",
                                         "training_curves.ipynb") else 1)
