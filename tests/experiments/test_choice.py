"""The choice command: choice by need (TRP) or the thermal response, in one number.

The reductions themselves are tested in ``analysis/test_results.py``."""

from __future__ import annotations

import json

import pytest

from neural_homeostat.experiments import choice
from neural_homeostat.experiments.analysis import results


@pytest.mark.parametrize("task", ["trp", "thermal"])
def test_the_command_writes_and_prints_its_one_number(tiny_runs, tmp_path, command,
                                                      capsys, task):
    extra = (("grid=3", "trials=2", "max_steps=5") if task == "trp"
             else ("runs=2", "steps=20"))
    assert command(choice.main, f"run={tiny_runs[task]}", *extra, f"out={tmp_path}",
                   "progress=false") == 0
    out = json.loads((tmp_path / choice.CHOICE_FILE).read_text())
    printed = capsys.readouterr().out
    record = json.loads((tmp_path / "command.json").read_text())
    assert record["command"] == "python -m neural_homeostat.experiments.choice"
    if task == "trp":
        trials = results.load_trp_clamping(tmp_path)["trials"]
        assert out["trials"] == 6 * 2  # of the 9 cells, the 6 off the diagonal
        assert len(trials) == 18 and "P(lacking colour first | meal)" in printed
    else:
        assert out["hot_over_cold"] > 0 and "motor RMS clamped hot / cold" in printed
