"""The ladder report: each rung run's test points against frames and training hours,
and the share of its late iterations whose whole-update KL lies in the healthy band."""

from __future__ import annotations

import math
import subprocess
import sys

import pandas as pd

from neural_homeostat.experiments.ladder import kl_share, read_ladder


def write_run(folder, name, kl=None):
    run = folder / name
    run.mkdir(parents=True)
    rows = pd.DataFrame({
        "iteration": [1, 2, 3], "frames": [100, 200, 300],
        "train/time_collect_s": [1800.0, 1800.0, 1800.0],
        "train/time_update_s": [0.0, 0.0, 1800.0],
        "eval/length_mean": [math.nan, 7000.0, 9000.0],
        "eval/eaten_blue_mean": [math.nan, 1.0, 2.0],
        "eval/eaten_red_mean": [math.nan, 0.5, 3.0],
    })
    if kl is not None:
        rows["update/kl"] = kl
    rows.to_csv(run / "metrics.csv", index=False)
    return run


def test_each_test_run_is_a_point_with_its_frames_hours_length_and_meals(tmp_path):
    write_run(tmp_path, "b_trp_shaped_s1000")
    points, runs = read_ladder(tmp_path)
    assert points[["frames", "hours", "test_length", "meals"]].values.tolist() == [
        [200, 1.0, 7000.0, 1.5], [300, 2.0, 9000.0, 5.0]]
    assert runs.loc[0, ["rung", "task", "reward", "seed"]].tolist() == [
        "b", "trp", "shaped", "1000"]
    assert runs.loc[0, "latest_test_length"] == 9000.0


def test_folders_not_named_as_rung_runs_are_left_out(tmp_path):
    write_run(tmp_path, "scratch")
    assert read_ladder(tmp_path)[1].empty


def test_the_kl_share_counts_the_last_two_thirds_in_the_band():
    metrics = pd.DataFrame({"update/kl": [0.5, 0.01, 0.001, 0.02, 0.1, 0.006]})
    assert kl_share(metrics) == 0.5  # of 0.001, 0.02, 0.1, 0.006: two in [0.005, 0.03]
    assert math.isnan(kl_share(pd.DataFrame({"x": [1.0]})))


def test_the_command_writes_its_table_and_figure_and_refuses_an_empty_folder(tmp_path):
    write_run(tmp_path / "runs", "a_trp_homeo_s1000", kl=[0.01, 0.01, 0.01])
    done = subprocess.run([sys.executable, "-m", "neural_homeostat.experiments.ladder",
                           f"runs={tmp_path / 'runs'}", f"out={tmp_path / 'out'}"],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert {p.name for p in (tmp_path / "out").iterdir()} == {
        "ladder.csv", "ladder_runs.csv", "ladder.png"}
    (tmp_path / "empty").mkdir()
    done = subprocess.run([sys.executable, "-m", "neural_homeostat.experiments.ladder",
                           f"runs={tmp_path / 'empty'}"], capture_output=True, text=True)
    assert done.returncode == 2 and done.stderr.startswith("error: no rung runs")
