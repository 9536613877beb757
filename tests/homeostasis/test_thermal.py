"""Tests of the thermal heat model (SPEC 3).

The expected values are written out from the SPEC's constants here, independently of
the module, so that a wrong coefficient or a wrong sign in the module shows up.
"""

from __future__ import annotations

import numpy as np
import pytest

from neural_homeostat.homeostasis.thermal import (TERMS, HeatModel, celsius_to_kelvin,
                                                  kelvin_to_celsius)

# SPEC 3, written out by hand.
M = 0.19
AREA = 0.0314 * np.pi * M ** (2.0 / 3.0)
SIGMA = 5.67e-8
T_AIR = 25.0 + 273.15
T_GROUND = 30.0 + 273.15
T_38 = 38.0 + 273.15
DT = 0.05
# "Rest" is the zero action: all motors 0 and u_ev = 0.
REST_U_EV = 0.0
RANDOM_MOTOR_SQ_SUM = 8.0 / 3.0  # E[sum u_i^2] for u ~ U(-1, 1)^8.


def hand_terms(tau: float, motor_sq_sum: float, u_ev: float, q_sun: float) -> dict:
    return {
        "solar": 0.936 * 0.4 * AREA * q_sun,
        "convection": 10.45 * 0.9 * AREA * (T_AIR - tau),
        "longwave": 0.95 * 0.3 * AREA * SIGMA * (T_GROUND ** 4 - tau ** 4)
                    + 0.95 * 0.6 * AREA * SIGMA * (T_AIR ** 4 - tau ** 4),
        "conduction": 0.1 * AREA * 0.502 * (T_GROUND - tau) / (0.015 / 2),
        "motor": 5.0 * motor_sq_sum,
        "evaporation": 0.5 * (0.3 - 0.272 * M) * (u_ev + 1.0) + 0.272 * M,
    }


def hand_flow(tau, motor_sq_sum, u_ev, q_sun):
    t = hand_terms(tau, motor_sq_sum, u_ev, q_sun)
    return (t["solar"] + t["convection"] + t["longwave"] + t["conduction"] + t["motor"]
            - t["evaporation"])


def hand_equilibrium_celsius(motor_sq_sum: float, u_ev: float, q_sun: float) -> float:
    """dQ = a0 - b tau - c tau^4: the positive real root of the quartic, polished."""
    c = 0.95 * SIGMA * AREA * (0.3 + 0.6)
    b = 10.45 * 0.9 * AREA + 0.1 * AREA * 0.502 / (0.015 / 2)
    a0 = hand_flow(0.0, motor_sq_sum, u_ev, q_sun)
    roots = np.roots([-c, 0.0, 0.0, -b, a0])
    tau = float(max(r.real for r in roots if abs(r.imag) < 1e-9 and r.real > 0))
    for _ in range(3):
        tau -= (a0 - b * tau - c * tau ** 4) / (-b - 4 * c * tau ** 3)
    return tau - 273.15


@pytest.fixture
def model() -> HeatModel:
    return HeatModel()


def test_derived_heat_capacity_and_skin_area_match_the_spec(model):
    assert model.heat_capacity == pytest.approx(714.78, abs=1e-9)
    assert model.skin_area == pytest.approx(AREA, rel=1e-15)
    assert model.skin_area == pytest.approx(0.0326, abs=1e-4)


@pytest.mark.parametrize("name", TERMS)
def test_each_heat_term_at_38_celsius_matches_a_hand_computation(model, name):
    motors = np.array([0.5, -0.5, 0.25, -1.0, 0.0, 1.0, 0.75, -0.1])
    expected = hand_terms(T_38, float(np.sum(motors ** 2)), 0.2, 300.0)[name]
    got = model.heat_terms(T_38, motors, 0.2, 300.0)[name]
    assert float(got) == pytest.approx(expected, rel=1e-12, abs=1e-12)


def test_heat_flow_is_the_signed_sum_of_the_terms_at_38_celsius(model):
    motors = np.full(8, 0.3)
    expected = hand_flow(T_38, 8 * 0.09, -0.4, 600.0)
    got = float(model.heat_flow(T_38, motors, -0.4, 600.0))
    assert got == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("motor_sq_sum,u_ev,q_sun", [
    (0.0, REST_U_EV, 300.0), (0.0, REST_U_EV, 600.0),
    (RANDOM_MOTOR_SQ_SUM, REST_U_EV, 300.0), (RANDOM_MOTOR_SQ_SUM, REST_U_EV, 600.0),
    (0.0, -1.0, 300.0), (0.0, 1.0, 600.0)])
def test_equilibrium_matches_the_root_of_the_quartic(model, motor_sq_sum, u_ev, q_sun):
    expected = hand_equilibrium_celsius(motor_sq_sum, u_ev, q_sun)
    got = float(model.equilibrium_celsius(motor_sq_sum, u_ev, q_sun))
    assert got == pytest.approx(expected, abs=1e-6)
    assert abs(float(model.heat_flow(celsius_to_kelvin(got), np.zeros(1), u_ev, q_sun)
                     + 5.0 * motor_sq_sum)) < 1e-9


def test_at_rest_the_body_settles_well_below_38_when_cloudy(model):
    cloudy = hand_equilibrium_celsius(0.0, REST_U_EV, 300.0)
    assert float(model.equilibrium_celsius(0.0, REST_U_EV, 300.0)) == pytest.approx(
        cloudy, abs=1e-6)
    assert cloudy == pytest.approx(31.964, abs=1e-3)
    assert cloudy < 34.0  # below the viable range: a resting walker freezes


def test_at_rest_the_body_settles_near_38_when_sunny(model):
    sunny = hand_equilibrium_celsius(0.0, REST_U_EV, 600.0)
    assert float(model.equilibrium_celsius(0.0, REST_U_EV, 600.0)) == pytest.approx(
        sunny, abs=1e-6)
    assert sunny == pytest.approx(37.129, abs=1e-3)
    assert abs(sunny - 38.0) < 1.0


@pytest.mark.parametrize("q_sun", [300.0, 600.0])
def test_random_motor_activity_heats_the_body_far_above_42(model, q_sun):
    draws = np.random.RandomState(0).uniform(-1.0, 1.0, size=(20000, 8))
    assert np.mean(np.sum(draws ** 2, axis=-1)) == pytest.approx(RANDOM_MOTOR_SQ_SUM,
                                                                 abs=0.03)
    hot = hand_equilibrium_celsius(RANDOM_MOTOR_SQ_SUM, REST_U_EV, q_sun)
    assert float(model.equilibrium_celsius(RANDOM_MOTOR_SQ_SUM, REST_U_EV, q_sun)
                 ) == pytest.approx(hot, abs=1e-6)
    assert hot > 42.0 + 8.0


def test_air_and_ground_fields_override_the_constant_temperatures(model):
    tau = celsius_to_kelvin(np.array([36.0, 38.0, 40.0]))
    motors = np.zeros((3, 8))
    default = model.heat_terms(tau, motors, 0.0, 300.0)
    same = model.heat_terms(tau, motors, 0.0, 300.0, air_celsius=25.0,
                            ground_celsius=30.0)
    for name in TERMS:
        np.testing.assert_array_equal(default[name], same[name])
    air = np.array([20.0, 25.0, 30.0])
    ground = np.array([35.0, 30.0, 25.0])
    field = model.heat_terms(tau, motors, 0.0, 300.0, air_celsius=air,
                             ground_celsius=ground)
    np.testing.assert_allclose(field["convection"],
                               10.45 * 0.9 * AREA * (air + 273.15 - tau), rtol=1e-12)
    assert field["conduction"][0] > default["conduction"][0]  # warmer ground heats
    warm = model.equilibrium_celsius(np.zeros(3), 0.0, 300.0, air_celsius=air,
                                     ground_celsius=ground)
    np.testing.assert_allclose(
        model.heat_flow(celsius_to_kelvin(warm), motors, 0.0, 300.0, air_celsius=air,
                        ground_celsius=ground), 0.0, atol=1e-9)
    assert warm[1] == pytest.approx(float(model.equilibrium_celsius(0.0, 0.0, 300.0)),
                                    abs=1e-9)


def test_evaporative_action_changes_only_the_evaporation_term(model):
    tau = celsius_to_kelvin(np.array([35.0, 38.0, 41.0]))
    motors = np.random.RandomState(1).uniform(-1, 1, size=(3, 8))
    low = model.heat_terms(tau, motors, -1.0, 600.0)
    high = model.heat_terms(tau, motors, 1.0, 600.0)
    for name in TERMS:
        if name != "evaporation":
            np.testing.assert_array_equal(low[name], high[name])
    np.testing.assert_allclose(low["evaporation"], 0.272 * M, rtol=1e-14)
    np.testing.assert_allclose(high["evaporation"], 0.3, rtol=1e-14)
    flow_drop = (model.heat_flow(tau, motors, -1.0, 600.0)
                 - model.heat_flow(tau, motors, 1.0, 600.0))
    np.testing.assert_allclose(flow_drop, high["evaporation"] - low["evaporation"],
                               rtol=1e-9)


def _reference_rk4(tau, motor_sq_sum, u_ev, q_sun, dt, substeps):
    """A fine RK4 of C dtau/dt = dQ with the hand-written dQ."""
    h = dt / substeps

    def rate(t):
        return hand_flow(t, motor_sq_sum, u_ev, q_sun) / (M * 3762.0)

    for _ in range(substeps):
        k1 = rate(tau)
        k2 = rate(tau + 0.5 * h * k1)
        k3 = rate(tau + 0.5 * h * k2)
        k4 = rate(tau + h * k3)
        tau = tau + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return tau


def test_rk4_step_tracks_a_fine_step_reference_over_many_control_steps(model):
    rs = np.random.RandomState(2)
    q_sun = np.array([300.0, 600.0, 300.0, 600.0])
    tau = celsius_to_kelvin(np.array([38.0, 38.0, 34.5, 41.5]))
    reference = tau.copy()
    for _ in range(200):
        motors = rs.uniform(-1, 1, size=(4, 8)) * np.array([[0.0], [0.3], [1.0], [0.0]])
        u_ev = rs.uniform(-1, 1, size=4)
        tau = model.step(tau, motors, u_ev, q_sun, DT)
        reference = _reference_rk4(reference, np.sum(motors ** 2, axis=-1), u_ev, q_sun,
                                   DT, substeps=20)
    np.testing.assert_allclose(tau, reference, rtol=0, atol=1e-10)
    assert np.all(np.abs(tau - celsius_to_kelvin(np.array([38.0, 38.0, 34.5, 41.5])))
                  > 1e-3)  # the comparison is not between two unmoved states


def test_rk4_step_error_falls_at_fourth_order_with_the_step_size(model):
    tau0 = celsius_to_kelvin(45.0)
    dt = 200.0  # far beyond the control step, so the truncation error is visible
    exact = _reference_rk4(tau0, 0.0, 0.0, 300.0, dt, substeps=4000)
    coarse = abs(float(model.step(tau0, np.zeros(8), 0.0, 300.0, dt)) - exact)
    fine = abs(float(model.step(tau0, np.zeros(8), 0.0, 300.0, dt, substeps=2)) - exact)
    assert 14.0 < coarse / fine < 20.0  # 16 in the limit; RK2 would give 4


def test_batched_calls_equal_per_element_calls(model):
    rs = np.random.RandomState(3)
    tau = celsius_to_kelvin(rs.uniform(34, 42, size=(3, 4)))
    motors = rs.uniform(-1, 1, size=(3, 4, 8))
    u_ev = rs.uniform(-1, 1, size=(3, 4))
    q_sun = np.where(rs.uniform(size=(3, 4)) < 0.5, 300.0, 600.0)
    terms = model.heat_terms(tau, motors, u_ev, q_sun)
    flow = model.heat_flow(tau, motors, u_ev, q_sun)
    stepped = model.step(tau, motors, u_ev, q_sun, DT, substeps=3)
    equilibrium = model.equilibrium_celsius(np.sum(motors ** 2, axis=-1), u_ev, q_sun)
    for i, j in np.ndindex(3, 4):
        args = (tau[i, j], motors[i, j], u_ev[i, j], q_sun[i, j])
        one = model.heat_terms(*args)
        for name in TERMS:
            assert terms[name].shape == (3, 4)
            assert terms[name][i, j] == pytest.approx(float(one[name]), rel=1e-14,
                                                      abs=1e-14)
        assert flow[i, j] == pytest.approx(float(model.heat_flow(*args)), rel=1e-13)
        assert stepped[i, j] == pytest.approx(float(model.step(*args, DT, substeps=3)),
                                              rel=1e-15)
        assert equilibrium[i, j] == pytest.approx(
            float(model.equilibrium_celsius(np.sum(motors[i, j] ** 2), u_ev[i, j],
                                            q_sun[i, j])), abs=1e-9)


def test_normalisation_maps_34_38_42_to_minus_one_zero_plus_one(model):
    np.testing.assert_allclose(model.normalise([34.0, 38.0, 42.0]), [-1.0, 0.0, 1.0],
                               atol=1e-15)
    np.testing.assert_allclose(model.denormalise([-1.0, 0.0, 1.0]), [34.0, 38.0, 42.0],
                               atol=1e-13)
    assert model.setpoint_celsius == 38.0


def test_normalisation_round_trips(model):
    celsius = np.random.RandomState(4).uniform(20, 60, size=(5, 7))
    np.testing.assert_allclose(model.denormalise(model.normalise(celsius)), celsius,
                               rtol=1e-14)


def test_kelvin_and_celsius_helpers_are_inverse_offsets():
    assert float(celsius_to_kelvin(0.0)) == 273.15
    assert float(kelvin_to_celsius(311.15)) == pytest.approx(38.0, abs=1e-12)
    values = np.array([-10.0, 25.0, 38.0])
    np.testing.assert_allclose(kelvin_to_celsius(celsius_to_kelvin(values)), values)


def test_initial_temperature_is_uniform_in_the_start_range_from_the_given_state(model):
    np.random.seed(123)
    global_state = np.random.get_state()[1].copy()
    first = model.initial_celsius(np.random.RandomState(5), (10000,))
    again = model.initial_celsius(np.random.RandomState(5), (10000,))
    np.testing.assert_array_equal(first, again)
    np.testing.assert_array_equal(np.random.get_state()[1], global_state)
    assert first.min() >= 38.0 - 2.0 / 3.0 and first.max() <= 38.0 + 2.0 / 3.0
    assert first.min() < 37.4 and first.max() > 38.6
    assert np.mean(first) == pytest.approx(38.0, abs=0.02)


def test_drawn_sun_is_cloudy_or_sunny_at_the_spec_fluxes(model):
    sun = model.draw_sun(np.random.RandomState(6), (1000,))
    assert set(np.unique(sun)) == {300.0, 600.0}
    assert np.mean(sun == 600.0) == pytest.approx(0.5, abs=0.06)


@pytest.mark.parametrize("overrides", [
    {"mass": -0.19}, {"mass": 0.0}, {"specific_heat": 0.0}, {"specific_heat": -1.0},
    {"low_celsius": 42.0, "high_celsius": 34.0},
    {"low_celsius": 38.0, "high_celsius": 38.0},
    {"init_low_celsius": 39.0, "init_high_celsius": 37.0}, {"absorptivity": 1.5},
    {"skin_emissivity": -0.1}, {"contact_layer": 0.0}, {"convection_coefficient": -1.0},
    {"air_celsius": -300.0}, {"sunny_probability": 2.0}, {"contact_fraction": 1.2},
])
def test_bad_parameters_raise_a_one_line_value_error(overrides):
    with pytest.raises(ValueError) as error:
        HeatModel(**overrides)
    assert "\n" not in str(error.value)


@pytest.mark.parametrize("dt,substeps", [(0.0, 1), (-0.05, 1), (0.05, 0), (0.05, 1.5)])
def test_bad_step_arguments_raise_value_error(model, dt, substeps):
    with pytest.raises(ValueError):
        model.step(T_38, np.zeros(8), 0.0, 300.0, dt, substeps=substeps)
