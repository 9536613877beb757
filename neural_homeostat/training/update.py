"""The PPO update of one iteration: GAE over the batch, then epochs of minibatches.

Each minibatch is one gradient step (norm clipping, Adam) whose gradient is
accumulated over chunks of ``agent.grad_chunk`` samples (SPEC 5).

Two optional controls of the update's size (both off by default, as in the paper):

- ``agent.target_kl`` (SB3's rule): a minibatch whose KL estimate, measured before
  its step, exceeds ``1.5 * target_kl`` is not stepped, and the iteration's epochs
  stop there;
- ``agent.lr_schedule=adaptive`` (RSL-RL's and Brax's rule): before each step the
  learning rate is divided by ``agent.adaptive_lr_factor`` when the minibatch's KL
  estimate exceeds ``2 * desired_kl`` and multiplied by it when it is below
  ``desired_kl / 2``, within ``[adaptive_lr_min, adaptive_lr_max]``. The rate lives in
  the optimiser's state, so a resumed run carries it on exactly;
- ``agent.lr_schedule=adaptive_update``: the same rule once per update, on the KL of
  the whole update (``update/kl``), after its last step: every step of an update takes
  the same rate, and the next update starts where this one left it. The per-step rule
  reads each minibatch's KL against the collecting policy, so it climbs from the
  floor anew in every update (a ramp); this one does not.

After the epochs, :func:`update_health` measures once, on the whole batch, how far the
update moved the policy and how well the critic fits (the ``update/`` metrics).
"""

from __future__ import annotations

import collections
import dataclasses
import math

import torch
from omegaconf import DictConfig
from tensordict import TensorDictBase

from neural_homeostat.agents import standardise_advantage, total_loss
from neural_homeostat.agents.models import LOG_PROB_KEY, VALUE_KEY
from neural_homeostat.training.config import LRSchedule
from neural_homeostat.training.factories import Learner
from neural_homeostat.training.metrics import LOSS_KEYS, LOSS_METRICS

_LOSS_INPUTS = ("observation", "action", "action_log_prob", "state_value", "advantage",
                "value_target")

TARGET_KL_MARGIN = 1.5
"""SB3's early stop: epochs end once a minibatch's KL passes this times the target."""

ADAPTIVE_KL_BAND = 2.0
"""The adaptive rate moves when the KL leaves [desired / band, desired * band]."""


def rows(data: TensorDictBase, index: torch.Tensor) -> TensorDictBase:
    """``data[index]`` for a 1-D ``data`` and index tensor, with ``index_select``: on
    the CPU several times faster than the advanced indexing of ``data[index]``."""
    return data.apply(lambda t: t.index_select(0, index), batch_size=index.shape)


def adapted_lr(lr: float, kl: float, agent: DictConfig | StepOptions) -> float:
    """The next learning rate of ``agent.lr_schedule=adaptive`` after a KL of ``kl``."""
    desired, factor = float(agent.desired_kl), float(agent.adaptive_lr_factor)
    if kl > desired * ADAPTIVE_KL_BAND:
        lr = lr / factor
    elif kl < desired / ADAPTIVE_KL_BAND:
        lr = lr * factor
    return min(max(lr, float(agent.adaptive_lr_min)), float(agent.adaptive_lr_max))


@dataclasses.dataclass(frozen=True)
class StepOptions:
    """The ``agent`` values one minibatch step reads, read once per update (an
    OmegaConf lookup costs more than a small minibatch's arithmetic can hide)."""

    grad_chunk: int
    max_grad_norm: float
    target_kl: float | None
    adaptive: bool
    desired_kl: float
    adaptive_lr_factor: float
    adaptive_lr_min: float
    adaptive_lr_max: float

    @classmethod
    def of(cls, agent: DictConfig | StepOptions) -> StepOptions:
        if isinstance(agent, StepOptions):
            return agent
        target = agent.target_kl
        return cls(grad_chunk=int(agent.grad_chunk),
                   max_grad_norm=float(agent.max_grad_norm),
                   target_kl=None if target is None else float(target),
                   adaptive=str(agent.lr_schedule) == LRSchedule.adaptive.value,
                   desired_kl=float(agent.desired_kl),
                   adaptive_lr_factor=float(agent.adaptive_lr_factor),
                   adaptive_lr_min=float(agent.adaptive_lr_min),
                   adaptive_lr_max=float(agent.adaptive_lr_max))


def minibatch_step(data: TensorDictBase, index: torch.Tensor, learner: Learner,
                   agent: DictConfig | StepOptions) -> dict[str, torch.Tensor]:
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

    With ``agent.target_kl`` set and the minibatch's KL estimate (measured before the
    step) above ``1.5 * target_kl``, no step is taken and ``"stopped"`` is 1 in the
    result. With ``agent.lr_schedule=adaptive`` the learning rate is adapted to that
    KL before the step (see the module), and before such a stop as well: the KL that
    stops the update lowers the rate the next update starts from (else the rate stays
    where the last step left it, at its ceiling in ladder rung n).

    Returns the minibatch's ``loss/`` metrics (:data:`LOSS_KEYS` the loss produced) as
    detached scalar tensors, and ``"stopped"``.
    """
    opts = StepOptions.of(agent)
    chunk = opts.grad_chunk or len(index)
    parts = index.split(chunk) if chunk < len(index) else (index,)
    names: list[str] = []
    values = total = None
    learner.optimizer.zero_grad(set_to_none=True)
    for part in parts:
        out = learner.loss(rows(data, part))
        loss = total_loss(out)
        if not names:
            names = [name for name, key in LOSS_METRICS.items() if key in out.keys()]
        part_values = torch.stack([out.get(LOSS_METRICS[name]).detach().reshape(())
                                   for name in names])
        if len(parts) > 1:  # one chunk: a weight of 1, and the same bits without it
            weight = len(part) / len(index)
            loss, part_values = loss * weight, part_values * weight
        loss.backward()
        values = part_values if values is None else values + part_values
        total = loss.detach() if total is None else total + loss.detach()
    metrics = dict(zip(names, values.unbind()))
    metrics["loss/total"] = total
    if opts.target_kl is not None or opts.adaptive:
        kl = float(metrics["loss/kl_estimate"])  # one host read, only with a control on
        if opts.adaptive:  # before a stop too: else a stopped update keeps a high rate
            learner.set_lr(adapted_lr(learner.lr, kl, opts))
        if opts.target_kl is not None and kl > TARGET_KL_MARGIN * opts.target_kl:
            learner.optimizer.zero_grad(set_to_none=True)
            metrics["loss/grad_norm"] = torch.tensor(math.nan)
            metrics["stopped"] = torch.tensor(1.0)
            return metrics
    metrics["loss/grad_norm"] = torch.nn.utils.clip_grad_norm_(learner.params,
                                                               opts.max_grad_norm)
    learner.optimizer.step()
    metrics["stopped"] = torch.tensor(0.0)
    return metrics


@torch.no_grad()
def update_health(flat: TensorDictBase, learner: Learner,
                  agent: DictConfig) -> dict[str, float]:
    """How far the whole update moved the policy, measured once on the whole batch.

    ``flat`` is the iteration's batch (1-D) with the collection-time log-probs and
    values. With the updated networks:

    - ``update/kl``: mean((rho - 1) - log rho), rho = pi_new(a|s) / pi_old(a|s), the
      estimate of KL(pi_old || pi_new) of the whole update (not a mean over minibatches);
    - ``update/clip_fraction``: the share of samples with |rho - 1| > clip_epsilon;
    - ``update/explained_variance``: 1 - var(target - V_new) / var(target);
    - ``update/concentration``: the Beta policy's mean alpha + beta over samples and
      action dimensions (1 + 1 = 2 is uniform; larger is more deterministic);
    - ``update/action_std``: the mean per-dimension standard deviation of the action,
      in action units ([0, 1]).
    """
    out: dict[str, float] = {}
    sums = collections.defaultdict(float)
    n = flat.numel()
    eps = float(agent.clip_epsilon)
    residuals, targets = [], []
    for index in torch.arange(n, device=flat.device).split(int(agent.grad_chunk) or n):
        part = rows(flat, index)
        dist = learner.actor.get_dist(part)
        log_ratio = dist.log_prob(part.get("action")) - part.get(LOG_PROB_KEY)
        alpha, beta = dist.alpha, dist.beta
        total = alpha + beta
        std = (alpha * beta / (total.square() * (total + 1.0))).sqrt()
        sums["kl"] += float((torch.expm1(log_ratio) - log_ratio).sum())
        sums["clip"] += float(((log_ratio.exp() - 1.0).abs() > eps).float().sum())
        sums["conc"] += float(total.mean(-1).sum())
        sums["std"] += float(std.mean(-1).sum())
        value = learner.critic(part.select("observation")).get(VALUE_KEY)
        targets.append(part.get("value_target").reshape(-1))
        residuals.append(targets[-1] - value.reshape(-1))
    target, residual = torch.cat(targets).double(), torch.cat(residuals).double()
    var = float(target.var(correction=0))
    out["update/kl"] = sums["kl"] / n
    out["update/clip_fraction"] = sums["clip"] / n
    out["update/explained_variance"] = (1.0 - float(residual.var(correction=0)) / var
                                        if var > 0 else math.nan)
    out["update/concentration"] = sums["conc"] / n
    out["update/action_std"] = sums["std"] / n
    return out


def ppo_update(batch: TensorDictBase, learner: Learner,
               agent: DictConfig) -> dict[str, float]:
    """GAE and advantage standardisation over the whole batch, then the PPO epochs.

    With ``agent.reward_scale`` the batch's rewards are first divided, in place, by
    the running standard deviation of the discounted return (the learner's
    :class:`~neural_homeostat.agents.normalization.ReturnScaler`).

    Each epoch shuffles the batch into minibatches of ``agent.minibatch_size``, one
    :func:`minibatch_step` each, until ``agent.target_kl`` (if set) stops them. Returns
    the ``loss/`` metrics averaged over every minibatch of the iteration (a stopped
    minibatch's included: its losses were measured), and the ``update/`` metrics:
    :func:`update_health`, the gradient steps taken (``update/steps``), the epochs
    begun (``update/epochs``), the learning rate after the update (``update/lr_end``;
    with ``lr_schedule=adaptive_update``, the rate adapted to ``update/kl``, which the
    next update takes) and the largest rate a step of it took (``update/lr_peak``: with
    the adaptive rate, the top of the ramp that ``lr_end`` cannot show).
    """
    if learner.reward_scaler is not None:
        learner.reward_scaler.scale_(batch.get(("next", "reward")),
                                     batch.get(("next", "done")))
    with torch.no_grad():
        learner.gae(batch)
    standardise_advantage(batch)
    flat = batch.select(*_LOSS_INPUTS).reshape(-1)
    n, size = flat.numel(), int(agent.minibatch_size)
    opts = StepOptions.of(agent)
    sums: dict[str, float] = collections.defaultdict(float)
    counts: dict[str, int] = collections.defaultdict(int)
    steps = epochs = 0
    stopped = False
    lr_peak = 0.0
    for _ in range(int(agent.epochs)):
        epochs += 1
        for index in torch.randperm(n, device=flat.device).split(size):
            result = minibatch_step(flat, index, learner, opts)
            stopped = bool(result.pop("stopped"))
            if stopped:  # measured, not stepped: no gradient norm to count
                result.pop("loss/grad_norm")
            for name, value in result.items():
                sums[name] += float(value)
                counts[name] += 1
            steps += not stopped
            if stopped:
                break
            lr_peak = max(lr_peak, learner.lr)  # the rate this step took
        if stopped:
            break
    out = {k: (sums[k] / counts[k] if counts[k] else math.nan) for k in LOSS_KEYS}
    out.update(update_health(flat, learner, agent))
    if str(agent.lr_schedule) == LRSchedule.adaptive_update.value:
        learner.set_lr(adapted_lr(learner.lr, out["update/kl"], opts))
    out.update({"update/steps": float(steps), "update/epochs": float(epochs),
                "update/lr_end": learner.lr,
                "update/lr_peak": lr_peak if steps else learner.lr})
    return out


__all__ = ["ADAPTIVE_KL_BAND", "StepOptions", "TARGET_KL_MARGIN", "adapted_lr",
           "minibatch_step",
           "ppo_update", "rows", "update_health"]
