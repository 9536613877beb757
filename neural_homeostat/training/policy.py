"""The policy in a checkpoint: what training writes and the experiments read back.

A checkpoint (:mod:`~neural_homeostat.runs.checkpoint`) holds the actor's
``state_dict`` under :data:`ACTOR`, beside the run's config, whose ``agent`` node
sets the networks (:func:`make_models` builds them, for training and for reading a
policy back). :func:`policy_state` is what training stores of its actor,
:func:`load_policy` puts it back into a learner's actor, and :func:`read_policy`
rebuilds the actor from a loaded checkpoint alone.

Policy files, the part of a checkpoint that acting needs, are written and read by
:mod:`neural_homeostat.runs.policy_file`; :func:`read_policy` reads their payload as a
checkpoint's.
"""

from __future__ import annotations

from typing import Any, Mapping

import torch
from omegaconf import DictConfig, OmegaConf
from tensordict.nn import ProbabilisticTensorDictSequential, TensorDictModule

from neural_homeostat.agents import make_actor, make_critic
from neural_homeostat.agents.normalization import RunningObservationNorm
from neural_homeostat.runs.checkpoint import ACTOR
from neural_homeostat.training.config import PPOConfig

def make_models(agent: DictConfig, obs_dim: int, action_dim: int,
                device: torch.device) -> tuple[ProbabilisticTensorDictSequential,
                                               TensorDictModule]:
    """The Beta actor and the separate critic (SPEC 5) on ``device``; with
    ``agent.obs_norm`` both read the observation through one
    :class:`~neural_homeostat.agents.normalization.RunningObservationNorm`."""
    hidden, activation = tuple(int(w) for w in agent.hidden), str(agent.activation)
    norm = (RunningObservationNorm(obs_dim, clip=float(agent.obs_norm_clip))
            if agent.obs_norm else None)
    layer_norm = bool(agent.layer_norm)
    actor = make_actor(obs_dim, action_dim, hidden=hidden, activation=activation,
                       head_gain=agent.head_gain, norm=norm, layer_norm=layer_norm)
    critic = make_critic(obs_dim, hidden=hidden, activation=activation, norm=norm,
                         layer_norm=layer_norm)
    return actor.to(device), critic.to(device)


def policy_state(actor: torch.nn.Module) -> dict[str, Any]:
    """What a checkpoint stores of the policy."""
    return {ACTOR: actor.state_dict()}


def load_policy(actor: torch.nn.Module, state: Mapping[str, Any]) -> None:
    """Loads a checkpoint's policy into ``actor`` (of the same networks)."""
    actor.load_state_dict(state[ACTOR])


def policy_sizes(actor_state: Mapping[str, torch.Tensor]) -> tuple[int, int]:
    """(observation size, action size) of a stored policy: the columns of its first
    weight matrix and the rows of its alpha head.

    Raises:
      ValueError: the state is not a Beta policy network's.
    """
    matrices = [(k, v) for k, v in actor_state.items()
                if isinstance(v, torch.Tensor) and v.ndim == 2]
    heads = [v for k, v in matrices if k.endswith("alpha_head.weight")]
    if not matrices or not heads:
        raise ValueError("the checkpoint's actor is not a Beta policy network")
    return int(matrices[0][1].shape[1]), int(heads[0].shape[0])


def stored_agent(agent: Mapping[str, Any]) -> Any:
    """A stored ``agent`` node over the schema's defaults: a checkpoint written before
    an option existed reads as that option's default (the paper's networks)."""
    return OmegaConf.merge(OmegaConf.structured(PPOConfig), OmegaConf.create(dict(agent)))


def read_policy(state: Mapping[str, Any]) -> ProbabilisticTensorDictSequential:
    """The actor of a loaded checkpoint, on the CPU and in eval mode, built from the
    networks its config names.

    Raises:
      ValueError: the stored policy does not fit the networks of its config.
    """
    obs_dim, action_dim = policy_sizes(state[ACTOR])
    actor, _ = make_models(stored_agent(state["config"]["agent"]), obs_dim,
                           action_dim, torch.device("cpu"))
    try:
        load_policy(actor, state)
    except RuntimeError as err:
        raise ValueError(f"the stored policy does not fit the networks of its config "
                         f"({str(err).splitlines()[0]})") from None
    actor.eval()
    return actor


__all__ = ["ACTOR", "load_policy", "make_models", "policy_sizes", "policy_state",
           "read_policy"]
