"""Clamping changes what the policy reads, never the body; perturbation changes the body."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from tensordict.nn import TensorDictModuleBase

from neural_homeostat.experiments.driving.agent import load_agent
from neural_homeostat.experiments.driving.runner import Stepper, record
from neural_homeostat.experiments.driving.transforms import (ClampInteroception,
                                                             HeatPerturbation)


class Spy(TensorDictModuleBase):
    """A policy that writes down every observation it is given."""

    def __init__(self, policy) -> None:
        super().__init__()
        self.policy, self.seen = policy, []
        self.in_keys, self.out_keys = list(policy.in_keys), list(policy.out_keys)

    def forward(self, tensordict):
        self.seen.append(tensordict.get("observation").clone())
        return self.policy(tensordict)


def test_the_policy_reads_the_clamped_values_while_the_true_state_evolves(tiny_runs):
    agent = load_agent(tiny_runs["trp"])
    env = agent.make_env(2, seed=1, transforms=[ClampInteroception(2, [0.3, -0.4])])
    spy = Spy(agent.policy())
    rec = record(env, spy, 30)
    seen = torch.stack(spy.seen)[..., -2:]
    assert torch.equal(seen, torch.tensor([0.3, -0.4]).expand_as(seen))
    true = rec["interoception"]
    assert np.all(np.diff(true, axis=0) < 0)  # nutrients decay: the body goes on
    assert not np.allclose(true, [0.3, -0.4], atol=0.05)
    assert torch.equal(seen[1:], torch.from_numpy(rec["observed"][1:]))


def test_a_nan_leaves_that_variable_unclamped_per_environment(tiny_runs):
    agent = load_agent(tiny_runs["thermal"])
    clamp = ClampInteroception(2, [[math.nan, 0.2], [math.nan, -0.2]])
    env = agent.make_env(2, seed=0, transforms=[clamp])
    rec = record(env, agent.policy(), 5)
    np.testing.assert_allclose(rec["observed"][:, :, 1], [[0.2, -0.2]] * 5, atol=1e-7)
    np.testing.assert_allclose(rec["observed"][1:, :, 0], rec["interoception"][:-1, :, 0],
                               atol=1e-7)


def test_a_clamped_agent_still_dies_when_its_true_state_leaves_the_viable_range(
        tiny_runs):
    agent = load_agent(tiny_runs["trp"])
    env = agent.make_env(2, seed=0, transforms=[ClampInteroception(2, [0.0, 0.0])])
    spy = Spy(agent.policy())
    stepper = Stepper(env, spy)
    env.base_env.body.set_interoception(0, np.array([-0.9995, 0.0]))  # 4 steps left
    stepper.refresh()
    ends = []
    for _ in range(6):
        nxt = stepper.step()
        ends.append(nxt.get("done").reshape(2).numpy().copy())
        if ends[-1][0]:
            assert nxt.get("interoception")[0, 0] < -1.0
            assert nxt.get("observation")[0, -2:].abs().max() == 0.0
        stepper.advance()
    ends = np.array(ends)
    assert ends[:, 0].tolist() == [False, False, False, True, False, False]
    assert not ends[:, 1].any()
    assert all(float(s[:, -2:].abs().max()) == 0.0 for s in spy.seen)


def test_clamp_values_must_match_the_number_of_interoceptive_variables():
    with pytest.raises(ValueError, match="need 2 entries"):
        ClampInteroception(2, [0.1, 0.2, 0.3])


def test_a_heat_kick_moves_the_true_and_observed_temperature_at_once(tiny_runs):
    agent = load_agent(tiny_runs["thermal"])
    capacity = float(agent.make_env(1, seed=0).base_env.task.heat_model.heat_capacity)
    heat = HeatPerturbation(at_step=3, joules=[2.0 * capacity, 0.0])
    env = agent.make_env(2, seed=0, transforms=[heat])
    rec = record(env, agent.policy(), 6)
    jump = np.diff(rec["temperature_celsius"], axis=0)
    assert jump[1, 0] == pytest.approx(2.0, abs=0.01)  # rows 1 -> 2: steps 2 -> 3
    assert np.abs(np.delete(jump[:, 0], 1)).max() < 0.01
    assert np.abs(jump[:, 1]).max() < 0.01
    normalised = (rec["temperature_celsius"] - 38.0) / 4.0
    np.testing.assert_allclose(rec["interoception"][..., 1], normalised, atol=1e-5)
    np.testing.assert_allclose(rec["observed"][3:, :, 1], normalised[2:-1], atol=1e-5)


def test_a_large_enough_kick_kills_at_the_next_step(tiny_runs):
    agent = load_agent(tiny_runs["thermal"])
    env = agent.make_env(1, seed=0, transforms=[HeatPerturbation(2, 6.0 * 714.78)])
    rec = record(env, agent.policy(), 4)
    assert rec["done"][:, 0].tolist() == [False, False, True, False]


def test_heat_perturbation_refuses_the_trp_task(tiny_runs):
    agent = load_agent(tiny_runs["trp"])
    env = agent.make_env(1, seed=0, transforms=[HeatPerturbation(1, 100.0)])
    with pytest.raises(ValueError, match="thermal task"):
        record(env, agent.policy(), 2)
