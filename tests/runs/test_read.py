"""Reading runs back: a damaged file is a reason to skip the run, never a crash."""

from __future__ import annotations

import math

import pandas as pd

from neural_homeostat.runs.read import find_run_dirs, read_run, training_hours


def test_a_truncated_config_yaml_is_a_reason_not_a_crash(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.yaml").write_text("env:\n  name: trp\n  n_bl")  # cut by a kill
    (run / "metrics.csv").write_text("iteration,frames\n1,256\n")
    assert find_run_dirs(tmp_path) == [run]
    reason = read_run(run)
    assert isinstance(reason, str) and reason.startswith("config.yaml cannot be read")
    assert "resuming the run writes it again" in reason


def test_training_hours_sum_collection_and_update_and_skip_unlogged_iterations():
    metrics = pd.DataFrame({"iteration": [1, 2, 3, 4],
                            "train/time_collect_s": [1800.0, math.nan, 3600.0, 0.0],
                            "train/time_update_s": [1800.0, math.nan, 0.0, 360.0]})
    hours = training_hours(metrics)
    assert hours[0] == 1.0 and math.isnan(hours[1])
    assert list(hours[2:]) == [2.0, 2.1]


def test_a_run_that_logged_no_times_has_no_training_hours():
    assert training_hours(pd.DataFrame({"iteration": [1, 2]})).isna().tolist() == [True] * 2
    unlogged = pd.DataFrame({"train/time_collect_s": [math.nan] * 2,
                             "train/time_update_s": [math.nan] * 2})
    assert training_hours(unlogged).isna().all()
