"""The numbers README and the config comments quote are those of the committed files."""

from __future__ import annotations

import re
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]


def _overlays_named(text: str) -> set[str]:
    return set(re.findall(r"`(\w+)`", text))


def _wall_range(task: str) -> tuple[str, str]:
    manifest = pd.read_csv(ROOT / "results" / "manifest.csv")
    seconds = manifest[manifest["run"].str.startswith(f"{task}_")]["wall_time_s"]
    return f"{int(seconds.min()):,}", f"{int(seconds.max()):,}"


def test_readme_and_config_yaml_name_every_experiment_overlay():
    overlays = {p.stem for p in (ROOT / "conf" / "experiment").glob("*.yaml")}
    readme = (ROOT / "README.md").read_text()
    sentence = readme[readme.index("`experiment` overlays"):]
    sentence = sentence[:sentence.index("Every value")]
    assert _overlays_named(sentence) - {"experiment"} == overlays
    config = (ROOT / "conf" / "config.yaml").read_text()
    line = next(x for x in config.splitlines() if "- experiment:" in x)
    assert set(re.findall(r"\b(\w+)\b", line.split("#", 1)[1])) >= overlays


def test_the_wall_times_of_experiment_cpu_quoted_are_those_of_results_manifest():
    cpu = (ROOT / "conf" / "experiment" / "cpu.yaml").read_text()
    readme = (ROOT / "README.md").read_text()
    for task in ("trp", "thermal"):
        low, high = _wall_range(task)
        assert f"{low}-{high} s a {'TRP' if task == 'trp' else task} run" in cpu
        assert f"{low}–{high} s" in readme
    assert "85 minutes" not in cpu and "41 minutes" not in readme


def test_the_minutes_quoted_for_experiment_quick_are_in_readmes_measured_figures():
    quick = (ROOT / "conf" / "experiment" / "quick.yaml").read_text()
    readme = (ROOT / "README.md").read_text()
    measured = readme[readme.index("## Measured figures"):]
    quoted = re.findall(r"(\d+(?:\.\d+)?) min\b", quick)
    assert quoted and all(f"{m} min" in measured for m in quoted)
    assert "10 minutes" not in quick


def test_the_integrator_figures_in_the_docs_are_those_of_the_committed_summary():
    docs = (ROOT / "docs" / "integrators.md").read_text()
    summary = (ROOT / "results" / "diagnostics" / "2026-12-19_amd-integrators"
               / "summary.md").read_text().splitlines()
    quoted = [line for line in docs.splitlines()
              if line.startswith(("| trp |", "| thermal |"))]
    assert quoted and all(line in summary for line in quoted)
