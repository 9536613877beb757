"""Policy files and the pretrained agents that ship with the package."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import neural_homeostat
from neural_homeostat import pretrained
from neural_homeostat.experiments.driving.agent import AgentError, load_agent, save_policy


def test_a_policy_file_acts_exactly_as_the_checkpoint_it_came_from(tiny_runs, tmp_path):
    run = tiny_runs["trp"]
    path = save_policy(run, tmp_path / "policy.pt", {"run": str(run)})
    assert path.stat().st_size < 500_000
    from_file, from_run = load_agent(path, task="trp"), load_agent(run, task="trp")
    assert from_file.provenance == {"run": str(run)}
    env = neural_homeostat.load("trp", seed=4)
    obs = env.reset().observation
    a = from_file.composer_policy(seed=1, exploration="mean")(obs)
    b = from_run.composer_policy(seed=1, exploration="mean")(obs)
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("task", sorted(pretrained.FILES))
def test_each_pretrained_agent_loads_with_its_provenance_or_says_it_is_missing(task):
    if not Path(pretrained.__file__).with_name(pretrained.FILES[task]).is_file():
        with pytest.raises(AgentError, match="no pretrained .* agent ships"):
            pretrained.load(task)
        return
    agent = pretrained.load(task)
    assert agent.task == task
    for key in ("run", "command", "commit", "frames", "test_length_mean"):
        assert key in agent.provenance
    assert agent.provenance["frames"] > 0


def test_the_pretrained_trp_agent_forages():
    # A random policy eats about one ball per 3,000 steps; the pretrained shaped agent
    # eats several in that time (its run's test episodes: 98 balls in 36,939 steps).
    agent = pretrained.load("trp")
    env = neural_homeostat.load("trp", seed=0)
    act = agent.composer_policy(seed=0)
    ts, eaten = env.reset(), 0
    for _ in range(3000):
        ts = env.step(act(ts.observation))
        eaten += int(env.task.last_eaten.sum())
        if ts.last():
            break
    assert eaten >= 3


def test_the_pretrained_thermal_agent_moves_less_when_it_feels_hot(tmp_path):
    # Fig. 5 b, c: the temperature it sees held at +0.2 (hot) and -0.2 (cold). Its
    # run's protocol (10 runs of 4,000 steps) measured 0.32 x; a short one suffices.
    from neural_homeostat.experiments import clamping

    clamping.clamping(clamping.ClampingConfig(
        run=str(pretrained.path("thermal")), runs=3, steps=300, out=str(tmp_path),
        progress=False))
    summary = pd.read_csv(tmp_path / "thermal_clamping.csv").set_index("clamp")
    assert summary.loc[0.2, "motor_rms_mean"] <= 0.8 * summary.loc[-0.2, "motor_rms_mean"]
