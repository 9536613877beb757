"""Tests of the Beta actor and the critic (SPEC 5): keys, initialisation, sampling."""

from __future__ import annotations

import math

import pytest
import torch
from tensordict import TensorDict
from torch import distributions as D
from torch import nn
from torchrl.envs.utils import ExplorationType, set_exploration_type

from neural_homeostat.agents.models import BetaPolicyNet, make_actor, make_critic

# (obs_dim, action_dim) for TRP and thermal (SPEC 2, 3).
TASKS = {"trp": (69, 8), "thermal": (49, 9)}
SOFTPLUS_0_PLUS_1 = 1.0 + math.log(2.0)


def observations(obs_dim: int, n: int = 256, seed: int = 0) -> TensorDict:
    g = torch.Generator().manual_seed(seed)
    return TensorDict({"observation": 3.0 * torch.randn(n, obs_dim, generator=g)}, [n])


def policy_net(actor) -> BetaPolicyNet:
    (net,) = [m for m in actor.modules() if isinstance(m, BetaPolicyNet)]
    return net


def singular_values(layer: nn.Linear) -> torch.Tensor:
    return torch.linalg.svdvals(layer.weight.detach())


@pytest.mark.parametrize("task", TASKS)
def test_initial_alpha_and_beta_are_softplus_zero_plus_one(task):
    obs_dim, act_dim = TASKS[task]
    torch.manual_seed(0)
    td = make_actor(obs_dim, act_dim)(observations(obs_dim))
    assert td["alpha"].shape == td["beta"].shape == (256, act_dim)
    expected = torch.full((256, act_dim), SOFTPLUS_0_PLUS_1)
    assert torch.allclose(td["alpha"], expected, atol=1e-2)
    assert torch.allclose(td["beta"], expected, atol=1e-2)


@pytest.mark.parametrize("task", TASKS)
def test_the_actor_writes_action_and_its_summed_log_prob(task):
    obs_dim, act_dim = TASKS[task]
    torch.manual_seed(0)
    td = make_actor(obs_dim, act_dim)(observations(obs_dim))
    assert td["action"].shape == (256, act_dim)
    assert td["action_log_prob"].shape == (256,)
    by_hand = D.Beta(td["alpha"], td["beta"]).log_prob(td["action"]).sum(-1)
    assert torch.allclose(td["action_log_prob"], by_hand, atol=1e-5)


def test_sampled_actions_lie_inside_the_unit_cube():
    torch.manual_seed(1)
    # Push the concentrations to extremes too, so samples crowd against 0 and 1.
    actor = make_actor(69, 8, head_gain=5.0)
    td = actor(observations(69, n=4096))
    assert ((td["action"] >= 0.0) & (td["action"] <= 1.0)).all()
    assert torch.isfinite(td["action_log_prob"]).all()


def test_the_actor_samples_by_default_and_returns_the_mean_when_deterministic():
    torch.manual_seed(2)
    actor = make_actor(69, 8)
    obs = observations(69, n=16)
    first, second = actor(obs.clone())["action"], actor(obs.clone())["action"]
    assert not torch.allclose(first, second)
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        td = actor(obs.clone())
    assert torch.allclose(td["action"], td["alpha"] / (td["alpha"] + td["beta"]))


def test_the_actor_declares_a_unit_cube_action_spec():
    spec = make_actor(69, 8).spec["action"]
    assert spec.shape == (8,)
    assert torch.equal(spec.space.low, torch.zeros(8))
    assert torch.equal(spec.space.high, torch.ones(8))


def test_actor_heads_are_orthogonal_with_gain_one_hundredth_and_zero_bias():
    torch.manual_seed(3)
    net = policy_net(make_actor(69, 8))
    for head in (net.alpha_head, net.beta_head):
        assert head.weight.shape == (8, 64)
        assert torch.allclose(singular_values(head), torch.full((8,), 0.01), atol=1e-6)
        assert torch.equal(head.bias, torch.zeros(8))


def test_actor_hidden_layers_are_256_then_64_tanh_orthogonal_gain_one_zero_bias():
    torch.manual_seed(4)
    net = policy_net(make_actor(69, 8))
    linears = [m for m in net.trunk if isinstance(m, nn.Linear)]
    assert [tuple(m.weight.shape) for m in linears] == [(256, 69), (64, 256)]
    assert sum(isinstance(m, nn.Tanh) for m in net.trunk) == 2
    for layer in linears:
        sv = singular_values(layer)
        assert torch.allclose(sv, torch.ones_like(sv), atol=1e-5)
        assert torch.equal(layer.bias, torch.zeros_like(layer.bias))


def test_critic_is_a_separate_256_64_tanh_mlp_orthogonal_gain_one_zero_bias():
    torch.manual_seed(5)
    critic = make_critic(49)
    linears = [m for m in critic.modules() if isinstance(m, nn.Linear)]
    assert [tuple(m.weight.shape) for m in linears] == [(256, 49), (64, 256), (1, 64)]
    assert sum(isinstance(m, nn.Tanh) for m in critic.modules()) == 2
    for layer in linears:
        sv = singular_values(layer)
        assert torch.allclose(sv, torch.ones_like(sv), atol=1e-5)
        assert torch.equal(layer.bias, torch.zeros_like(layer.bias))


def test_critic_writes_state_value_of_shape_batch_by_one():
    torch.manual_seed(6)
    td = make_critic(49)(observations(49, n=7))
    assert td["state_value"].shape == (7, 1)


def test_actor_and_critic_share_no_parameters():
    actor, critic = make_actor(69, 8), make_critic(69)
    assert not {id(p) for p in actor.parameters()} & {id(p) for p in critic.parameters()}


def test_widths_activation_and_gains_are_arguments():
    torch.manual_seed(7)
    actor = make_actor(10, 3, hidden=(32,), activation="relu", head_gain=0.5, hidden_gain=2.0)
    net = policy_net(actor)
    (hidden,) = [m for m in net.trunk if isinstance(m, nn.Linear)]
    assert hidden.weight.shape == (32, 10)
    assert any(isinstance(m, nn.ReLU) for m in net.trunk)
    assert torch.allclose(singular_values(hidden), torch.full((10,), 2.0), atol=1e-5)
    assert torch.allclose(singular_values(net.alpha_head), torch.full((3,), 0.5), atol=1e-6)
    critic = make_critic(10, hidden=(16, 8))
    shapes = [tuple(m.weight.shape) for m in critic.modules() if isinstance(m, nn.Linear)]
    assert shapes == [(16, 10), (8, 16), (1, 8)]


def test_an_unknown_activation_name_is_rejected():
    with pytest.raises(ValueError, match="unknown activation"):
        make_actor(10, 3, activation="swishy")


@pytest.mark.parametrize("activation", ["tanh", "relu", "elu", "silu"])
@pytest.mark.parametrize("hidden", [(256, 64), (32,), ()])
def test_the_direct_forward_gives_the_module_calls_values_bit_for_bit(activation, hidden):
    torch.manual_seed(0)
    net = BetaPolicyNet(69, 8, hidden=hidden, activation=activation, head_gain=1.0)
    obs = observations(69, n=10)["observation"]
    for direct, called in zip(net.direct(obs), net(obs)):
        assert torch.equal(direct, called)
