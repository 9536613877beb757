"""The clamping command: the TRP trials (the layout, the clamp, the end at the first
meal and its colour) and the thermal conditions."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pandas as pd
import pytest
import torch
from tensordict.nn import TensorDictModuleBase

from neural_homeostat.experiments import clamping
from neural_homeostat.experiments.analysis import results
from neural_homeostat.experiments.clamping import (ClampingConfig, cell_probabilities,
                                                   circle_layout, grid_values, trp_trials)
from neural_homeostat.experiments.driving.agent import load_agent

# Balls 0.5 m from the walker are within the 1 m eating radius: eaten at the first step.
WITHIN_REACH = dict(radius=0.5, max_steps=5, batch=6, progress=False)


class Spy(TensorDictModuleBase):
    """The policy, writing down the interoception it reads."""

    def __init__(self, policy) -> None:
        super().__init__()
        self.policy, self.seen = policy, []
        self.in_keys, self.out_keys = list(policy.in_keys), list(policy.out_keys)

    def forward(self, tensordict):
        self.seen.append(tensordict.get("observation")[:, -2:].clone())
        return self.policy(tensordict)


def _config(**kwargs) -> ClampingConfig:
    return dataclasses.replace(ClampingConfig(run="-"), **kwargs)


@pytest.mark.parametrize("n_blue, n_red, eaten", [(4, 0, "blue"), (0, 4, "red")])
def test_with_balls_of_one_colour_only_every_meal_is_of_that_colour(
        tiny_runs, n_blue, n_red, eaten):
    agent = load_agent(tiny_runs["trp"])
    cfg = _config(grid=2, trials=3, n_blue=n_blue, n_red=n_red, **WITHIN_REACH)
    trials = trp_trials(agent, cfg)
    assert len(trials) == 2 * 2 * 3
    assert (trials["end"] == "meal").all() and (trials["steps"] == 1).all()
    other = "red" if eaten == "blue" else "blue"
    p = cell_probabilities(trials, 2, agent.kinds)
    k = agent.kinds.index(eaten)
    np.testing.assert_array_equal(p["p_any"], 1.0)
    np.testing.assert_array_equal(p["p_kind"][k], 1.0)
    np.testing.assert_array_equal(p["p_kind"][agent.kinds.index(other)], 0.0)


def test_a_step_that_eats_both_colours_counts_for_each_in_proportion(tiny_runs):
    agent = load_agent(tiny_runs["trp"])
    trials = trp_trials(agent, _config(grid=1, trials=4, n_blue=3, n_red=1,
                                       **WITHIN_REACH))
    np.testing.assert_allclose(trials["eaten_blue"], 0.75)
    np.testing.assert_allclose(trials["eaten_red"], 0.25)
    p = cell_probabilities(trials, 1, agent.kinds)
    np.testing.assert_allclose(p["p_kind"].sum(axis=0), p["p_any"])


def test_a_trial_without_a_meal_ends_after_max_steps(tiny_runs):
    agent = load_agent(tiny_runs["trp"])
    trials = trp_trials(agent, _config(grid=2, trials=2, radius=5.0, max_steps=7,
                                       batch=3, progress=False))
    assert (trials["end"] == "timeout").all() and (trials["steps"] == 7).all()
    assert (trials[["eaten_blue", "eaten_red"]] == 0).all().all()


def test_the_policy_reads_each_cells_clamp_from_a_walker_at_the_origin(tiny_runs,
                                                                       monkeypatch):
    agent = load_agent(tiny_runs["trp"])
    starts = []
    original = agent.make_env

    def make_env(*args, **kwargs):
        env = original(*args, **kwargs)
        base = env.base_env
        set_food = base.set_food_xy

        def spy_food(i, xy):
            set_food(i, xy)
            starts.append((base.data[i].qpos[:2].copy(), np.asarray(xy).copy()))
        monkeypatch.setattr(base, "set_food_xy", spy_food)
        return env

    spy = Spy(agent.policy())
    monkeypatch.setattr(agent, "make_env", make_env)
    monkeypatch.setattr(agent, "policy", lambda exploration="random": spy)
    cfg = _config(grid=3, trials=2, radius=5.0, max_steps=3, batch=4, progress=False)
    trials = trp_trials(agent, cfg)
    seen = torch.cat(spy.seen).numpy()
    values = grid_values(3)
    assert np.isin(np.round(seen, 6), np.round(values, 6)).all()
    assert {tuple(v) for v in np.round(seen, 6)} == {
        (b, r) for b in np.round(values, 6) for r in np.round(values, 6)}
    assert len(starts) == len(trials) == 18
    for walker, food in starts:
        np.testing.assert_allclose(walker, 0.0)
        np.testing.assert_allclose(np.linalg.norm(food, axis=1), 5.0)
        assert food.shape == (12, 2)  # 6 blue and 6 red


def test_the_circle_layout_draws_uniform_angles_at_the_radius():
    xy = circle_layout(np.random.RandomState(0), 4000, 5.0)
    np.testing.assert_allclose(np.hypot(xy[:, 0], xy[:, 1]), 5.0)
    angles = np.arctan2(xy[:, 1], xy[:, 0])
    counts, _ = np.histogram(angles, bins=8, range=(-math.pi, math.pi))
    assert counts.min() > 400 and counts.max() < 600


def test_worker_processes_share_the_trials_and_the_results_stay_whole(tiny_runs,
                                                                      tmp_path, command):
    trp = tiny_runs["trp"]
    assert command(clamping.main, f"run={trp},{trp}", "grid=2", "trials=3", "workers=2",
                   "radius=0.5", "n_red=0", "max_steps=4", f"out={tmp_path}",
                   "progress=false") == 0
    data = results.load_trp_clamping(tmp_path)
    trials = data["trials"]
    for agent in (0, 1):
        mine = trials[trials["agent"] == agent]
        assert mine["trial"].tolist() == list(range(12))
        assert (mine["cell_blue"] + 2 * mine["cell_red"] == mine["trial"] % 4).all()
    assert (trials["end"] == "meal").all()
    np.testing.assert_array_equal(data["p_kind_mean"][1], 0.0)  # no red ball, no red
    np.testing.assert_array_equal(data["p_kind_mean"][0], 1.0)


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
