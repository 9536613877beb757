"""Nutrient dynamics of eq. 5 (SPEC 2), without a simulator."""

from __future__ import annotations

import numpy as np
import pytest

from neural_homeostat.homeostasis.drive import is_viable
from neural_homeostat.homeostasis.nutrients import NutrientModel


def test_default_parameters_are_the_papers():
    model = NutrientModel()
    assert model.decay == 0.00015
    assert model.food_gain == 0.1
    assert model.init_low == pytest.approx(-1.0 / 6.0)
    assert model.init_high == pytest.approx(1.0 / 6.0)


def test_a_step_without_food_subtracts_the_decay_from_every_nutrient():
    x = NutrientModel().step(np.array([0.2, -0.3]), np.array([0, 0]))
    np.testing.assert_allclose(x, [0.2 - 0.00015, -0.3 - 0.00015])


def test_each_eaten_ball_adds_the_gain_to_its_own_nutrient_after_the_decay():
    x = NutrientModel().step(np.array([0.2, -0.3]), np.array([2, 1]))
    np.testing.assert_allclose(x, [0.2 - 0.00015 + 0.2, -0.3 - 0.00015 + 0.1])


def test_a_step_works_on_a_batch_of_agents():
    x = np.array([[0.0, 0.0], [0.5, 0.5]])
    eaten = np.array([[1, 0], [0, 1]])
    np.testing.assert_allclose(NutrientModel().step(x, eaten),
                               [[0.09985, -0.00015], [0.49985, 0.59985]])


def test_initial_levels_are_uniform_inside_the_configured_range():
    x = NutrientModel().initial(np.random.RandomState(0), (20000, 2))
    assert x.shape == (20000, 2)
    assert x.min() >= -1.0 / 6.0 and x.max() <= 1.0 / 6.0
    # Uniform on [-1/6, 1/6]: mean 0, variance (1/3)^2 / 12.
    assert abs(x.mean()) < 0.005
    assert x.var() == pytest.approx((1.0 / 3.0) ** 2 / 12.0, rel=0.03)


def test_initial_levels_come_only_from_the_given_random_state():
    a = NutrientModel().initial(np.random.RandomState(7), (2,))
    np.random.seed(123)  # the global state must not matter
    b = NutrientModel().initial(np.random.RandomState(7), (2,))
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("x0, expected", [
    ((0.0, 0.0), 6667),       # 1 / 0.00015 = 6666.67: step 6667 is past -1
    ((-0.9701, 0.5), 200),    # 0.0299 / 0.00015 = 199.3: the lower one decides
    ((0.3, -0.99965), 3),     # 0.00035 / 0.00015 = 2.3
    ((-1.5, 0.0), 1),         # already outside: the first step ends the episode
])
def test_steps_to_starve_is_the_first_step_past_minus_one(x0, expected):
    assert NutrientModel().steps_to_starve(np.array(x0)) == expected


def test_steps_to_starve_matches_iterating_the_update_for_many_start_states():
    model = NutrientModel()
    rs = np.random.RandomState(0)
    x0 = rs.uniform(-1.0, 1.0, size=(300, 2))
    x = x0.copy()
    died_at = np.zeros(len(x0), dtype=np.int64)
    step = 0
    while np.any(died_at == 0):
        step += 1
        x = model.step(x, np.zeros_like(x))
        died_at[(died_at == 0) & ~is_viable(x)] = step
    predicted = [model.steps_to_starve(row) for row in x0]
    np.testing.assert_array_equal(predicted, died_at)


def test_steps_to_starve_refuses_zero_decay():
    with pytest.raises(ValueError, match="never starves"):
        NutrientModel(decay=0.0).steps_to_starve(np.array([0.0, 0.0]))


@pytest.mark.parametrize("kwargs, message", [
    (dict(decay=-0.1), "decay must be >= 0"),
    (dict(init_low=0.5, init_high=0.1), "must not exceed init_high"),
])
def test_impossible_parameters_are_refused_with_a_message(kwargs, message):
    with pytest.raises(ValueError, match=message):
        NutrientModel(**kwargs)
