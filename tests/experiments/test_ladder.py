"""The ladder report: each rung run's test points against frames and training hours,
and the share of its late iterations whose whole-update KL lies in the healthy band."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pandas as pd

from neural_homeostat.experiments.ladder import compare, draw, kl_share, read_ladder, seeds


def write_run(folder, name, kl=None, lengths=(7000.0, 9000.0), hours=(1800.0, 1800.0, 3600.0),
              episodes=None):
    run = folder / name
    run.mkdir(parents=True)
    rows = pd.DataFrame({
        "iteration": [1, 2, 3], "frames": [100, 200, 300],
        "train/time_collect_s": list(hours),
        "train/time_update_s": [0.0, 0.0, 0.0],
        "eval/length_mean": [math.nan, *lengths],
        "eval/eaten_blue_mean": [math.nan, 1.0, 2.0],
        "eval/eaten_red_mean": [math.nan, 0.5, 3.0],
    })
    if kl is not None:
        rows["update/kl"] = kl
    rows.to_csv(run / "metrics.csv", index=False)
    if episodes is not None:
        (run / "summary.json").write_text(json.dumps(
            {"episodes": [{"length": length} for length in episodes]}))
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
        "ladder.csv", "ladder_runs.csv", "ladder_seeds.csv", "ladder.png"}
    # A rung on two seeds: its seeds' figure too.
    write_run(tmp_path / "runs", "a_trp_homeo_s0", kl=[0.01, 0.01, 0.01])
    done = subprocess.run([sys.executable, "-m", "neural_homeostat.experiments.ladder",
                           f"runs={tmp_path / 'runs'}", f"out={tmp_path / 'out'}"],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "out" / "ladder_seeds.png").stat().st_size > 0
    (tmp_path / "empty").mkdir()
    done = subprocess.run([sys.executable, "-m", "neural_homeostat.experiments.ladder",
                           f"runs={tmp_path / 'empty'}"], capture_output=True, text=True)
    assert done.returncode == 2 and done.stderr.startswith("error: no rung runs")


def test_the_final_test_has_its_standard_error_from_the_summary_episodes(tmp_path):
    write_run(tmp_path, "a_trp_shaped_s1000", episodes=[8000.0, 10000.0])
    write_run(tmp_path, "b_trp_shaped_s1000")  # no summary.json: not known
    runs = read_ladder(tmp_path)[1].set_index("rung")
    assert runs.at["a", "final_se"] == 1000.0  # std 1414.2 / sqrt(2)
    assert math.isnan(runs.at["b", "final_se"])


def test_each_run_is_compared_with_the_reference_at_the_same_frames_and_hours(tmp_path):
    # The reference a: 7,000 at 200 frames (1 h), 9,000 at 300 frames (2 h).
    write_run(tmp_path, "a_trp_shaped_s1000", episodes=[8000.0, 10000.0])
    # h: 13,500 at 300 frames after 1.5 h of training, where a's curve is at 8,000.
    write_run(tmp_path, "h_trp_shaped_s1000", lengths=(7000.0, 13500.0),
              hours=(1800.0, 1800.0, 1800.0), episodes=[12500.0, 14500.0])
    # Another seed has no reference; a run faster than a's first test has no hours ratio.
    write_run(tmp_path, "h_trp_shaped_s0", hours=(1.0, 1.0, 1.0))
    write_run(tmp_path, "g_trp_shaped_s1000", hours=(1.0, 1.0, 1.0))
    runs = compare(*read_ladder(tmp_path), reference="a").set_index("run")
    assert runs.at["h_trp_shaped_s1000", "ratio_same_frames"] == 1.5
    assert runs.at["h_trp_shaped_s1000", "ratio_same_hours"] == 13500.0 / 8000.0
    assert runs.at["h_trp_shaped_s1000", "z_same_frames"] == (13500.0 - 9000.0) / math.hypot(
        1000.0, 1000.0)
    assert runs.at["a_trp_shaped_s1000", "ratio_same_frames"] == 1.0
    assert runs.loc["h_trp_shaped_s0"][["ratio_same_frames", "ratio_same_hours"]].isna().all()
    assert runs.at["g_trp_shaped_s1000", "ratio_same_frames"] == 1.0
    assert math.isnan(runs.at["g_trp_shaped_s1000", "ratio_same_hours"])


def test_a_rung_over_seeds_is_read_against_the_reference_on_the_seeds_both_ran(tmp_path):
    # a: 9,000 (seed 1000) and 6,000 (seed 0); f: 18,000 (1000), 6,000 (0), 7,500 (1).
    write_run(tmp_path, "a_trp_shaped_s1000")
    write_run(tmp_path, "a_trp_shaped_s0", lengths=(7000.0, 6000.0))
    write_run(tmp_path, "f_trp_shaped_s1000", lengths=(7000.0, 18000.0))
    write_run(tmp_path, "f_trp_shaped_s0", lengths=(7000.0, 6000.0))
    write_run(tmp_path, "f_trp_shaped_s1", lengths=(7000.0, 7500.0))
    write_run(tmp_path, "f_trp_homeo_s1", lengths=(7000.0, 7500.0))
    table = seeds(compare(*read_ladder(tmp_path), reference="a"), "a")
    table = table.set_index(["rung", "reward"])
    f = table.loc[("f", "shaped")]
    assert f.seeds == "0 1 1000" and f.n_seeds == 3 and f.shared_seeds == 2
    assert f.mean_test_length == 10500.0
    assert (f.min_test_length, f.max_test_length) == (6000.0, 18000.0)
    assert f.ratio_of_means == (18000.0 + 6000.0) / (9000.0 + 6000.0)
    assert (f.min_ratio_same_frames, f.max_ratio_same_frames) == (1.0, 2.0)
    assert table.loc[("a", "shaped")].ratio_of_means == 1.0
    homeo = table.loc[("f", "homeo")]  # no reference on homeo: no ratio
    assert homeo.shared_seeds == 0 and math.isnan(homeo.ratio_of_means)


def test_a_run_not_yet_tested_as_far_as_its_rung_is_left_out_of_the_seeds(tmp_path):
    write_run(tmp_path, "a_trp_shaped_s1000")
    write_run(tmp_path, "a_trp_shaped_s0")
    write_run(tmp_path, "f_trp_shaped_s1000", lengths=(7000.0, 18000.0))
    # Seed 0 carried over unfinished: tested at 200 frames only, not at 300.
    write_run(tmp_path, "f_trp_shaped_s0", lengths=(9000.0, math.nan))
    table = seeds(compare(*read_ladder(tmp_path), reference="a"), "a").set_index("rung")
    f = table.loc["f"]
    assert f.frames == 300 and f.seeds == "1000" and f.n_seeds == 1
    assert f.mean_test_length == 18000.0 and f.ratio_of_means == 2.0


def test_the_curves_figure_draws_the_tuning_seed_only(tmp_path):
    write_run(tmp_path, "a_trp_shaped_s1000")
    write_run(tmp_path, "f_trp_shaped_s1000")
    write_run(tmp_path, "f_trp_shaped_s0")
    points = read_ladder(tmp_path)[0]
    drawn = draw(points, tmp_path / "ladder.png", seed=1000, reference="a")
    assert sorted(drawn) == ["a_trp_shaped_s1000", "f_trp_shaped_s1000"]
    assert (tmp_path / "ladder.png").stat().st_size > 0
    # No run of that seed: no figure.
    assert draw(points, tmp_path / "none.png", seed=7, reference="a") == []
    assert not (tmp_path / "none.png").exists()
    assert draw(points.iloc[0:0], tmp_path / "none.png", seed=1000, reference="a") == []
