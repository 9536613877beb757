"""What every command shares (:mod:`neural_homeostat.experiments.common`): each runs
end to end on a tiny trained agent, draws its figures and records itself."""

from __future__ import annotations

import json

import pytest

from neural_homeostat.experiments.common import COMMAND_FILE

FIGURES = {"evaluate": ["eval.png"], "sweep_report": ["sweep.png"], "trace": ["trace.png"],
           "clamping": ["trp_clamping.png", "thermal_clamping.png"],
           "perturbation": ["perturbation.png"]}


@pytest.mark.parametrize("name", sorted(FIGURES))
def test_each_command_writes_its_figures_as_valid_pngs_and_records_itself(
        results_dir, assert_png, name):
    for figure in FIGURES[name]:
        assert_png(results_dir / name / figure)
    record = json.loads((results_dir / name / COMMAND_FILE).read_text())
    assert record["command"].endswith(f"experiments.{name}")
    assert record["wall_time_s"] > 0
