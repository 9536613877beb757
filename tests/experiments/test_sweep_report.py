"""The sweep report reads partial sweeps, skips what it cannot use and says why."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from neural_homeostat.experiments import sweep_report
from neural_homeostat.experiments.analysis import results
from neural_homeostat.runs.read import find_run_dirs


def _set_config(run: Path, name: str = "config.yaml", **changes) -> None:
    path = run / name
    cfg = yaml.safe_load(path.read_text())
    for key, value in changes.items():
        node = cfg
        *parents, leaf = key.split(".")
        for p in parents:
            node = node[p]
        node[leaf] = value
    path.write_text(yaml.safe_dump(cfg))


@pytest.fixture(scope="module")
def sweep(tiny_runs, train_tiny, tmp_path_factory) -> Path:
    """A multirun folder: 2 seeds of shaped, a one-iteration homeo run, a homeo run that
    crashed mid-write, a run that never logged, and a run whose Hydra config is all."""
    root = tmp_path_factory.mktemp("multirun")
    trp = tiny_runs["trp"]
    for seed in (0, 1):
        run = shutil.copytree(trp, root / f"{seed}_reward=shaped,seed={seed}")
        _set_config(run, seed=seed)
    train_tiny(root / "2_reward=homeo,seed=0", "reward=homeo", "iterations=1")
    crashed = shutil.copytree(trp, root / "3_reward=homeo,seed=1")
    _set_config(crashed, **{"reward.name": "homeo", "seed": 1})
    (crashed / "summary.json").unlink()
    lines = (crashed / "metrics.csv").read_text().splitlines()
    (crashed / "metrics.csv").write_text("\n".join(lines[:2]) + "\n3,76")  # torn row
    never = root / "4_reward=cartpole,seed=0"
    (never / ".hydra").mkdir(parents=True)
    shutil.copy(trp / "config.yaml", never / ".hydra" / "config.yaml")
    hydra_only = shutil.copytree(trp, root / "5_reward=biased,seed=0")
    (hydra_only / ".hydra").mkdir(exist_ok=True)
    shutil.move(hydra_only / "config.yaml", hydra_only / ".hydra" / "config.yaml")
    _set_config(hydra_only, ".hydra/config.yaml", **{"reward.name": "biased"})
    return root


@pytest.fixture(scope="module")
def report(sweep, tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    tables = sweep_report.sweep_report(sweep_report.SweepReportConfig(
        sweep=str(sweep), out=str(out), progress=False))
    return out, tables


def test_run_directories_are_found_without_descending_into_runs(sweep):
    names = [p.name for p in find_run_dirs(sweep)]
    assert names == sorted(p.name for p in sweep.iterdir())


def test_a_run_without_metrics_is_skipped_and_the_reason_given(report):
    out, tables = report
    skipped = results.load_sweep(out)["skipped"]
    assert list(skipped["run"].map(lambda p: Path(p).name)) == ["4_reward=cartpole,seed=0"]
    assert "no metrics.csv" in skipped["reason"][0]


def test_a_single_iteration_run_and_a_crashed_run_are_used_as_far_as_they_go(report):
    out, _ = report
    data = results.load_sweep(out)
    runs = data["runs"].assign(name=data["runs"]["run"].map(lambda p: Path(p).name))
    by_name = runs.set_index("name")
    assert by_name.loc["2_reward=homeo,seed=0", "last_iteration"] == 1
    assert by_name.loc["2_reward=homeo,seed=0", "status"] == "complete"
    assert by_name.loc["3_reward=homeo,seed=1", "last_iteration"] == 1  # torn row dropped
    assert by_name.loc["3_reward=homeo,seed=1", "status"].startswith("partial (1 of 2")
    curves = data["curves"]
    single = curves[curves["run"].str.endswith("2_reward=homeo,seed=0")]
    assert single["iteration"].tolist() == [1]


def test_the_final_table_has_one_row_per_reward_with_means_over_seeds(report, tiny_runs):
    out, _ = report
    final = results.load_sweep(out)["final"].set_index("group")
    assert list(final.index) == ["biased", "homeo", "shaped"]
    assert final.loc["shaped", "runs"] == 2 and final.loc["shaped", "seeds"] == "0 1"
    assert final.loc["homeo", "complete"] == 1
    metrics = results.load_sweep(out)["curves"]
    shaped = metrics[metrics["group"] == "shaped"]
    last = shaped[shaped["iteration"] == 2]["eval_length"]
    assert final.loc["shaped", "eval_length_mean"] == pytest.approx(last.mean())
    assert not np.isnan(final.loc["homeo", "deaths_cumulative_mean"])


def test_the_report_draws_its_figure(report, assert_png):
    out, _ = report
    assert_png(out / "sweep.png")


def test_the_command_prints_the_skipped_runs(sweep, tmp_path, command, capsys):
    assert command(sweep_report.main, f"sweep={sweep}", f"out={tmp_path}",
                   "progress=false") == 0
    printed = capsys.readouterr().out
    assert "skipped" in printed and "4_reward=cartpole,seed=0" in printed
    assert "partial (1 of 2 iterations)" in printed


def test_a_folder_without_any_usable_run_is_refused(tmp_path, command, capsys):
    (tmp_path / "0_seed=0" / ".hydra").mkdir(parents=True)
    (tmp_path / "0_seed=0" / ".hydra" / "config.yaml").write_text("seed: 0\n")
    assert command(sweep_report.main, f"sweep={tmp_path}", f"out={tmp_path / 'r'}") == 2
    assert "no usable run" in capsys.readouterr().err


def test_the_sweep_report_of_the_results_covers_both_tasks(results_dir):
    data = results.load_sweep(results_dir / "sweep_report")
    assert sorted(data["final"]["group"]) == ["thermal/shaped", "trp/shaped"]
    assert data["skipped"].empty
