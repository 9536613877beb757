"""Tests of the thermal task (SPEC 3): spaces, placement on the hill, heat, death."""

from __future__ import annotations

import dm_env
import numpy as np
import pytest

import neural_homeostat
from neural_homeostat.composer.tasks.config import ThermalConfig
from neural_homeostat.homeostasis.rewards import control_cost
from neural_homeostat.homeostasis.thermal import HeatModel, celsius_to_kelvin

DT = 0.05
ZERO = np.zeros(9)


def make(seed: int = 0, **overrides):
    env = neural_homeostat.load("thermal", seed=seed, **overrides)
    env.reset()
    return env


def test_observation_has_49_values_proprioception_then_food_then_interoception():
    env = make()
    obs = env.step(ZERO).observation
    flat = obs["observation"]
    assert flat.shape == (49,)
    np.testing.assert_allclose(flat[:27], obs["walker/proprioception"], rtol=1e-6)
    np.testing.assert_allclose(flat[27:47], obs["exteroception"], rtol=1e-6)
    np.testing.assert_allclose(flat[47:], env.task.interoception, rtol=1e-6)
    assert env.task.config.interoception_names == ("nutrient", "temperature")


def test_action_spec_has_nine_dimensions_in_minus_one_one_ending_with_u_ev():
    spec = make().action_spec()
    assert spec.shape == (9,)
    np.testing.assert_array_equal(spec.minimum, -np.ones(9))
    np.testing.assert_array_equal(spec.maximum, np.ones(9))
    assert spec.name.split("\t")[-1] == "u_ev"
    assert len(spec.name.split("\t")) == 9


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_walker_and_food_start_on_top_of_the_terrain(seed):
    env = make(seed, terrain_per_episode=True)
    for _ in range(3):
        env.reset()
        task, physics = env.task, env.physics
        qpos = physics.bind(task.walker.root_joint).qpos
        clearance = qpos[2] - task.arena.ground_height(qpos[:2])
        # 0.75 + U(-0.1, 0.1), plus the slope under the +-0.1 m xy noise.
        assert 0.75 - 0.1 - 0.02 < clearance < 0.75 + 0.1 + 0.02
        for ball, xy in zip(task.food, task.food_xy):
            centre = physics.bind(ball.frame).pos
            np.testing.assert_allclose(centre[:2], xy)
            assert centre[2] - ball.radius == pytest.approx(
                task.arena.ground_height(xy), abs=1e-9)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_walker_does_not_start_inside_the_terrain(seed):
    env = make(seed, terrain_per_episode=True)
    for _ in range(3):
        env.reset()
        contact = env.physics.data.contact
        assert np.all(contact.dist[:env.physics.data.ncon] > -1e-3)


def test_one_step_changes_the_temperature_as_the_heat_model_predicts():
    env = make(climate="sunny")
    task = env.task
    rng = np.random.RandomState(0)
    for _ in range(5):
        action = rng.uniform(-1, 1, 9)
        before = task.core_temperature_kelvin
        env.step(action)
        expected = HeatModel().step(before, action[:8], action[8], 600.0, DT)
        assert task.core_temperature_kelvin == pytest.approx(float(expected), abs=1e-12)
        assert task.interoception[1] == pytest.approx(
            (task.core_temperature_celsius - 38.0) / 4.0, abs=1e-12)


def test_evaporative_action_cools_the_body_relative_to_no_evaporation():
    env = make(climate="cloudy")
    task = env.task
    changes = {}
    for u_ev in (-1.0, 1.0):
        task.set_temperature_celsius(38.0)
        env.step(np.append(np.full(8, 0.5), u_ev))
        changes[u_ev] = task.core_temperature_celsius - 38.0
    # (0.3 - 0.272 * 0.19) W more evaporation over 0.05 s, into C = 714.78 J/K.
    expected = -(0.3 - 0.272 * 0.19) * DT / (0.19 * 3762.0)
    assert changes[1.0] - changes[-1.0] == pytest.approx(expected, rel=1e-3)


def test_motor_activity_heats_the_body():
    env = make(climate="cloudy")
    task = env.task
    changes = {}
    for level in (0.0, 1.0):
        task.set_temperature_celsius(38.0)
        env.step(np.append(np.full(8, level), 0.0))
        changes[level] = task.core_temperature_celsius - 38.0
    assert changes[0.0] < 0 < changes[1.0]  # rest cools (cloudy); all-out heats


@pytest.mark.parametrize("celsius", [42.01, 33.99])
def test_temperature_just_outside_34_42_ends_the_episode_on_the_next_step(celsius):
    env = make(climate="cloudy")
    task = env.task
    task.set_nutrient(0.0)
    task.set_temperature_celsius(celsius)
    ts = env.step(ZERO)
    assert ts.step_type == dm_env.StepType.LAST
    assert ts.discount == 0.0
    assert task.termination_cause == "viability"
    assert abs(task.interoception[1]) > 1.0


@pytest.mark.parametrize("celsius", [41.99, 34.01])
def test_temperature_just_inside_34_42_lets_the_episode_go_on(celsius):
    # A control for the test above: cloudy rest cools by ~0.0005 C per step and
    # all-out motors heat by ~0.0003 C, so neither crosses the bound in one step.
    env = make(climate="cloudy")
    task = env.task
    task.set_nutrient(0.0)
    task.set_temperature_celsius(celsius)
    action = ZERO if celsius > 38 else np.append(np.ones(8), -1.0)
    ts = env.step(action)
    assert ts.step_type == dm_env.StepType.MID
    assert ts.discount == 1.0


def test_start_temperature_is_uniform_in_38_plus_minus_two_thirds():
    env = make()
    starts = []
    for _ in range(30):
        env.reset()
        starts.append(env.task.core_temperature_celsius)
    assert min(starts) >= 38 - 2 / 3 and max(starts) <= 38 + 2 / 3
    assert max(starts) - min(starts) > 0.6


@pytest.mark.parametrize("climate, q_sun", [("cloudy", 300.0), ("sunny", 600.0)])
def test_climate_fixed_by_the_config_holds_in_every_episode(climate, q_sun):
    env = make(climate=climate)
    for _ in range(8):
        env.reset()
        assert env.task.climate == climate
        assert env.task.q_sun == q_sun


def test_random_climate_draws_both_sunny_and_cloudy_over_episodes():
    env = make()
    seen = []
    for _ in range(20):
        env.reset()
        seen.append(env.task.climate)
    assert 3 <= seen.count("sunny") <= 17


def test_add_heat_raises_the_temperature_by_joules_over_heat_capacity():
    env = make()
    task = env.task
    task.set_temperature_celsius(38.0)
    task.add_heat(714.78)
    assert task.core_temperature_celsius == pytest.approx(39.0, abs=1e-9)
    task.add_heat(-2 * 714.78)
    assert task.core_temperature_celsius == pytest.approx(37.0, abs=1e-9)


def test_set_interoception_sets_the_nutrient_and_the_normalised_temperature():
    task = make().task
    task.set_interoception([0.3, -0.5])
    np.testing.assert_allclose(task.interoception, [0.3, -0.5], atol=1e-12)
    assert task.core_temperature_celsius == pytest.approx(36.0)
    assert task.core_temperature_kelvin == pytest.approx(float(celsius_to_kelvin(36.0)))


def test_eating_a_ball_adds_the_gain_to_the_one_nutrient():
    env = make(climate="cloudy")
    task, physics = env.task, env.physics
    task.set_nutrient(0.0)
    food = task.food_xy
    food[0] = task.torso_xy(physics)  # put a ball under the torso
    task.set_food_positions(physics, food)
    env.step(ZERO)
    assert task.last_eaten.tolist() == [1]
    assert task.nutrient == pytest.approx(0.1 - 0.00015, abs=1e-12)
    assert np.linalg.norm(task.food_xy[0] - task.torso_xy(physics)) >= 2.0


def test_reward_control_cost_uses_the_eight_motors_only():
    env = make(reward="cartpole", climate="cloudy")
    action = np.append(np.full(8, 0.5), 1.0)
    ts = env.step(action)
    quat = env.physics.bind(env.task.walker.root_body).xquat
    expected = control_cost(quat, action[:8], 0.005, 0.001)
    assert ts.reward == pytest.approx(float(expected), abs=1e-12)


def test_load_passes_thermal_options_into_the_config():
    env = neural_homeostat.load("thermal", climate="sunny", terrain_per_episode=True,
                                air_celsius=20.0, n_food=4)
    cfg = env.task.config
    assert isinstance(cfg, ThermalConfig)
    assert (cfg.climate, cfg.terrain_per_episode, cfg.n_food) == ("sunny", True, 4)
    assert env.task.heat_model.air_celsius == 20.0
    assert len(env.task.food) == 4


@pytest.mark.parametrize("overrides, error, field", [
    ({"climate": "foggy"}, ValueError, "climate"),
    ({"climate": 3}, TypeError, "climate"),
    ({"sunny_probability": 1.5}, ValueError, "sunny_probability"),
    ({"temperature_low": 42.0}, ValueError, "temperature_low"),
    ({"terrain_resolution": 1}, ValueError, "terrain_resolution"),
    ({"terrain_relief": 0.0}, ValueError, "terrain_relief"),
    ({"terrain_size": 12.0}, ValueError, "terrain_size"),
    ({"heat_substeps": 0}, ValueError, "heat_substeps"),
    ({"sensor_bins": 0}, ValueError, "sensor_bins"),
    ({"n_blue": 3}, TypeError, "n_blue"),
])
def test_bad_thermal_options_fail_with_a_one_line_message_naming_them(overrides, error,
                                                                      field):
    with pytest.raises(error, match=field) as info:
        neural_homeostat.load("thermal", **overrides)
    assert "\n" not in str(info.value)


def test_walker_lands_and_rests_on_the_terrain_instead_of_falling_through():
    env = make(3, climate="cloudy")
    task, physics = env.task, env.physics
    for _ in range(60):  # 3 s at rest
        env.step(ZERO)
    ground = physics.bind(task.arena.ground_geoms[0]).element_id
    contact = physics.data.contact
    n = physics.data.ncon
    on_ground = (contact.geom1[:n] == ground) | (contact.geom2[:n] == ground)
    assert on_ground.sum() >= 3
    assert np.all(contact.dist[:n] > -0.02)
    torso = physics.bind(task.walker.root_body).xpos
    assert torso[2] - task.arena.ground_height(torso[:2]) > 0.25


def test_thermal_config_defaults_are_the_spec_values():
    config = neural_homeostat.make_config("thermal")
    assert config == ThermalConfig()
    assert (config.n_food, config.food_kinds) == (6, ("green",))
    assert (config.lattice_extent, config.lattice_spacing, config.wall_distance) == (
        6.0, 2.0, 7.0)
    assert (config.sensor_bins, config.sensor_range) == (20, 16.0)
    assert (config.nutrient_decay, config.nutrient_gain) == (0.00015, 0.1)
    assert (config.terrain_size, config.terrain_resolution, config.terrain_relief) == (
        20.0, 50, 0.25)
    assert (config.climate, config.sun_cloudy, config.sun_sunny) == ("random", 300.0,
                                                                     600.0)
    assert (config.air_celsius, config.ground_celsius) == (25.0, 30.0)
    assert (config.temperature_low, config.temperature_high) == (34.0, 42.0)
    assert config.temperature_init_spread == pytest.approx(2.0 / 3.0)
    assert config.terrain_per_episode is False
    assert (config.physics.timestep, config.physics.substeps) == (0.01, 5)
