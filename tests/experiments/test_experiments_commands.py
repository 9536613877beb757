"""Every experiment command runs end to end on a tiny trained agent and writes its files."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from neural_homeostat.experiments import evaluate, trace
from neural_homeostat.experiments.analysis import results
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


def test_evaluate_writes_the_statistics_of_every_test_episode(results_dir, tiny_runs):
    data = results.load_eval(results_dir / "evaluate")
    metrics = data["eval"]["metrics"]
    for key in ("length_mean", "length_median", "length_min", "length_max",
                "return_mean", "intero_norm_mean", "eaten_blue_mean", "eaten_red_mean"):
        assert f"eval/{key}" in metrics
    assert len(data["episodes"]) == 3 and len(data["eval"]["episodes"]) == 3
    assert (data["episodes"]["length"] <= 40).all()
    assert metrics["eval/length_max"] == data["episodes"]["length"].max()
    assert list(data["stats"].index) == ["length", "return", "intero_norm", "eaten_blue",
                                         "eaten_red"]
    assert list(data["stats"].columns) == ["mean", "median", "min", "max"]
    assert data["eval"]["agent"] == str(tiny_runs["trp"] / "checkpoints" / "last.pt")


def test_evaluate_repeats_itself_for_a_seed(tiny_runs, tmp_path, command):
    for name in ("a", "b"):
        assert command(evaluate.main, f"run={tiny_runs['trp']}", "episodes=2",
                       "max_steps=15", "seed=5", f"out={tmp_path / name}",
                       "progress=false") == 0
    a, b = (results.load_eval(tmp_path / n)["episodes"] for n in "ab")
    pd.testing.assert_frame_equal(a, b)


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


def test_trp_clamping_runs_every_trial_of_every_agent(results_dir):
    data = results.load_trp_clamping(results_dir / "clamping")
    trials = data["trials"]
    assert len(trials) == 2 * 3 * 3 * 2  # agents x cells x trials
    assert set(trials["end"]) <= {"meal", "timeout", "death"}
    assert (trials["steps"] <= 6).all() and (trials["steps"] >= 1).all()
    assert data["p_any"].shape == (2, 3, 3) and data["p_kind"].shape == (2, 2, 3, 3)
    assert (data["count"] == 2).all()
    np.testing.assert_allclose(data["grid"], [-1.0, 0.0, 1.0])


def test_thermal_clamping_holds_the_observation_and_not_the_body(results_dir):
    data = results.load_thermal_clamping(results_dir / "clamping")
    assert data["labels"] == ["normal", "over-heat (+0.20)", "freezing (-0.20)"]
    assert data["temperature"].shape == (3, 2, 60)
    np.testing.assert_allclose(data["observed_temperature"][1], 0.2, atol=1e-6)
    np.testing.assert_allclose(data["observed_temperature"][2], -0.2, atol=1e-6)
    assert np.nanstd(data["temperature"][1]) > 0  # the real temperature evolves
    assert np.all(data["motor_rms"][data["alive"]] <= 1.0)
    summary = pd.read_csv(results_dir / "clamping" / "thermal_clamping.csv")
    assert list(summary["condition"]) == data["labels"]


def test_perturbation_kicks_the_temperature_by_the_asked_amount(results_dir):
    data = results.load_perturbation(results_dir / "perturbation")
    assert data["labels"] == ["unperturbed", "heated (+2.0 C)", "cooled (-2.0 C)"]
    table = results.perturbation_summary(data)
    kick = table["celsius_after"] - table["celsius_before"]
    np.testing.assert_allclose(kick, [0.0, 2.0, -2.0], atol=0.02)
    np.testing.assert_allclose(data["joules"], [0.0, 1429.56, -1429.56], rtol=1e-4)
    assert np.isnan(table["recovered_fraction"][0])


def test_the_sweep_report_of_the_results_covers_both_tasks(results_dir):
    data = results.load_sweep(results_dir / "sweep_report")
    assert sorted(data["final"]["group"]) == ["thermal/shaped", "trp/shaped"]
    assert data["skipped"].empty
