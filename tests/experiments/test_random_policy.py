"""The random-policy survival script runs end to end and refuses bad arguments."""

from __future__ import annotations

import pytest

from neural_homeostat.cli import UsageError
from neural_homeostat.experiments import random_policy
from neural_homeostat.experiments.analysis import results


def test_random_policy_runs_every_task_and_climate_combination_once(capsys):
    episodes = random_policy.main(["task=thermal,trp", "climate=cloudy,sunny",
                                   "episodes=1", "max_steps=5", "seed=3"])
    runs = [(e.task, e.climate) for e in episodes]
    assert runs == [("thermal", "cloudy"), ("thermal", "sunny"), ("trp", "-")]
    assert all(e.steps == 5 and e.cause == "cap" for e in episodes)
    assert [e.weather for e in episodes[:2]] == ["cloudy", "sunny"]
    assert capsys.readouterr().out.count("steps/s") >= 3


def test_random_policy_rejects_an_unknown_argument():
    with pytest.raises(UsageError, match="episode"):
        random_policy.main(["episode=3"])


def test_random_policy_writes_every_episode_for_the_results_reference(tmp_path):
    path = tmp_path / "results" / "random_policy.csv"
    random_policy.main(["task=trp,thermal", "episodes=2", "max_steps=4", "seed=1",
                        f"out={path}"])
    episodes = results.load_random_policy(path)
    assert list(episodes.columns) == list(results.RANDOM_POLICY_COLUMNS)
    assert list(zip(episodes["task"], episodes["climate"], episodes["episode"])) == [
        ("trp", "-", 0), ("trp", "-", 1), ("thermal", "random", 0),
        ("thermal", "random", 1)]
    assert (episodes["steps"] == 4).all() and (episodes["cause"] == "cap").all()
    assert (episodes["seed"] == 1).all() and (episodes["max_steps"] == 4).all()
