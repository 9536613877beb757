"""The trace command: one agent's every step, in Celsius for the thermal task."""

from __future__ import annotations

import numpy as np

from neural_homeostat.experiments import trace
from neural_homeostat.experiments.analysis import results


def test_the_trp_trace_records_every_step_of_one_agent(results_dir):
    data = results.load_trace(results_dir / "trace")
    assert data["task"] == "trp" and data["kinds"] == ["blue", "red"]
    assert data["interoception"].shape == (120, 2)
    assert data["torso_xy"].shape == (120, 2) and data["action"].shape == (120, 8)
    assert np.all(np.abs(data["action"]) <= 1.0)
    assert list(data["meals"].columns) == ["step", "kind", "x", "y"]


def test_the_thermal_trace_records_the_temperature_in_celsius(tiny_runs, tmp_path,
                                                              command, assert_png):
    assert command(trace.main, f"run={tiny_runs['thermal']}", "steps=40", "seed=2",
                   f"out={tmp_path}", "progress=false") == 0
    data = results.load_trace(tmp_path)
    assert data["task"] == "thermal" and data["temperature_celsius"].shape == (40,)
    assert np.all((data["temperature_celsius"] > 34) & (data["temperature_celsius"] < 42))
    np.testing.assert_allclose(data["interoception"][:, 1],
                               (data["temperature_celsius"] - 38.0) / 4.0, atol=1e-5)
    assert_png(tmp_path / "trace.png")
