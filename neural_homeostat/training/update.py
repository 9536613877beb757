"""The PPO update of one iteration: GAE over the batch, then epochs of minibatches.

Each minibatch is one gradient step (norm clipping, Adam) whose gradient is
accumulated over chunks of ``agent.grad_chunk`` samples (SPEC 5).
"""

from __future__ import annotations

import collections
import math

import torch
from omegaconf import DictConfig
from tensordict import TensorDictBase

from neural_homeostat.agents import standardise_advantage, total_loss
from neural_homeostat.training.factories import Learner
from neural_homeostat.training.metrics import LOSS_KEYS, LOSS_METRICS

_LOSS_INPUTS = ("observation", "action", "action_log_prob", "state_value", "advantage",
                "value_target")


def rows(data: TensorDictBase, index: torch.Tensor) -> TensorDictBase:
    """``data[index]`` for a 1-D ``data`` and index tensor, with ``index_select``: on
    the CPU several times faster than the advanced indexing of ``data[index]``."""
    return data.apply(lambda t: t.index_select(0, index), batch_size=index.shape)


def minibatch_step(data: TensorDictBase, index: torch.Tensor, learner: Learner,
                   agent: DictConfig) -> dict[str, torch.Tensor]:
    """One gradient step (norm clipping, Adam) on the minibatch ``data[index]``.

    The minibatch goes through the loss in chunks of ``agent.grad_chunk`` samples (0:
    all at once), the last one possibly shorter. Every ``loss_*`` entry of the loss is
    a mean over its samples, so backpropagating each chunk's total loss weighted by
    ``len(chunk) / len(index)`` accumulates exactly the gradient of the whole
    minibatch's loss. The metrics are weighted the same way, so the per-sample means
    (the losses, ``entropy``, ``clip_fraction``, ``kl_estimate``) are the whole
    minibatch's; ``explained_variance`` (1 - var(residual) / var(target), not a mean)
    becomes the size-weighted mean of the chunks' values, and equals the minibatch's
    only when there is a single chunk.

    Returns the minibatch's ``loss/`` metrics (:data:`LOSS_KEYS` the loss produced) as
    detached scalar tensors.
    """
    chunk = int(agent.grad_chunk) or len(index)
    metrics: dict[str, torch.Tensor] = {}

    def add(name: str, value: torch.Tensor) -> None:
        metrics[name] = metrics[name] + value if name in metrics else value

    learner.optimizer.zero_grad(set_to_none=True)
    for part in index.split(chunk):
        weight = len(part) / len(index)
        out = learner.loss(rows(data, part))
        loss = total_loss(out) * weight
        loss.backward()
        for name, key in LOSS_METRICS.items():
            if key in out.keys():
                add(name, out.get(key).detach().mean() * weight)
        add("loss/total", loss.detach())
    metrics["loss/grad_norm"] = torch.nn.utils.clip_grad_norm_(learner.params,
                                                               agent.max_grad_norm)
    learner.optimizer.step()
    return metrics


def ppo_update(batch: TensorDictBase, learner: Learner,
               agent: DictConfig) -> dict[str, float]:
    """GAE and advantage standardisation over the whole batch, then the PPO epochs.

    With ``agent.reward_scale`` the batch's rewards are first divided, in place, by
    the running standard deviation of the discounted return (the learner's
    :class:`~neural_homeostat.agents.normalization.ReturnScaler`).

    Each epoch shuffles the batch into minibatches of ``agent.minibatch_size``, one
    :func:`minibatch_step` each. Returns the ``loss/`` metrics averaged over every
    minibatch of the iteration.
    """
    if learner.reward_scaler is not None:
        learner.reward_scaler.scale_(batch.get(("next", "reward")),
                                     batch.get(("next", "done")))
    with torch.no_grad():
        learner.gae(batch)
    standardise_advantage(batch)
    flat = batch.select(*_LOSS_INPUTS).reshape(-1)
    n, size = flat.numel(), int(agent.minibatch_size)
    sums: dict[str, float] = collections.defaultdict(float)
    steps = 0
    for _ in range(int(agent.epochs)):
        for index in torch.randperm(n, device=flat.device).split(size):
            for name, value in minibatch_step(flat, index, learner, agent).items():
                sums[name] += float(value)
            steps += 1
    return {k: (sums[k] / steps if k in sums else math.nan) for k in LOSS_KEYS}


__all__ = ["minibatch_step", "ppo_update", "rows"]
