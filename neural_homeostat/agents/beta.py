"""An independent Beta distribution over the action dimensions (SPEC 5).

TorchRL 0.14 ships no Beta distribution. :class:`IndependentBeta` wraps
``torch.distributions.Beta`` in ``Independent(..., 1)`` so that ``log_prob`` and
``entropy`` are summed over the last (action) axis, and adds what
``tensordict.nn.ProbabilisticTensorDictModule`` asks of a distribution class:
keyword parameters that match the actor's output keys (``alpha``, ``beta``) and a
``deterministic_sample``.

``log_prob`` and ``entropy`` are written out for the Beta instead of going through
torch's Dirichlet (which stacks the two concentrations and, in the backward pass, calls
torch's slow CPU ``digamma`` for every ``lgamma``): one distribution computes
``log B(alpha, beta)`` and the digammas once, for both, and the gradients are the
closed forms (digammas for ``log_prob``, trigammas for ``entropy``). The values are
torch's to float32 rounding.
"""

from __future__ import annotations

import functools

import torch
from torch import distributions as D
from torch.distributions.utils import broadcast_all

#: Default clamp for ``log_prob``: a sample is moved into ``[eps, 1 - eps]`` first.
#: In float32 the spacing just below 1 is about 6e-8, so ``1 - 1e-6`` is still distinct
#: from 1, and at the clamp the log-density stays finite (for alpha = beta = 1.69 it is
#: about -9.5 per dimension instead of -inf or +inf).
LOG_PROB_EPS = 1e-6


def digamma(x: torch.Tensor) -> torch.Tensor:
    """``torch.digamma(x)``, faster on float32 CPU tensors whose elements are all >= 1.

    For those, ``psi(x) = psi(x + 6) - sum_{i<6} 1 / (x + i)`` with the asymptotic series
    of ``psi`` at ``x + 6 >= 7`` (truncation error below 1e-9), the reciprocals taken in
    pairs, ``1/y + 1/(y+1) = (2y + 1) / (y (y + 1))``; its float32 rounding error is
    about that of ``torch.digamma``. Any other tensor (an element below 1 or NaN, another
    dtype or device, where torch's is fast) goes to ``torch.digamma``. No gradient: the
    callers write their own.
    """
    if x.dtype != torch.float32 or x.device.type != "cpu" or not bool((x >= 1.0).all()):
        return torch.digamma(x)
    shifted = x + 6.0
    r = shifted.reciprocal()
    r2 = r * r
    series = r2 * (1 / 12 - r2 * (1 / 120 - r2 * (1 / 252 - r2 * (1 / 240 - r2 / 132))))
    out = torch.log(shifted) - 0.5 * r - series
    for i in (0.0, 2.0, 4.0):
        y = x + i if i else x
        out = out - (2.0 * y + 1.0) / (y * (y + 1.0))
    return out


def _log_beta_function(alpha: torch.Tensor, beta: torch.Tensor) -> torch.Tensor:
    """``log B(alpha, beta) = lgamma(alpha) + lgamma(beta) - lgamma(alpha + beta)``."""
    return torch.lgamma(alpha) + torch.lgamma(beta) - torch.lgamma(alpha + beta)


def _log_density(alpha: torch.Tensor, beta: torch.Tensor, x: torch.Tensor,
                 log_beta: torch.Tensor) -> torch.Tensor:
    """The Beta log-density at ``x`` (already clamped), summed over the last axis."""
    return ((alpha - 1.0) * torch.log(x) + (beta - 1.0) * torch.log(1.0 - x)
            - log_beta).sum(-1)


_SAMPLE_DIRICHLET = getattr(torch, "_sample_dirichlet", None)
"""torch's Dirichlet sampling op (private; None in a torch without it)."""


@torch.no_grad()
def sample_with_log_prob(alpha: torch.Tensor, beta: torch.Tensor,
                         eps: float = LOG_PROB_EPS) -> tuple[torch.Tensor, torch.Tensor]:
    """``(s, IndependentBeta(alpha, beta, eps).log_prob(s))`` for a sample ``s`` of that
    distribution, without building it: the collector's path, once per step.

    Bit for bit what ``IndependentBeta(alpha, beta, eps)`` gives for ``sample()`` and
    then ``log_prob``: the same draw from torch's random state (torch's Beta samples
    the Dirichlet of ``stack([alpha, beta], -1)`` and keeps the first coordinate) and
    the same float operations. No gradient. ``alpha`` and ``beta`` have the same shape
    ``(..., d)``; ``s`` has it too and the log-prob is ``(...)``.
    """
    # torch._sample_dirichlet is the op Dirichlet.rsample calls; its name is private,
    # so a test holds this to IndependentBeta.sample under the same seed, and a torch
    # without it takes the distribution's own path (the same draw, only slower).
    if _SAMPLE_DIRICHLET is None:
        dist = IndependentBeta(alpha, beta, eps=eps)
        sample = dist.sample()
        return sample, dist.log_prob(sample)
    sample = _SAMPLE_DIRICHLET(torch.stack([alpha, beta], -1)).select(-1, 0)
    x = sample.clamp(eps, 1.0 - eps)
    return sample, _log_density(alpha, beta, x, _log_beta_function(alpha, beta))


class _LogBeta(torch.autograd.Function):
    """``log B(alpha, beta)`` from its precomputed value; the digammas of its gradient
    come from ``dist`` only when a backward pass asks for them (never while collecting,
    where log-probs are taken without gradient)."""

    @staticmethod
    def forward(ctx, alpha, beta, log_beta, dist):
        ctx.dist = dist
        return log_beta.clone()

    @staticmethod
    def backward(ctx, grad):
        psi_alpha, psi_beta, psi_total = ctx.dist._digammas
        return grad * (psi_alpha - psi_total), grad * (psi_beta - psi_total), None, None


class _BetaEntropy(torch.autograd.Function):
    """Per-dimension entropy ``log B(a, b) - (a-1) psi(a) - (b-1) psi(b) + (a+b-2) psi(a+b)``.

    Its gradient is ``-(a-1) psi'(a) + (a+b-2) psi'(a+b)`` (and likewise in ``b``).
    """

    @staticmethod
    def forward(ctx, alpha, beta, log_beta, psi_alpha, psi_beta, psi_total):
        total = alpha + beta
        ctx.save_for_backward(alpha, beta, total)
        return (log_beta - (alpha - 1.0) * psi_alpha - (beta - 1.0) * psi_beta
                + (total - 2.0) * psi_total)

    @staticmethod
    def backward(ctx, grad):
        alpha, beta, total = ctx.saved_tensors
        common = (total - 2.0) * torch.polygamma(1, total)
        return (grad * (common - (alpha - 1.0) * torch.polygamma(1, alpha)),
                grad * (common - (beta - 1.0) * torch.polygamma(1, beta)), *[None] * 4)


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
        # Kept as given (broadcast): torch's Beta holds them stacked, and reading them
        # back from the stack would route their gradients through it.
        self._alpha, self._beta = broadcast_all(alpha, beta)
        base = D.Beta(concentration1=alpha, concentration0=beta, validate_args=validate_args)
        super().__init__(base, reinterpreted_batch_ndims=1, validate_args=validate_args)

    @property
    def alpha(self) -> torch.Tensor:
        """The first concentration, shape ``(..., d)``."""
        return self._alpha

    @property
    def beta(self) -> torch.Tensor:
        """The second concentration, shape ``(..., d)``."""
        return self._beta

    @property
    def mode(self) -> torch.Tensor:
        """The per-dimension mode, ``(alpha - 1) / (alpha + beta - 2)`` when both exceed 1."""
        return self.base_dist.mode

    @property
    def deterministic_sample(self) -> torch.Tensor:
        """Action under ``InteractionType.DETERMINISTIC``: the mean ``alpha / (alpha + beta)``."""
        return self.mean

    @functools.cached_property
    def _log_beta(self) -> torch.Tensor:
        """``log B(alpha, beta)``, no gradient (its gradient is :class:`_LogBeta`'s)."""
        with torch.no_grad():
            return _log_beta_function(self.alpha, self.beta)

    @functools.cached_property
    def _digammas(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``psi(alpha)``, ``psi(beta)``, ``psi(alpha + beta)`` (no gradient), shared by
        ``entropy`` and the gradient of ``log_prob``."""
        with torch.no_grad():
            return (digamma(self.alpha), digamma(self.beta),
                    digamma(self.alpha + self.beta))

    def log_prob(self, value: torch.Tensor) -> torch.Tensor:
        """Log-density summed over the action axis at ``value`` clamped to ``[eps, 1-eps]``."""
        x = value.clamp(self.eps, 1.0 - self.eps)
        if self._validate_args:
            self._validate_sample(x)
        alpha, beta = self.alpha, self.beta
        return _log_density(alpha, beta, x, _LogBeta.apply(alpha, beta, self._log_beta,
                                                             self))

    def entropy(self) -> torch.Tensor:
        """Differential entropy, summed over the action axis."""
        return _BetaEntropy.apply(self.alpha, self.beta, self._log_beta,
                                  *self._digammas).sum(-1)

    def expand(self, batch_shape: torch.Size, _instance: IndependentBeta | None = None
               ) -> IndependentBeta:
        """The same distribution with its parameters broadcast to ``batch_shape``."""
        shape = torch.Size(batch_shape) + self.event_shape
        return type(self)(self.alpha.expand(shape), self.beta.expand(shape), eps=self.eps,
                          validate_args=False)
