"""The learner's levers (``agent.obs_norm``, ``agent.reward_scale``,
``agent.layer_norm``): off, the paper's run; on, a run that keeps its statistics
with its policy and resumes exactly."""

from __future__ import annotations

import pandas as pd
import torch
from tensordict import TensorDict
from tensordict.nn import InteractionType, set_interaction_type

from neural_homeostat.agents.normalization import RunningObservationNorm
from neural_homeostat.training import train
from neural_homeostat.runs import checkpoint as ckpt
from neural_homeostat.runs.policy_file import read_policy_file, write_policy_file
from neural_homeostat.training.policy import read_policy

TIMING = ("train/fps", "train/time_collect_s", "train/time_update_s")
LEVERS = ("agent.obs_norm=true", "agent.reward_scale=true", "agent.layer_norm=true")


def learned(run_dir) -> pd.DataFrame:
    return pd.read_csv(run_dir / "metrics.csv").drop(columns=list(TIMING))


def test_off_the_checkpoint_holds_no_statistics_and_the_networks_are_the_papers(
        compose_config, tmp_path):
    train(compose_config(), tmp_path)
    state = ckpt.load(tmp_path / "checkpoints" / "last.pt")
    assert "reward_scaler" not in state
    assert not [k for k in state["actor"] if k.endswith((".shift", ".scale"))]


def test_on_the_resumed_run_repeats_an_uninterrupted_one_exactly(straight_and_resumed):
    straight, resumed = straight_and_resumed("iterations=3", "env.nutrient_decay=0.03",
                                             *LEVERS)
    a = ckpt.load(straight / "checkpoints" / "last.pt")
    b = ckpt.load(resumed / "checkpoints" / "last.pt")
    for net in ("actor", "critic", "reward_scaler"):
        assert all(torch.equal(a[net][k], b[net][k]) for k in a[net]), net
    pd.testing.assert_frame_equal(learned(straight), learned(resumed))


def test_the_observation_statistics_count_every_collected_step(compose_config, tmp_path):
    train(compose_config("agent.obs_norm=true"), tmp_path)
    state = ckpt.load(tmp_path / "checkpoints" / "last.pt")
    (count,) = [v for k, v in state["actor"].items() if k.endswith(".count")]
    assert int(count) == 512  # two iterations of 256 steps


def test_the_logged_reward_is_the_bodys_not_the_scaled_one(compose_config, tmp_path):
    train(compose_config(), tmp_path / "raw")
    train(compose_config("agent.reward_scale=true"), tmp_path / "scaled")
    raw, scaled = learned(tmp_path / "raw"), learned(tmp_path / "scaled")
    # The first iteration collects with the same initial policy.
    assert raw["train/reward_mean"][0] == scaled["train/reward_mean"][0]
    assert raw["loss/critic"][0] != scaled["loss/critic"][0]


def test_a_policy_file_carries_the_statistics_and_acts_as_the_trained_actor(
        compose_config, tmp_path):
    train(compose_config("agent.obs_norm=true"), tmp_path)
    state = ckpt.load(tmp_path / "checkpoints" / "last.pt")
    path = write_policy_file(state, tmp_path / "policy.pt", {"run": "test"})
    from_file = read_policy(read_policy_file(path))
    from_checkpoint = read_policy(state)
    norms = [m for m in from_file.modules() if isinstance(m, RunningObservationNorm)]
    assert len(norms) == 1 and int(norms[0].count) == 512
    obs = TensorDict({"observation": torch.randn(8, 69) * 5}, [8])
    with set_interaction_type(InteractionType.DETERMINISTIC):
        a = from_file(obs.clone())["action"]
        b = from_checkpoint(obs.clone())["action"]
        plain = norms[0].scale.clone()
        norms[0].scale.fill_(1.0)
        norms[0].shift.zero_()
        c = from_file(obs.clone())["action"]
    assert torch.equal(a, b) and not torch.equal(a, c)
    assert not torch.equal(plain, torch.ones_like(plain))
