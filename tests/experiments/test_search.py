"""The hyperparameter search: trials as real (tiny) training runs, a study that
carries on where it stopped, and its committed table."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

optuna = pytest.importorskip("optuna")

from neural_homeostat.cli import UsageError  # noqa: E402
from neural_homeostat.experiments import search  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


def args(tmp_path, *more: str) -> list[str]:
    return [f"study={tmp_path / 'study'}", f"runs={tmp_path / 'runs'}", "base=tiny",
            "frames=1024", "jobs=1", "eval_episodes=1", "eval_max_steps=20",
            "startup_trials=2", f"train_script={ROOT / 'train.py'}", *more]


def test_the_levers_become_overrides_of_one_budget():
    params = {"steps_per_env": 256, "minibatches": 4, "agent.gamma": 0.995,
              "agent.obs_norm": True, "agent.hidden": "[64,64]"}
    out = search.overrides(params, num_envs=32, frames=2_000_000)
    assert "collector.frames_per_batch=8192" in out
    assert "iterations=244" in out and "agent.minibatch_size=2048" in out
    assert "agent.obs_norm=true" in out and "agent.hidden=[64,64]" in out


def test_a_study_finishes_a_trial_a_killed_call_left_and_carries_on_with_new_levers(
        tmp_path):
    cfg = search.parse_args(search.SearchConfig, args(tmp_path, "trials=1"))
    trial = search.Search(cfg).study.ask()
    params = search.suggest(trial)  # a call killed here leaves the trial RUNNING
    table = search.main(args(tmp_path, "trials=1"))
    assert list(table["state"]) == ["COMPLETE"]
    assert all(table.iloc[0][k] == v for k, v in params.items())
    table = search.main(args(tmp_path, "trials=2"))
    assert list(table["state"]) == ["COMPLETE", "COMPLETE"]
    assert any(table.iloc[0][k] != table.iloc[1][k] for k in search.SPACE)
    assert table["objective"].between(1, 20).all()
    assert (table["frames"] > 0).all() and (table["train_s"] > 0).all()
    written = pd.read_csv(tmp_path / "study" / search.TRIALS)
    assert list(written["number"]) == [0, 1]
    assert (tmp_path / "study" / search.FIGURE).is_file()
    assert (tmp_path / "study" / search.JOURNAL).is_file()


@pytest.mark.parametrize("bad, says", [
    (("seeds=a,b",), "seeds"),
    (("frames=10",), "frames"),
    (("base=nope",), "base=nope"),
    (("train_script=missing.py",), "train_script"),
])
def test_bad_arguments_are_one_clear_error(tmp_path, bad, says):
    with pytest.raises(UsageError, match=says):
        search.main(args(tmp_path, *bad))


def test_a_failing_trial_stops_the_search_with_one_error_line(tmp_path, capsys):
    with pytest.raises(SystemExit) as stop:
        search.main(args(tmp_path, "trials=3", "extra=env.nutrient_gain=nan"))
    assert stop.value.code == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("error: trial 0 seed 1000 failed (exit 2)")
    table = pd.read_csv(tmp_path / "study" / search.TRIALS)
    assert list(table["state"]) == ["FAIL"]
