"""Running observation normalisation and return-based reward scaling."""

from __future__ import annotations

import pytest
import torch

from neural_homeostat.agents.models import make_actor, make_critic
from neural_homeostat.agents.normalization import ReturnScaler, RunningObservationNorm


def test_the_observation_norm_is_the_identity_before_its_first_update():
    x = torch.randn(5, 7)
    assert torch.equal(RunningObservationNorm(7)(x), x)


def test_batches_merged_one_by_one_give_the_mean_and_variance_of_all_of_them():
    torch.manual_seed(0)
    norm = RunningObservationNorm(4)
    parts = [torch.randn(n, 4, dtype=torch.float64) * 3 + 2 for n in (5, 17, 1, 40)]
    for part in parts:
        norm.update(part)
    every = torch.cat(parts)
    assert int(norm.count) == len(every)
    torch.testing.assert_close(norm.mean, every.mean(0), rtol=0, atol=1e-12)
    torch.testing.assert_close(norm.var, every.var(0, unbiased=False), rtol=0, atol=1e-12)


def test_normalised_observations_have_zero_mean_unit_variance_and_are_clipped():
    torch.manual_seed(1)
    norm = RunningObservationNorm(3, clip=2.0)
    x = torch.randn(1000, 3) * torch.tensor([0.01, 1.0, 100.0]) + 5
    norm.update(x)
    y = norm(x)
    torch.testing.assert_close(y.mean(0), torch.zeros(3), atol=0.05, rtol=0)
    assert y.abs().max() <= 2.0
    assert norm(torch.full((1, 3), 1e6)).max() == 2.0


def test_the_statistics_are_buffers_of_the_actor_and_critic_that_share_them():
    norm = RunningObservationNorm(6)
    actor, critic = make_actor(6, 2, hidden=(8,), norm=norm), make_critic(6, (8,), norm=norm)
    norm.update(torch.randn(10, 6) + 3)
    keys = [k for k in actor.state_dict() if k.endswith((".shift", ".scale", ".count"))]
    assert len(keys) == 3
    other = make_actor(6, 2, hidden=(8,), norm=RunningObservationNorm(6))
    other.load_state_dict(actor.state_dict())
    obs = torch.randn(4, 6)
    from tensordict import TensorDict
    from tensordict.nn import InteractionType, set_interaction_type
    with set_interaction_type(InteractionType.DETERMINISTIC):
        a = actor(TensorDict({"observation": obs}, [4]))["action"]
        b = other(TensorDict({"observation": obs}, [4]))["action"]
    assert torch.equal(a, b)
    assert any(m is norm for m in critic.modules())


def test_a_nonpositive_clip_is_refused():
    with pytest.raises(ValueError, match="clip"):
        RunningObservationNorm(3, clip=0.0)


def test_the_running_return_restarts_after_an_episode_ends_and_carries_across_batches():
    scaler = ReturnScaler(1, gamma=0.5)
    reward = torch.tensor([[[1.0], [1.0], [1.0]]])
    done = torch.tensor([[[False], [True], [False]]])
    scaler.scale_(reward.clone(), done)
    # returns seen: 1, 1.5 (episode ends), 1; carried on: 1
    assert float(scaler.returns[0]) == 1.0
    torch.testing.assert_close(scaler.mean, torch.tensor(3.5 / 3, dtype=torch.float64))
    scaler.scale_(torch.tensor([[[2.0]]]), torch.tensor([[[False]]]))
    assert float(scaler.returns[0]) == 2.5


def test_rewards_are_divided_in_place_by_the_returns_standard_deviation():
    torch.manual_seed(2)
    scaler = ReturnScaler(3, gamma=0.9)
    reward = torch.randn(3, 50, 1) * 1e-3
    raw = reward.clone()
    out = scaler.scale_(reward, torch.zeros(3, 50, 1, dtype=torch.bool))
    assert out is reward
    torch.testing.assert_close(reward, raw / scaler.std)
    assert scaler.std < 0.05


def test_a_batch_of_another_number_of_environments_is_refused():
    with pytest.raises(ValueError, match="environments"):
        ReturnScaler(2, 0.99).scale_(torch.zeros(3, 4, 1), torch.zeros(3, 4, 1, dtype=torch.bool))
