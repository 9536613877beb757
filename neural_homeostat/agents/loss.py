"""PPO with clipped surrogate and KL penalty; whole-batch advantage standardisation (SPEC 5).

The paper maximises (eq. 4)

    J = E_old[ L_clip - c1 L_vf + c2 S(pi) - c3 D(pi_old || pi) ],
    D  = mean((rho - 1) - log rho),   rho = pi(a|s) / pi_old(a|s).

:class:`ClipKLPPOLoss` reuses TorchRL's :class:`~torchrl.objectives.ClipPPOLoss` for the
clipped surrogate, the clipped value loss and the entropy bonus, and adds ``loss_kl``.
Every ``loss_*`` entry is to be minimised; the training loop backpropagates their sum,
:func:`total_loss`.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import ProbabilisticTensorDictSequential, TensorDictModule, dispatch
from torchrl.objectives import ClipPPOLoss

#: The entries of :meth:`ClipKLPPOLoss.forward` whose sum is the loss to minimise:
#: ``-L_clip``, ``c1 * L_vf``, ``-c2 * S`` and ``c3 * D``.
LOSS_KEYS = ("loss_objective", "loss_critic", "loss_entropy", "loss_kl")

#: The value errors TorchRL's loss offers (``agent.loss_critic_type``).
CRITIC_LOSSES = ("l2", "l1", "smooth_l1")


class ClipKLPPOLoss(ClipPPOLoss):
    """Clipped PPO plus the penalty ``c3 * mean((rho - 1) - log rho)``.

    Input keys (of one minibatch): ``"observation"``, ``"action"``,
    ``"action_log_prob"`` (the behaviour policy's, no grad), ``"advantage"`` (already
    standardised over the whole batch by :func:`standardise_advantage`; this loss never
    renormalises it), ``"value_target"`` and ``"state_value"`` (the critic's value at
    collection time, the centre of the value clipping).

    Output keys: the four :data:`LOSS_KEYS`, each a scalar, plus detached diagnostics
    from ClipPPOLoss (``clip_fraction``, ``entropy``, ``kl_approx`` = mean(-log rho),
    ``value_clip_fraction``, ``explained_variance``, ``ESS``, ``max_ratio``,
    ``mean_ratio``) and ``kl_estimate`` = mean((rho - 1) - log rho), the penalised
    quantity before the coefficient.

    Args:
      actor_network: the policy (from :func:`~neural_homeostat.agents.models.make_actor`).
      critic_network: the value network (from
        :func:`~neural_homeostat.agents.models.make_critic`).
      clip_epsilon: surrogate clipping, the ratio is clipped to ``[1 - eps, 1 + eps]``.
      critic_coeff: ``c1``, the value-loss weight.
      clip_value: value clipping: the new value may move at most this far (in reward
        units) from ``"state_value"`` before its error stops improving the loss; ``None``
        turns it off.
      entropy_coeff: ``c2``, the entropy-bonus weight.
      kl_coeff: ``c3``, the KL-penalty weight.
      loss_critic_type: ``"l2"`` (squared error, not halved), ``"l1"`` or ``"smooth_l1"``.
      separate_losses: if True, the critic loss sends no gradient into shared parameters
        (there are none with separate networks).
      reduction: ``"mean"`` (default), ``"sum"`` or ``"none"`` over the minibatch.
    """

    def __init__(self, actor_network: ProbabilisticTensorDictSequential,
                 critic_network: TensorDictModule, *, clip_epsilon: float = 0.3,
                 critic_coeff: float = 0.5, clip_value: float | None = 10.0,
                 entropy_coeff: float = 0.001, kl_coeff: float = 0.001,
                 loss_critic_type: str = "l2", separate_losses: bool = False,
                 reduction: str | None = None) -> None:
        # TorchRL checks the critic loss type only at the first update; check it here.
        if str(loss_critic_type) not in CRITIC_LOSSES:
            raise ValueError(f"unknown loss_critic_type {loss_critic_type!r}; choose one "
                             f"of {', '.join(CRITIC_LOSSES)}")
        # Every keyword is spelled out: ClipPPOLoss swallows unknown ones silently.
        super().__init__(
            actor_network,
            critic_network,
            clip_epsilon=float(clip_epsilon),
            entropy_bonus=True,
            entropy_coeff=float(entropy_coeff),
            critic_coeff=float(critic_coeff),
            loss_critic_type=str(loss_critic_type),
            normalize_advantage=False,  # SPEC 5: standardised once per whole batch instead
            separate_losses=separate_losses,
            reduction=reduction,
            clip_value=None if clip_value is None else float(clip_value),
            # The networks' own parameters, not functional copies swapped in and out
            # of the modules on every call: the same maths for a fraction of the
            # overhead per minibatch (no target networks are used).
            functional=False,
        )
        self.register_coeff_buffer("kl_coeff", float(kl_coeff))
        self._log_ratio: torch.Tensor | None = None
        self._policy = _direct_policy(actor_network)

    @property
    def out_keys(self) -> list[str]:
        if self._out_keys is None:
            self._out_keys = [*super().out_keys, "loss_kl", "kl_estimate"]
        return self._out_keys

    @out_keys.setter
    def out_keys(self, values: list[str]) -> None:
        self._out_keys = values

    def _get_cur_log_prob(self, tensordict: TensorDictBase, params=None):
        # TorchRL's own hook for this (see its NotImplementedError): for the project's
        # actor (a network writing the distribution's parameters, then the
        # distribution) the network is called on the observation and the distribution
        # built from its outputs directly, the same operations as get_dist without the
        # tensordict modules around them. Any other actor, other parameters (a
        # target actor) or a functional loss takes TorchRL's path.
        if self._policy is None or params is not None or self.functional:
            return super()._get_cur_log_prob(tensordict, params)
        net, in_key, names, distribution, kwargs = self._policy
        action = tensordict.get(self.tensor_keys.action)
        if action.requires_grad:
            raise RuntimeError(
                f"tensordict stored {self.tensor_keys.action} requires grad.")
        dist = distribution(**dict(zip(names, net(tensordict.get(in_key)))), **kwargs)
        return dist.log_prob(action), dist, False

    def _log_weight(self, tensordict: TensorDictBase, adv_shape: torch.Size):
        # ClipPPOLoss computes log rho = new - old log-prob here; keep it (with its
        # graph) for the KL penalty instead of running the actor a second time.
        out = super()._log_weight(tensordict, adv_shape)
        self._log_ratio = out[0]
        return out

    @dispatch
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """The loss entries for one minibatch; see the class docstring for the keys."""
        self._log_ratio = None
        try:
            td_out = super().forward(tensordict)
            log_ratio = self._log_ratio
        finally:
            self._log_ratio = None
        # (rho - 1) - log rho, written with expm1 so it is accurate for small log rho
        # and exactly zero when the policy has not changed.
        kl = torch.expm1(log_ratio) - log_ratio
        td_out.set("loss_kl", self._reduce_loss(self.kl_coeff * kl, tensordict).squeeze(-1))
        td_out.set("kl_estimate",
                   self._reduce_loss(kl.detach(), tensordict, reduction="mean").squeeze(-1))
        return td_out


def _direct_policy(actor: object) -> tuple | None:
    """``(net, input key, parameter names, distribution class, its other kwargs)`` of
    an actor that is a :class:`TensorDictModule` of one input whose outputs are the
    inputs of the distribution module that follows it (the project's
    :func:`~neural_homeostat.agents.models.make_actor`); None for any other actor."""
    if not isinstance(actor, ProbabilisticTensorDictSequential) or len(actor.module) != 2:
        return None
    params, dist = actor.module
    if (type(params) is not TensorDictModule or len(params.in_keys) != 1
            or list(params.out_keys) != list(getattr(dist, "in_keys", ()))
            or not hasattr(dist, "distribution_class")):
        return None
    names = tuple(getattr(dist, "dist_keys", None) or dist.in_keys)
    kwargs = dict(getattr(dist, "distribution_kwargs", None) or {})
    return params.module, params.in_keys[0], names, dist.distribution_class, kwargs


def total_loss(losses: TensorDictBase) -> torch.Tensor:
    """The scalar to backpropagate: the sum of the :data:`LOSS_KEYS` present in ``losses``."""
    return sum(losses.get(key) for key in LOSS_KEYS if key in losses.keys())


@torch.no_grad()
def standardise_advantage(td: TensorDictBase, key: str = "advantage",
                          eps: float = 1e-8) -> TensorDictBase:
    """Standardise ``td[key]`` to zero mean and unit (population) std over every element.

    Call once per PPO iteration on the whole collected batch (SPEC 5: 300,000 steps),
    after GAE and before splitting into minibatches. Statistics are taken in float64
    over all axes (environments and time together); ``eps`` is added to the std.
    The entry is replaced (not modified in place); ``td`` is returned.
    """
    adv = td.get(key)
    a64 = adv.double()
    mean = a64.mean()
    std = a64.std(correction=0)
    td.set(key, ((a64 - mean) / (std + eps)).to(adv.dtype))
    return td
