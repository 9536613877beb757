"""Tests of the independent Beta distribution (SPEC 5) against ``torch.distributions.Beta``."""

from __future__ import annotations

import math

import pytest
import torch
from torch import distributions as D

from neural_homeostat.agents.beta import (LOG_PROB_EPS, IndependentBeta, digamma,
                                         sample_with_log_prob)

D_ACT = 8


@pytest.fixture
def params() -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(0)
    alpha = 1.0 + 3.0 * torch.rand(5, D_ACT, generator=g)
    beta = 1.0 + 3.0 * torch.rand(5, D_ACT, generator=g)
    return alpha, beta


def test_log_prob_is_the_sum_of_per_dimension_beta_log_densities(params):
    alpha, beta = params
    x = torch.rand(5, D_ACT, generator=torch.Generator().manual_seed(1)).clamp(0.01, 0.99)
    by_hand = D.Beta(alpha, beta).log_prob(x).sum(-1)
    assert torch.allclose(IndependentBeta(alpha, beta).log_prob(x), by_hand, atol=1e-6)


def test_log_prob_matches_the_closed_form_density(params):
    alpha, beta = params
    x = torch.full((5, D_ACT), 0.3)
    log_b = torch.lgamma(alpha) + torch.lgamma(beta) - torch.lgamma(alpha + beta)
    by_hand = ((alpha - 1) * math.log(0.3) + (beta - 1) * math.log(0.7) - log_b).sum(-1)
    assert torch.allclose(IndependentBeta(alpha, beta).log_prob(x), by_hand, atol=1e-5)


def test_entropy_is_the_sum_of_per_dimension_beta_entropies(params):
    alpha, beta = params
    by_hand = D.Beta(alpha, beta).entropy().sum(-1)
    assert torch.allclose(IndependentBeta(alpha, beta).entropy(), by_hand, atol=1e-6)


def test_shapes_are_one_value_per_batch_element_over_d_action_dimensions(params):
    dist = IndependentBeta(*params)
    assert dist.batch_shape == (5,)
    assert dist.event_shape == (D_ACT,)
    assert dist.sample().shape == (5, D_ACT)
    assert dist.log_prob(dist.sample()).shape == (5,)


@pytest.mark.parametrize("edge", [0.0, 1.0])
def test_log_prob_at_exactly_zero_or_one_is_finite_and_uses_the_clamp(params, edge):
    alpha, beta = params
    x = torch.full((5, D_ACT), edge)
    lp = IndependentBeta(alpha, beta).log_prob(x)
    clamped = min(max(edge, LOG_PROB_EPS), 1.0 - LOG_PROB_EPS)
    by_hand = D.Beta(alpha, beta).log_prob(torch.full((5, D_ACT), clamped)).sum(-1)
    assert torch.isfinite(lp).all()
    assert torch.allclose(lp, by_hand, atol=1e-4)


def test_samples_lie_in_the_unit_interval(params):
    torch.manual_seed(2)
    x = IndependentBeta(*params).sample((1000,))
    assert ((x >= 0.0) & (x <= 1.0)).all()
    assert IndependentBeta(*params).support.check(x).all()


def test_deterministic_sample_is_the_mean_and_mode_is_the_beta_mode(params):
    alpha, beta = params
    dist = IndependentBeta(alpha, beta)
    assert torch.allclose(dist.deterministic_sample, alpha / (alpha + beta))
    assert torch.allclose(dist.mode, (alpha - 1) / (alpha + beta - 2), atol=1e-6)


def test_alpha_is_the_exponent_of_x_so_a_large_alpha_pushes_the_mean_towards_one():
    dist = IndependentBeta(torch.full((D_ACT,), 9.0), torch.full((D_ACT,), 1.0))
    assert torch.allclose(dist.mean, torch.full((D_ACT,), 0.9))
    assert torch.equal(dist.alpha, torch.full((D_ACT,), 9.0))
    assert torch.equal(dist.beta, torch.full((D_ACT,), 1.0))


def test_expand_broadcasts_the_parameters(params):
    dist = IndependentBeta(params[0][0], params[1][0]).expand((3,))
    assert dist.batch_shape == (3,)
    assert dist.event_shape == (D_ACT,)
    assert dist.eps == LOG_PROB_EPS


# --------------------------------------------------- the written-out log_prob and entropy
def concentration_grid(low: float, high: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Every pair of 25 log-spaced values in [low, high], as (n, 1) float32 columns."""
    g = torch.logspace(math.log10(low), math.log10(high), 25)
    alpha, beta = torch.meshgrid(g, g, indexing="ij")
    return alpha.reshape(-1, 1), beta.reshape(-1, 1)


def with_grad(*tensors: torch.Tensor, dtype=torch.float32) -> list[torch.Tensor]:
    return [t.detach().to(dtype).requires_grad_() for t in tensors]


def test_digamma_matches_torch_from_one_to_1e4_and_falls_back_below_one():
    x = torch.cat([torch.linspace(1, 10, 5001), torch.logspace(0, 4, 5001)])
    exact = torch.digamma(x.double())
    # Torch's own float32 error here is about 6e-7 of max(1, |psi|).
    scale = exact.abs().clamp_min(1.0)
    assert ((digamma(x).double() - exact).abs() / scale).max() < 1e-6
    below = torch.tensor([0.3, 1.0, 5.0])
    assert torch.equal(digamma(below), torch.digamma(below))
    assert torch.equal(digamma(x.double()), torch.digamma(x.double()))


@pytest.mark.parametrize("low, high", [(1.0, 1e4), (0.05, 1.0), (0.05, 1e4)])
def test_entropy_and_its_gradient_match_torch_in_float64(low, high):
    alpha, beta = concentration_grid(low, high)
    a, b = with_grad(alpha, beta)
    a64, b64 = with_grad(alpha, beta, dtype=torch.float64)
    entropy = IndependentBeta(a, b).entropy()
    exact = D.Independent(D.Beta(a64, b64), 1).entropy()
    grads = torch.autograd.grad(entropy.sum(), (a, b))
    exact_grads = torch.autograd.grad(exact.sum(), (a64, b64))
    # In float32 the entropy is a difference of terms as large as lgamma(a + b) and
    # (a - 1) psi(a), its gradient one of terms such as (a - 1) psi'(a): the errors are
    # measured against those (torch's own float32 entropy has errors of that size too).
    with torch.no_grad():
        total = a64 + b64
        terms = [torch.lgamma(c) for c in (a64, b64, total)]
        terms += [(c - 1) * torch.digamma(c) for c in (a64, b64)]
        terms += [(total - 2) * torch.digamma(total)]
        scale = 1 + sum(t.abs() for t in terms).sum(-1)
        common = ((total - 2) * torch.polygamma(1, total)).abs()
        assert ((entropy - exact).abs() / scale).max() < 1e-6
        for grad, exact_grad, c in zip(grads, exact_grads, (a64, b64)):
            grad_scale = 1 + common + ((c - 1) * torch.polygamma(1, c)).abs()
            assert ((grad - exact_grad).abs() / grad_scale).max() < 1e-6


def test_log_prob_gradient_matches_torch_in_float64():
    alpha, beta = concentration_grid(0.05, 1e3)
    x = torch.rand(alpha.shape, generator=torch.Generator().manual_seed(2))
    a, b = with_grad(alpha, beta)
    a64, b64 = with_grad(alpha, beta, dtype=torch.float64)
    grads = torch.autograd.grad(IndependentBeta(a, b).log_prob(x).sum(), (a, b))
    exact = D.Independent(D.Beta(a64, b64), 1).log_prob(
        x.double().clamp(LOG_PROB_EPS, 1 - LOG_PROB_EPS))
    exact_grads = torch.autograd.grad(exact.sum(), (a64, b64))
    with torch.no_grad():
        psi_total = torch.digamma(a64 + b64).abs()
        for grad, exact_grad, c, log_x in zip(grads, exact_grads, (a64, b64),
                                              (torch.log(x), torch.log1p(-x))):
            scale = 1 + torch.digamma(c).abs() + psi_total + log_x.abs()
            assert ((grad - exact_grad).abs() / scale).max() < 1e-6


@pytest.mark.parametrize("shape", [(10, 8), (10, 9), (3, 1), (257, 8)])
def test_sample_with_log_prob_repeats_the_distributions_sample_and_log_prob_bit_for_bit(
        shape):
    g = torch.Generator().manual_seed(2)
    alpha = 1.0 + 20.0 * torch.rand(shape, generator=g) ** 3
    beta = 1.0 + 20.0 * torch.rand(shape, generator=g) ** 3
    torch.manual_seed(3)
    dist = IndependentBeta(alpha, beta, eps=1e-4)
    sample = dist.sample()
    log_prob = dist.log_prob(sample)
    torch.manual_seed(3)
    fused_sample, fused_log_prob = sample_with_log_prob(alpha, beta, eps=1e-4)
    assert torch.equal(fused_sample, sample)
    assert torch.equal(fused_log_prob, log_prob)


def test_sample_with_log_prob_falls_back_to_the_distribution_without_the_private_op(
        monkeypatch):
    alpha, beta = torch.full((4, 8), 2.0), torch.full((4, 8), 5.0)
    torch.manual_seed(3)
    fused = sample_with_log_prob(alpha, beta)
    from neural_homeostat.agents import beta as beta_module
    monkeypatch.setattr(beta_module, "_SAMPLE_DIRICHLET", None)
    torch.manual_seed(3)
    fallback = sample_with_log_prob(alpha, beta)
    assert torch.equal(fused[0], fallback[0]) and torch.equal(fused[1], fallback[1])
