"""A trained agent loads from its run, acts, and refuses what it cannot drive."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import torch

import neural_homeostat as nh
from neural_homeostat import rollout
from neural_homeostat.experiments import perturbation
from neural_homeostat.experiments.driving.agent import AgentError, load_agent, load_agents
from neural_homeostat.runs import checkpoint as ckpt


@pytest.mark.parametrize("task, obs_dim, action_dim", [("trp", 69, 8),
                                                        ("thermal", 49, 9)])
def test_an_agent_loads_from_its_run_directory_or_its_checkpoint_file(
        tiny_runs, task, obs_dim, action_dim):
    run = tiny_runs[task]
    from_dir = load_agent(run)
    from_file = load_agent(run / "checkpoints" / "iter_00001.pt", task=task)
    assert (from_dir.task, from_dir.obs_dim, from_dir.action_dim) == (task, obs_dim,
                                                                      action_dim)
    assert from_dir.iteration == 2 and from_file.iteration == 1
    assert from_dir.source == run / "checkpoints" / "last.pt"
    assert from_dir.name == run.name


def test_an_agent_of_another_task_is_refused_naming_both(tiny_runs):
    with pytest.raises(AgentError, match="'trp' task, not of 'thermal'"):
        load_agent(tiny_runs["trp"], task="thermal")
    with pytest.raises(AgentError, match="different tasks"):
        load_agents(f"{tiny_runs['trp']},{tiny_runs['thermal']}")


def test_a_policy_whose_observation_size_differs_from_its_config_is_refused(
        tiny_runs, tmp_path):
    state = ckpt.load(tiny_runs["trp"] / "checkpoints" / "last.pt")
    state["config"]["env"]["sensor_bins"] = 10  # the policy still reads 69 values
    state.pop("format")
    bad = ckpt.save(tmp_path / "other.pt", state)
    with pytest.raises(AgentError, match="reads 69 observation values but the trp task "
                                         "of its config gives 49"):
        load_agent(bad)


def test_a_missing_or_damaged_checkpoint_is_refused_with_its_path(tiny_runs, tmp_path):
    with pytest.raises(AgentError, match="no checkpoint in"):
        load_agent(tmp_path)
    damaged = tmp_path / "damaged.pt"
    damaged.write_bytes((tiny_runs["trp"] / "checkpoints" / "last.pt").read_bytes()[:500])
    with pytest.raises(AgentError, match="damaged.pt is corrupt"):
        load_agent(damaged)


def test_an_experiment_may_not_change_the_observation_size(tiny_runs):
    agent = load_agent(tiny_runs["trp"])
    with pytest.raises(AgentError, match="reads 69 observation values"):
        agent.make_env(1, seed=0, sensor_bins=10)


def test_the_composer_policy_acts_in_minus_one_one_and_is_reproducible(tiny_runs):
    agent = load_agent(tiny_runs["thermal"])
    obs = nh.load("thermal", seed=0).reset().observation
    first = agent.composer_policy(seed=4)
    second = agent.composer_policy(seed=4)
    state = torch.get_rng_state()
    a, b = first(obs), second(obs)
    assert torch.equal(state, torch.get_rng_state())  # its own generator
    assert a.shape == (9,) and np.all(np.abs(a) <= 1.0)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(first(obs), a)  # it samples


def test_the_composer_policy_refuses_another_observation_size(tiny_runs):
    policy = load_agent(tiny_runs["trp"]).composer_policy()
    with pytest.raises(AgentError, match="reads 69 observation values, this "
                                         "environment gives 49"):
        policy(nh.load("thermal", seed=0).reset().observation)


def test_the_rollout_command_drives_a_checkpoint_and_refuses_another_task(
        tiny_runs, tmp_path, command, capsys):
    out = tmp_path / "trace.npz"
    assert command(rollout.main, "task=trp", "policy=checkpoint",
                   f"checkpoint={tiny_runs['trp']}", "steps=5", f"out={out}",
                   "progress=false") == 0
    assert out.is_file()
    assert command(rollout.main, "task=thermal", "policy=checkpoint",
                   f"checkpoint={tiny_runs['trp']}", "steps=5", f"out={out}") == 2
    assert "error:" in capsys.readouterr().err


def test_a_command_refuses_an_agent_of_the_wrong_task_in_one_line(tiny_runs, tmp_path,
                                                                  command, capsys):
    assert command(perturbation.main, f"run={tiny_runs['trp']}",
                   f"out={tmp_path}") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("error:") and "not of 'thermal'" in err[-1]
    assert not (tmp_path / "perturbation.npz").exists()


def test_a_copied_run_directory_still_loads(tiny_runs, tmp_path):
    copy = shutil.copytree(tiny_runs["trp"], tmp_path / "moved")
    assert load_agent(copy).source == copy / "checkpoints" / "last.pt"


def test_the_mean_policy_is_deterministic_and_the_random_one_samples(tiny_runs):
    agent = load_agent(tiny_runs["trp"])
    td = agent.make_env(1, seed=0).reset()
    act = {kind: [agent.policy(kind)(td.clone())["action"] for _ in range(2)]
           for kind in ("mean", "random")}
    assert torch.equal(*act["mean"])
    assert not torch.equal(*act["random"])
    assert ((act["random"][0] >= 0) & (act["random"][0] <= 1)).all()
    with pytest.raises(AgentError, match="unknown exploration 'greedy'"):
        agent.policy("greedy")
