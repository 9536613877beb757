"""The minibatch-step benchmark compares like with like: its plain-torch step is the
project's step, the same maths, and the command prints both at each size."""

from __future__ import annotations

import copy
import subprocess
import sys

import pytest
import torch

from neural_homeostat.diagnostics.update_step import plain_step, synthetic_batch
from neural_homeostat.training import factories
from neural_homeostat.training.update import StepOptions, minibatch_step


@pytest.fixture
def agent(compose_config):
    return compose_config("experiment=fast", experiment=None).agent


@pytest.mark.parametrize("schedule", ["adaptive", "linear"])
def test_the_plain_step_moves_the_networks_as_the_projects_step_does(agent, schedule):
    agent = agent.copy()
    agent.lr_schedule = schedule  # fast's is adaptive
    torch.manual_seed(0)
    ours = factories.make_learner(agent, 69, 8, torch.device("cpu"))
    theirs = copy.deepcopy(ours)
    theirs.optimizer = factories.make_optimizer(agent, theirs.params)
    theirs.optimizer.load_state_dict(ours.optimizer.state_dict())
    data = synthetic_batch(ours, 256, 69, torch.Generator().manual_seed(1))
    index = torch.randperm(256, generator=torch.Generator().manual_seed(2))
    before = [p.detach().clone() for p in ours.params]
    got = minibatch_step(data, index, ours, StepOptions.of(agent))
    want = plain_step(theirs, data, index, agent)
    moved = max(float((a.detach() - b).abs().max()) for a, b in zip(ours.params, before))
    assert moved > 1e-5  # the step did something to compare
    for a, b in zip(ours.params, theirs.params):
        torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-6)
    assert float(got["loss/grad_norm"]) == pytest.approx(float(want["grad_norm"]), rel=1e-4)
    assert float(got["loss/kl_estimate"]) == pytest.approx(float(want["kl_estimate"]),
                                                           rel=1e-3)
    # the rate each took its step with: adapted alike (the synthetic batch's KL is
    # outside the band), or left alone
    assert ours.lr == pytest.approx(theirs.lr, rel=1e-12)
    assert (ours.lr != float(agent.lr)) == (schedule == "adaptive")


def test_a_plain_step_with_another_clip_moves_the_networks_otherwise(agent):
    torch.manual_seed(0)
    ours = factories.make_learner(agent, 69, 8, torch.device("cpu"))
    theirs = copy.deepcopy(ours)
    theirs.optimizer = factories.make_optimizer(agent, theirs.params)
    data = synthetic_batch(ours, 256, 69, torch.Generator().manual_seed(1))
    index = torch.arange(256)
    minibatch_step(data, index, ours, StepOptions.of(agent))
    other = agent.copy()
    other.clip_epsilon = 0.01
    plain_step(theirs, data, index, other)
    assert any(not torch.allclose(a, b, rtol=1e-4, atol=1e-6)
               for a, b in zip(ours.params, theirs.params))


def test_the_command_prints_the_project_and_plain_step_at_each_size():
    done = subprocess.run([sys.executable, "-m", "neural_homeostat.diagnostics.update_step",
                           "sizes=[64,128]", "steps=2", "repeats=1"],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert [line.split()[0] for line in lines[2:4]] == ["64", "128"]
    assert all(float(line.split()[3]) > 0 for line in lines[2:4])
