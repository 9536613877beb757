"""The Beta policy and the value network (SPEC 5).

Both networks read the flat float32 observation under ``"observation"``. The policy
writes ``"alpha"``, ``"beta"`` (each ``(..., d)``), a sample ``"action"`` in ``[0, 1]^d``
and its log-probability ``"action_log_prob"`` (``(...)``, summed over the ``d``
dimensions); mapping the action to the environment's ``[-1, 1]^d`` is an env transform.
The critic writes ``"state_value"`` (``(..., 1)``). Widths, activation and gains are
arguments; the defaults are SPEC's.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict import TensorDictBase
from tensordict.nn import InteractionType, TensorDictModule
from torch import nn
from torchrl.data import Bounded
from torchrl.modules import ProbabilisticActor, ValueOperator

from neural_homeostat.agents.beta import LOG_PROB_EPS, IndependentBeta

OBSERVATION_KEY = "observation"
ACTION_KEY = "action"
#: Written by the actor at collection time, read by the loss as the old log-prob.
LOG_PROB_KEY = "action_log_prob"
ALPHA_KEY = "alpha"
BETA_KEY = "beta"
VALUE_KEY = "state_value"

ACTIVATIONS: dict[str, type[nn.Module]] = {
    "tanh": nn.Tanh, "relu": nn.ReLU, "elu": nn.ELU, "silu": nn.SiLU, "gelu": nn.GELU,
}
"""The activations a config may name (``agent.activation``)."""


def _activation_class(activation: str | type[nn.Module]) -> type[nn.Module]:
    """An activation module class, from itself or from a name such as ``"tanh"``."""
    if isinstance(activation, str):
        try:
            return ACTIVATIONS[activation.lower()]
        except KeyError:
            raise ValueError(f"unknown activation {activation!r}; "
                             f"choose one of {sorted(ACTIVATIONS)}") from None
    return activation


def _orthogonal_linear(in_features: int, out_features: int, gain: float) -> nn.Linear:
    """A linear layer with orthogonal weights scaled by ``gain`` and zero bias."""
    layer = nn.Linear(in_features, out_features)
    nn.init.orthogonal_(layer.weight, gain=gain)
    nn.init.zeros_(layer.bias)
    return layer


def _trunk(in_features: int, hidden: Sequence[int], activation: str | type[nn.Module],
           gain: float, norm: nn.Module | None = None,
           layer_norm: bool = False) -> nn.Sequential:
    """``norm`` (if given), then Linear (+ LayerNorm) + activation per entry of
    ``hidden``; empty ``hidden`` and no ``norm`` give the identity."""
    act = _activation_class(activation)
    layers: list[nn.Module] = [] if norm is None else [norm]
    for width in hidden:
        layers.append(_orthogonal_linear(in_features, int(width), gain))
        if layer_norm:
            layers.append(nn.LayerNorm(int(width)))
        layers.append(act())
        in_features = int(width)
    return nn.Sequential(*layers)


class BetaPolicyNet(nn.Module):
    """Observation -> ``(alpha, beta)``: an MLP trunk and two linear heads.

    ``alpha = softplus(h_alpha) + 1`` and ``beta = softplus(h_beta) + 1``, so both exceed 1
    and the Beta density is unimodal and zero at the bounds. With head gain 0.01 the
    heads start near 0 and ``alpha ~= beta ~= 1 + ln 2 ~= 1.69``.

    Args:
      obs_dim: observation size.
      action_dim: action size ``d``.
      hidden: hidden widths of the trunk.
      activation: activation class or name, after every hidden layer.
      head_gain: orthogonal gain of the two heads.
      hidden_gain: orthogonal gain of the hidden layers.
      norm: a module applied to the observation first (the running observation
        normalisation, :class:`~neural_homeostat.agents.normalization.
        RunningObservationNorm`, shared with the critic); None: the raw observation.
      layer_norm: a LayerNorm after every hidden linear layer, before its activation.
    """

    def __init__(self, obs_dim: int, action_dim: int, hidden: Sequence[int] = (256, 64),
                 activation: str | type[nn.Module] = nn.Tanh, head_gain: float = 0.01,
                 hidden_gain: float = 1.0, norm: nn.Module | None = None,
                 layer_norm: bool = False) -> None:
        super().__init__()
        hidden = tuple(int(w) for w in hidden)
        self.trunk = _trunk(obs_dim, hidden, activation, hidden_gain, norm, layer_norm)
        features = hidden[-1] if hidden else obs_dim
        self.alpha_head = _orthogonal_linear(features, action_dim, head_gain)
        self.beta_head = _orthogonal_linear(features, action_dim, head_gain)

    def forward(self, observation: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        z = self.trunk(observation)
        return self._concentrations(self.alpha_head(z), self.beta_head(z))

    def direct(self, observation: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """:meth:`forward` without ``nn.Module``'s call machinery: each layer's own
        ``forward`` is called directly (no hooks run). The same operations, so the same
        values; for the collector, which calls the network once per step on a small
        batch, where that machinery costs more than the arithmetic."""
        z = observation
        for layer in self.trunk:
            z = layer.forward(z)
        return self._concentrations(self.alpha_head.forward(z), self.beta_head.forward(z))

    @staticmethod
    def _concentrations(h_alpha: torch.Tensor, h_beta: torch.Tensor
                        ) -> tuple[torch.Tensor, torch.Tensor]:
        """``softplus(h) + 1`` of both heads' outputs."""
        return (nn.functional.softplus(h_alpha) + 1.0,
                nn.functional.softplus(h_beta) + 1.0)


def make_actor(obs_dim: int, action_dim: int, hidden: Sequence[int] = (256, 64),
               activation: str | type[nn.Module] = nn.Tanh, head_gain: float = 0.01,
               hidden_gain: float = 1.0, log_prob_eps: float = LOG_PROB_EPS,
               norm: nn.Module | None = None, layer_norm: bool = False
               ) -> ProbabilisticActor:
    """The Beta policy as a TorchRL actor (SPEC 5).

    Reads ``"observation"``; writes ``"alpha"``, ``"beta"``, ``"action"`` in
    ``[0, 1]^d`` and ``"action_log_prob"``. Outside any ``set_exploration_type``
    context it samples (``InteractionType.RANDOM``); under ``DETERMINISTIC`` it returns
    the mean ``alpha / (alpha + beta)`` and under ``MODE`` the mode.

    Args:
      obs_dim: observation size (69 for TRP, 49 for thermal).
      action_dim: action size ``d`` (8 for TRP, 9 for thermal).
      hidden: hidden widths of the shared trunk.
      activation: activation class or name.
      head_gain: orthogonal gain of the alpha and beta heads.
      hidden_gain: orthogonal gain of the hidden layers.
      log_prob_eps: clamp applied to actions before ``log_prob`` (see
        :data:`~neural_homeostat.agents.beta.LOG_PROB_EPS`).
      norm: the observation's normalisation, applied first (see :class:`BetaPolicyNet`).
      layer_norm: a LayerNorm after every hidden linear layer.
    """
    net = BetaPolicyNet(obs_dim, action_dim, hidden, activation, head_gain, hidden_gain,
                        norm, layer_norm)
    module = TensorDictModule(net, in_keys=[OBSERVATION_KEY], out_keys=[ALPHA_KEY, BETA_KEY])
    return ProbabilisticActor(
        module,
        in_keys=[ALPHA_KEY, BETA_KEY],
        out_keys=[ACTION_KEY],
        spec=Bounded(low=0.0, high=1.0, shape=(action_dim,), dtype=torch.float32),
        distribution_class=IndependentBeta,
        distribution_kwargs={"eps": log_prob_eps},
        return_log_prob=True,
        log_prob_key=LOG_PROB_KEY,
        default_interaction_type=InteractionType.RANDOM,
    )


class ValueNetwork(ValueOperator):
    """TorchRL's :class:`~torchrl.modules.ValueOperator` that, called on a tensordict
    alone, runs its network on the observation and writes the value in place, without
    tensordict.nn's dispatch around the call (the same operations; the PPO loss calls
    the critic once per minibatch, where that dispatch costs more than a small
    minibatch's arithmetic hides). Any other call takes ValueOperator's path."""

    def forward(self, tensordict: TensorDictBase | None = None, *args, **kwargs):
        if args or kwargs or not isinstance(tensordict, TensorDictBase):
            return super().forward(tensordict, *args, **kwargs)
        tensordict.set(self.out_keys[0], self.module(tensordict.get(self.in_keys[0])))
        return tensordict


def make_critic(obs_dim: int, hidden: Sequence[int] = (256, 64),
                activation: str | type[nn.Module] = nn.Tanh, hidden_gain: float = 1.0,
                output_gain: float = 1.0, norm: nn.Module | None = None,
                layer_norm: bool = False) -> ValueOperator:
    """The value network ``V(observation)``, separate from the policy (SPEC 5).

    Reads ``"observation"``; writes ``"state_value"`` of shape ``(..., 1)``.

    Args:
      obs_dim: observation size.
      hidden: hidden widths.
      activation: activation class or name.
      hidden_gain: orthogonal gain of the hidden layers.
      output_gain: orthogonal gain of the scalar output layer.
      norm: the observation's normalisation, applied first (the actor's own module).
      layer_norm: a LayerNorm after every hidden linear layer.
    """
    hidden = tuple(int(w) for w in hidden)
    features = hidden[-1] if hidden else obs_dim
    net = nn.Sequential(_trunk(obs_dim, hidden, activation, hidden_gain, norm, layer_norm),
                        _orthogonal_linear(features, 1, output_gain))
    return ValueNetwork(net, in_keys=[OBSERVATION_KEY], out_keys=[VALUE_KEY])
