"""Tests of the independent Beta distribution (SPEC 5) against ``torch.distributions.Beta``."""

from __future__ import annotations

import math

import pytest
import torch
from torch import distributions as D

from neural_homeostat.agents.beta import LOG_PROB_EPS, IndependentBeta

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
