"""GAE bootstraps through a death under the reset semantics, not under the terminal one.

A hand-made three-step trajectory s0 -> s1 -> s2 -> s3 ends in a death at the last step.
The value network reads the value off the observation, so every number is known:
V(s) = (1, 2, 3) and V(s3) = 10, rewards (0, 0, -1).
"""

from __future__ import annotations

import pytest
import torch
from omegaconf import OmegaConf
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import nn

from neural_homeostat.envs.specs import death_flags
from neural_homeostat.training.factories import make_gae

GAMMA, LMBDA = 0.99, 0.95
V = torch.tensor([1.0, 2.0, 3.0])
V_NEXT = torch.tensor([2.0, 3.0, 10.0])
REWARD = torch.tensor([0.0, 0.0, -1.0])


class ReadValue(nn.Module):
    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        return observation[..., :1]


def trajectory(death_is_terminal: bool) -> TensorDict:
    died = torch.tensor([False, False, True]).unsqueeze(-1)
    flags = death_flags(died, torch.zeros_like(died), death_is_terminal)
    return TensorDict({
        "observation": V.unsqueeze(-1),
        "next": TensorDict({"observation": V_NEXT.unsqueeze(-1),
                            "reward": REWARD.unsqueeze(-1), **flags}, [3]),
    }, [3])


def gae(death_is_terminal: bool) -> TensorDict:
    agent = OmegaConf.create({"gamma": GAMMA, "lmbda": LMBDA})
    critic = TensorDictModule(ReadValue(), in_keys=["observation"],
                              out_keys=["state_value"])
    td = trajectory(death_is_terminal)
    with torch.no_grad():
        make_gae(agent, critic)(td)
    return td


def by_hand(bootstrap_last: bool) -> tuple[torch.Tensor, torch.Tensor]:
    next_value = V_NEXT.clone()
    if not bootstrap_last:
        next_value[2] = 0.0
    delta = REWARD + GAMMA * next_value - V
    adv = torch.zeros(3)
    adv[2] = delta[2]
    adv[1] = delta[1] + GAMMA * LMBDA * adv[2]
    adv[0] = delta[0] + GAMMA * LMBDA * adv[1]
    return adv, adv + V


def test_the_reset_semantics_reports_death_as_a_truncation():
    flags = trajectory(death_is_terminal=False)["next"]
    assert flags["done"][2] and flags["truncated"][2] and not flags["terminated"][2]


def test_gae_bootstraps_through_a_death_under_the_reset_semantics():
    td = gae(death_is_terminal=False)
    adv, target = by_hand(bootstrap_last=True)
    assert td["value_target"][2].item() == pytest.approx(-1.0 + GAMMA * 10.0)
    torch.testing.assert_close(td["advantage"].squeeze(-1), adv)
    torch.testing.assert_close(td["value_target"].squeeze(-1), target)


def test_gae_does_not_bootstrap_through_a_terminal_death():
    td = gae(death_is_terminal=True)
    adv, target = by_hand(bootstrap_last=False)
    assert td["value_target"][2].item() == pytest.approx(-1.0)
    torch.testing.assert_close(td["advantage"].squeeze(-1), adv)
    torch.testing.assert_close(td["value_target"].squeeze(-1), target)
