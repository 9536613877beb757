"""An independent Beta distribution over the action dimensions (SPEC 5).

TorchRL 0.14 ships no Beta distribution. :class:`IndependentBeta` wraps
``torch.distributions.Beta`` in ``Independent(..., 1)`` so that ``log_prob`` and
``entropy`` are summed over the last (action) axis, and adds what
``tensordict.nn.ProbabilisticTensorDictModule`` asks of a distribution class:
keyword parameters that match the actor's output keys (``alpha``, ``beta``) and a
``deterministic_sample``.
"""

from __future__ import annotations

import torch
from torch import distributions as D

#: Default clamp for ``log_prob``: a sample is moved into ``[eps, 1 - eps]`` first.
#: In float32 the spacing just below 1 is about 6e-8, so ``1 - 1e-6`` is still distinct
#: from 1, and at the clamp the log-density stays finite (for alpha = beta = 1.69 it is
#: about -9.5 per dimension instead of -inf or +inf).
LOG_PROB_EPS = 1e-6


class IndependentBeta(D.Independent):
    """``Beta(alpha, beta)`` independently in each action dimension; support ``[0, 1]^d``.

    Args:
      alpha: the first concentration (torch's ``concentration1``, the exponent of
        ``x``), shape ``(..., d)``, positive.
      beta: the second concentration (torch's ``concentration0``, the exponent of
        ``1 - x``), shape ``(..., d)``, positive.
      eps: ``log_prob`` evaluates the density at ``clamp(x, eps, 1 - eps)``, so a sample
        at exactly 0 or 1 (which float32 sampling can produce) has a finite log-prob.
        Samples themselves are never clamped.
      validate_args: passed to ``torch.distributions``.

    ``batch_shape`` is ``(...)`` and ``event_shape`` is ``(d,)``: ``log_prob`` and
    ``entropy`` return one value per batch element, summed over the ``d`` dimensions.
    """

    def __init__(self, alpha: torch.Tensor, beta: torch.Tensor, eps: float = LOG_PROB_EPS,
                 validate_args: bool | None = None) -> None:
        if not 0.0 < eps < 0.5:
            raise ValueError(f"eps must lie in (0, 0.5), got {eps}.")
        self.eps = float(eps)
        base = D.Beta(concentration1=alpha, concentration0=beta, validate_args=validate_args)
        super().__init__(base, reinterpreted_batch_ndims=1, validate_args=validate_args)

    @property
    def alpha(self) -> torch.Tensor:
        """The first concentration, shape ``(..., d)``."""
        return self.base_dist.concentration1

    @property
    def beta(self) -> torch.Tensor:
        """The second concentration, shape ``(..., d)``."""
        return self.base_dist.concentration0

    @property
    def mode(self) -> torch.Tensor:
        """The per-dimension mode, ``(alpha - 1) / (alpha + beta - 2)`` when both exceed 1."""
        return self.base_dist.mode

    @property
    def deterministic_sample(self) -> torch.Tensor:
        """Action under ``InteractionType.DETERMINISTIC``: the mean ``alpha / (alpha + beta)``."""
        return self.mean

    def log_prob(self, value: torch.Tensor) -> torch.Tensor:
        """Log-density summed over the action axis at ``value`` clamped to ``[eps, 1-eps]``."""
        return super().log_prob(value.clamp(self.eps, 1.0 - self.eps))

    def expand(self, batch_shape: torch.Size, _instance: IndependentBeta | None = None
               ) -> IndependentBeta:
        """The same distribution with its parameters broadcast to ``batch_shape``."""
        shape = torch.Size(batch_shape) + self.event_shape
        return type(self)(self.alpha.expand(shape), self.beta.expand(shape), eps=self.eps,
                          validate_args=False)
