"""The quadratic drive D(x) = ||x - x*||^2 and the viability check (SPEC 4, 2)."""

from __future__ import annotations

import numpy as np
import pytest

from neural_homeostat.homeostasis.drive import drive, is_viable


def test_drive_is_the_squared_distance_to_the_setpoint():
    assert drive(np.array([0.3, -0.4])) == pytest.approx(0.25)
    assert drive(np.array([0.3, -0.4]), setpoint=np.array([0.3, 0.1])) == pytest.approx(
        0.25)


def test_drive_is_zero_at_the_setpoint():
    assert drive(np.array([0.2, -0.7]), setpoint=np.array([0.2, -0.7])) == 0.0


def test_drive_reduces_only_the_last_axis_of_a_batch():
    x = np.array([[[1.0, 0.0], [0.0, 2.0], [1.0, 1.0]]])
    np.testing.assert_allclose(drive(x), [[1.0, 4.0, 2.0]])


def test_drive_of_a_single_variable_is_its_square():
    assert drive(np.array([-0.5])) == pytest.approx(0.25)


@pytest.mark.parametrize("x, alive", [
    ((0.0, 0.0), True),
    ((1.0, -1.0), True),          # the boundary itself is alive
    ((1.0 + 1e-9, 0.0), False),   # over-eating
    ((0.0, -1.0 - 1e-9), False),  # starving
    ((-3.0, 3.0), False),
])
def test_viability_is_every_variable_inside_the_closed_unit_range(x, alive):
    assert bool(is_viable(np.array(x))) is alive


def test_viability_is_checked_per_row_of_a_batch():
    x = np.array([[0.5, 0.5], [0.5, 1.5], [-1.2, 0.0]])
    np.testing.assert_array_equal(is_viable(x), [True, False, False])


def test_viability_honours_a_custom_bound():
    assert bool(is_viable(np.array([1.5, 0.0]), bound=2.0))
    assert not bool(is_viable(np.array([0.6, 0.0]), bound=0.5))
