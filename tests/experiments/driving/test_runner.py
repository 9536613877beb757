"""The stepping loop: what the policy reads after the world is edited between steps."""

from __future__ import annotations

import math

import numpy as np
import torch

from neural_homeostat.experiments.driving.agent import load_agent
from neural_homeostat.experiments.driving.runner import Stepper
from neural_homeostat.experiments.driving.transforms import ClampInteroception

CLAMP = [[0.3, -0.4], [math.nan, 0.1]]
"""Environment 0 clamped in both nutrients, environment 1 in the second only."""


def test_the_env_transform_applied_as_data_is_what_a_reset_applies(tiny_runs):
    # Stepper.refresh relies on TorchRL's public ``transform(td)`` (forward) doing to
    # fresh observations what a reset does to them; if upstream changes that, this
    # fails before the clamping figures silently change.
    agent = load_agent(tiny_runs["trp"])
    env = agent.make_env(2, seed=0, transforms=[ClampInteroception(2, CLAMP)])
    reset = env.reset()
    again = env.transform(env.base_env.observe())
    assert torch.equal(again.get("observation"), reset.get("observation"))
    assert torch.equal(again.get("interoception"), reset.get("interoception"))
    env.close()


def test_after_a_refresh_the_policy_sees_the_edited_world_through_the_clamp(tiny_runs):
    agent = load_agent(tiny_runs["trp"])
    env = agent.make_env(2, seed=0, transforms=[ClampInteroception(2, CLAMP)])
    stepper = Stepper(env, agent.policy())
    before = stepper.observation.clone()
    env.base_env.set_walker_xy(0, np.array([2.0, -1.5]))
    env.base_env.body.set_interoception(1, np.array([-0.5, 0.5]))
    stepper.refresh()
    seen = stepper.observation
    assert not torch.equal(seen[0, :-2], before[0, :-2])  # the walker moved
    assert seen[0, -2:].tolist() == [0.30000001192092896, -0.4000000059604645]
    assert seen[1, -2:].tolist() == [-0.5, 0.10000000149011612]  # only one clamped
    assert stepper.td.get("interoception")[1].tolist() == [-0.5, 0.5]  # the true state
    env.close()
