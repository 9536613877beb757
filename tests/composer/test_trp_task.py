"""The two-resource task (SPEC 2, 4) in a real environment with hand-placed food."""

from __future__ import annotations

import numpy as np
import pytest

import neural_homeostat
from neural_homeostat.composer.tasks.base import (TERMINATION_PHYSICS,
                                                  TERMINATION_VIABILITY)
from neural_homeostat.homeostasis.rewards import RewardConfig

N_BLUE, N_RED = 6, 4
BLUE, RED = 0, N_BLUE  # the first slot of each colour
DECAY, GAIN = 0.00015, 0.1
FAR = 100.0  # where balls a test does not want are parked: beyond sensing and eating


def quiet(**overrides):
    """A TRP environment whose resets add no noise, so the walker starts at the origin."""
    overrides.setdefault("seed", 0)
    return neural_homeostat.load("trp", reset_qpos_noise=0.0, reset_qvel_noise=0.0,
                                 **overrides)


@pytest.fixture(scope="module")
def quiet_env():
    return quiet()


@pytest.fixture
def env(quiet_env):
    quiet_env.reset()
    return quiet_env


def pose_walker(env, xy=(0.0, 0.0), yaw_deg=0.0) -> None:
    """Puts the torso at ``xy`` facing ``yaw_deg`` (left of +x), upright, at rest."""
    half = np.deg2rad(yaw_deg) / 2
    physics = env.physics
    physics.bind(env.task.walker.root_joint).qpos = [
        xy[0], xy[1], 0.75, np.cos(half), 0.0, 0.0, np.sin(half)]
    physics.data.qvel[:] = 0.0
    physics.forward()


def place_food(env, **slots) -> np.ndarray:
    """Parks every ball far away except ``slot_i=(x, y)``; returns the positions."""
    xy = np.full((N_BLUE + N_RED, 2), FAR)
    xy[:, 1] = np.arange(N_BLUE + N_RED)  # distinct parking spots
    for key, value in slots.items():
        xy[int(key.split("_")[1])] = value
    env.task.set_food_positions(env.physics, xy)
    return xy


def under_torso(env) -> np.ndarray:
    return env.task.torso_xy(env.physics)


def exteroception(env) -> np.ndarray:
    return env.task.task_observables["exteroception"](env.physics)


def polar(angle_deg, distance, origin=(0.0, 0.0)):
    a = np.deg2rad(angle_deg)
    return np.asarray(origin) + distance * np.array([np.cos(a), np.sin(a)])


def on_lattice(xy) -> bool:
    xy = np.asarray(xy)
    return bool(np.all(np.abs(xy) <= 6.0) and np.all(np.mod(xy, 2.0) == 0.0))


# --------------------------------------------------------------- observation layout
def test_the_observation_has_the_specs_keys_and_sizes(env):
    spec = env.observation_spec()
    assert {k: v.shape for k, v in spec.items()} == {
        "walker/proprioception": (27,), "exteroception": (40,),
        "interoception": (2,), "observation": (69,)}


def test_proprioception_is_qpos_without_xy_then_qvel(env):
    rs = np.random.RandomState(0)
    for _ in range(20):
        ts = env.step(rs.uniform(-1, 1, size=8))
    data = env.physics.data
    np.testing.assert_allclose(ts.observation["walker/proprioception"],
                               np.concatenate([data.qpos[2:], data.qvel]))
    assert np.abs(data.qvel).max() > 0.01  # a moving walker, so the order matters


def test_the_flat_observation_is_proprio_then_extero_then_interoception(env):
    rs = np.random.RandomState(1)
    for _ in range(20):
        obs = env.step(rs.uniform(-1, 1, size=8)).observation
        np.testing.assert_array_equal(obs["observation"], np.concatenate(
            [obs["walker/proprioception"], obs["exteroception"],
             obs["interoception"]]).astype(np.float32))
    assert np.count_nonzero(obs["exteroception"]) > 0


def test_interoception_reports_the_nutrients_blue_then_red(env):
    env.task.set_interoception([0.3, -0.4])
    place_food(env)
    obs = env.step(np.zeros(8)).observation
    np.testing.assert_allclose(obs["interoception"], [0.3 - DECAY, -0.4 - DECAY])


def test_the_first_observation_shows_the_initial_nutrients(quiet_env):
    ts = quiet_env.reset()
    x = ts.observation["interoception"]
    np.testing.assert_array_equal(x, quiet_env.task.interoception)
    assert np.all(np.abs(x) <= 1.0 / 6.0) and np.any(x != 0.0)


# --------------------------------------------------------------------- range sensor
@pytest.mark.parametrize("angle_deg, expected_bin", [
    (5.0, 10),     # just left of straight ahead
    (-5.0, 9),     # just right of straight ahead
    (180.0, 0),    # straight behind
    (-170.0, 0),
    (90.0, 15),    # 90 deg left
    (-90.0, 5),    # 90 deg right
])
@pytest.mark.parametrize("slot", [BLUE, RED], ids=["blue", "red"])
def test_a_hand_placed_ball_lights_the_bin_of_its_direction(env, slot, angle_deg,
                                                            expected_bin):
    pose_walker(env)
    place_food(env, **{f"slot_{slot}": polar(angle_deg, 3.0)})
    reading = exteroception(env)
    offset = 20 if slot == RED else 0
    assert np.flatnonzero(reading).tolist() == [offset + expected_bin]
    assert reading[offset + expected_bin] == pytest.approx(1.0 - 3.0 / 16.0, abs=1e-6)


def test_a_ball_beyond_sixteen_metres_reads_zero(env):
    pose_walker(env, xy=(-6.0, 0.0))
    place_food(env, slot_0=(10.5, 0.0), slot_1=(9.0, 3.0))  # 16.5 m and 15.3 m
    reading = exteroception(env)
    assert np.flatnonzero(reading).tolist() == [10]
    assert reading[10] == pytest.approx(1.0 - np.hypot(15.0, 3.0) / 16.0, abs=1e-6)


@pytest.mark.parametrize("near_slot", [0, 1])
def test_the_nearest_of_two_balls_in_one_bin_wins(env, near_slot):
    pose_walker(env)
    far_slot = 1 - near_slot
    place_food(env, **{f"slot_{near_slot}": polar(4.0, 2.5),
                       f"slot_{far_slot}": polar(14.0, 6.0)})
    reading = exteroception(env)
    assert np.flatnonzero(reading).tolist() == [10]
    assert reading[10] == pytest.approx(1.0 - 2.5 / 16.0, abs=1e-6)


def test_after_turning_left_a_ball_ahead_is_on_the_right(env):
    place_food(env, slot_0=(4.0, 0.0))
    pose_walker(env, yaw_deg=0.0)
    assert np.flatnonzero(exteroception(env)).tolist() == [10]
    pose_walker(env, yaw_deg=90.0)
    assert np.flatnonzero(exteroception(env)).tolist() == [5]


def test_the_sensor_follows_the_walkers_position(env):
    place_food(env, slot_0=(0.0, 0.0))
    pose_walker(env, xy=(3.0, 0.0), yaw_deg=0.0)  # the ball is behind, 3 m
    reading = exteroception(env)
    assert np.flatnonzero(reading).tolist() == [0]
    assert reading[0] == pytest.approx(1.0 - 3.0 / 16.0, abs=1e-6)


def test_a_stepped_observation_carries_the_same_reading(env):
    pose_walker(env, yaw_deg=-90.0)
    place_food(env, slot_6=polar(-90.0 + 45.0, 5.0))  # red, 45 deg left
    obs = env.step(np.zeros(8)).observation
    assert np.flatnonzero(obs["exteroception"]).tolist() == [20 + 12]
    assert obs["exteroception"][32] == pytest.approx(1.0 - 5.0 / 16.0, abs=1e-3)


def test_walls_are_invisible_to_the_sensor(env):
    pose_walker(env, xy=(6.0, 0.0))  # a wall a metre ahead
    place_food(env)
    np.testing.assert_array_equal(exteroception(env), 0.0)


# -------------------------------------------------------------- nutrient dynamics
@pytest.mark.parametrize("low", ["blue", "red"])
def test_without_food_the_episode_ends_when_eq5_says_the_walker_starves(env, low):
    x0 = np.array([-0.99, 0.2]) if low == "blue" else np.array([0.1, -0.995])
    env.task.set_interoception(x0)
    place_food(env)
    expected = env.task.nutrients.steps_to_starve(x0)
    assert 30 < expected < 100
    steps = 0
    while True:
        ts = env.step(np.zeros(8))
        steps += 1
        if ts.last() or steps > expected + 5:
            break
    assert steps == expected
    assert ts.discount == 0.0
    assert env.task.termination_cause == TERMINATION_VIABILITY
    assert env.task.eaten_total.sum() == 0


def test_from_the_drawn_start_state_the_walker_starves_on_the_predicted_step():
    # A faster decay keeps the episode short; the food stays out of reach because a
    # walker given zero actions does not leave the origin.
    env = quiet(seed=4, nutrient_decay=0.005)
    env.reset()
    x0 = env.task.interoception.copy()
    expected = env.task.nutrients.steps_to_starve(x0)
    steps = 0
    while not env.step(np.zeros(8)).last():
        steps += 1
    assert steps + 1 == expected
    assert env.task.termination_cause == TERMINATION_VIABILITY
    assert env.task.eaten_total.sum() == 0


@pytest.mark.parametrize("slot, kind", [(BLUE, 0), (RED, 1)], ids=["blue", "red"])
def test_eating_a_ball_adds_01_to_its_own_nutrient(env, slot, kind):
    env.task.set_interoception([0.2, -0.3])
    place_food(env, **{f"slot_{slot}": under_torso(env)})
    ts = env.step(np.zeros(8))
    expected = np.array([0.2, -0.3]) - DECAY
    expected[kind] += GAIN
    np.testing.assert_allclose(env.task.interoception, expected, atol=1e-12)
    np.testing.assert_allclose(ts.observation["interoception"], expected, atol=1e-7)
    assert env.task.last_eaten.tolist() == [1 - kind, kind]
    assert ts.mid()


def test_two_balls_eaten_in_one_step_both_count(env):
    env.task.set_interoception([0.0, 0.0])
    xy = under_torso(env)
    place_food(env, slot_0=xy, slot_1=xy + 0.3, slot_6=xy - 0.3)
    env.step(np.zeros(8))
    np.testing.assert_allclose(env.task.interoception, [0.2 - DECAY, 0.1 - DECAY])
    assert env.task.last_eaten.tolist() == [2, 1]


def test_a_ball_just_outside_one_metre_is_not_eaten(env):
    env.task.set_interoception([0.0, 0.0])
    place_food(env, slot_0=under_torso(env) + np.array([1.05, 0.0]))
    env.step(np.zeros(8))
    np.testing.assert_allclose(env.task.interoception, [-DECAY, -DECAY])
    assert env.task.last_eaten.tolist() == [0, 0]


@pytest.mark.parametrize("slot, kind", [(BLUE, 0), (RED, 1)], ids=["blue", "red"])
def test_over_eating_past_plus_one_kills(env, slot, kind):
    x = np.zeros(2)
    x[kind] = 0.95
    env.task.set_interoception(x)
    place_food(env, **{f"slot_{slot}": under_torso(env)})
    ts = env.step(np.zeros(8))
    assert ts.last()
    assert ts.discount == 0.0
    assert env.task.interoception[kind] == pytest.approx(0.95 - DECAY + GAIN)
    assert env.task.termination_cause == TERMINATION_VIABILITY


def test_the_step_after_a_death_starts_a_new_episode(env):
    env.task.set_interoception([0.95, 0.0])
    place_food(env, slot_0=under_torso(env))
    assert env.step(np.zeros(8)).last()
    ts = env.step(np.zeros(8))
    assert ts.first()
    assert env.task.termination_cause is None
    assert np.all(np.abs(env.task.interoception) <= 1.0 / 6.0)


def test_an_eaten_ball_respawns_on_a_free_lattice_point_two_metres_away(env):
    env.task.set_interoception([0.0, 0.0])
    start = env.task.food_xy  # the reset's lattice placement
    start[RED] = under_torso(env)
    env.task.set_food_positions(env.physics, start)
    env.step(np.zeros(8))
    after = env.task.food_xy
    walker = under_torso(env)
    assert on_lattice(after[RED])
    assert np.linalg.norm(after[RED] - walker) >= 2.0
    others = np.delete(after, RED, axis=0)
    assert not np.any(np.all(others == after[RED], axis=1))
    np.testing.assert_array_equal(others, np.delete(start, RED, axis=0))
    ball = env.task.food[RED]
    np.testing.assert_allclose(env.physics.bind(ball.frame).pos[:2], after[RED])


def test_counts_stay_six_blue_and_four_red_after_many_meals(env):
    env.task.set_interoception([-0.5, -0.5])
    rs = np.random.RandomState(0)
    meals = np.zeros(2, dtype=np.int64)
    for _ in range(40):
        slot = rs.randint(N_BLUE + N_RED)
        food = env.task.food_xy
        food[slot] = under_torso(env)
        env.task.set_food_positions(env.physics, food)
        env.task.set_interoception([-0.5, -0.5])  # never die of over-eating
        ts = env.step(np.zeros(8))
        assert ts.mid()
        meals[env.task.food_kind[slot]] += 1
        food = env.task.food_xy
        assert len(np.unique(food, axis=0)) == N_BLUE + N_RED
        assert all(on_lattice(p) for p in food)
    assert np.bincount(env.task.food_kind).tolist() == [N_BLUE, N_RED]
    np.testing.assert_array_equal(env.task.eaten_total, meals)
    physics_xy = np.array([env.physics.bind(b.frame).pos[:2] for b in env.task.food])
    np.testing.assert_allclose(physics_xy, env.task.food_xy)


def test_reset_places_food_on_distinct_lattice_points_two_metres_from_the_walker():
    env = neural_homeostat.load("trp", seed=5)
    for _ in range(20):
        env.reset()
        food = env.task.food_xy
        walker = under_torso(env)
        assert len(np.unique(food, axis=0)) == N_BLUE + N_RED
        assert all(on_lattice(p) for p in food)
        assert np.all(np.linalg.norm(food - walker, axis=1) >= 2.0)


# -------------------------------------------------------------------------- reward
def hand_roll_pitch(quat):
    w, x, y, z = np.asarray(quat) / np.linalg.norm(quat)
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(2 * (w * y - z * x))
    return roll, pitch


def hand_homeo(name, x_prev, x_next, eaten, died):
    d_prev, d_next = np.sum(x_prev ** 2), np.sum(x_next ** 2)
    return {"shaped": 100.0 * (d_prev - d_next), "homeo": -0.1 * d_prev,
            "biased": -d_prev + 0.1, "cartpole": -100.0 if died else 0.0,
            "food": float(np.sum(eaten))}[name]


@pytest.fixture(scope="module")
def env_by_reward():
    """One quiet environment per reward name, built on first use."""
    cache = {}

    def get(name: str):
        if name not in cache:
            cache[name] = quiet(reward=name)
        cache[name].reset()
        return cache[name]

    return get


@pytest.mark.parametrize("died", [False, True], ids=["meal", "fatal_meal"])
@pytest.mark.parametrize("name", ["shaped", "homeo", "biased", "cartpole", "food"])
def test_the_step_reward_is_the_named_reward_of_the_transition(env_by_reward, name,
                                                               died):
    env = env_by_reward(name)
    x_prev = np.array([0.95 if died else 0.3, -0.2])
    env.task.set_interoception(x_prev)
    place_food(env, slot_0=under_torso(env))
    action = np.array([0.5, -1.0, 0.0, 0.2, 0.0, 0.0, -0.3, 0.0])
    ts = env.step(action)
    assert ts.last() is died
    x_next = x_prev + np.array([GAIN - DECAY, -DECAY])
    roll, pitch = hand_roll_pitch(env.physics.named.data.xquat["walker/torso"])
    cost = -0.005 * (roll ** 2 + pitch ** 2) - 0.001 * np.sum(action ** 2)
    expected = hand_homeo(name, x_prev, x_next, [1, 0], died) + cost
    assert ts.reward == pytest.approx(expected, abs=1e-9)
    assert env.task.reward_config.death_is_terminal is (name in ("cartpole", "food"))


def test_a_reward_config_object_is_used_as_given():
    env = quiet(reward=RewardConfig.named("food", beta1=5.0, beta2=0.0, beta3=0.0))
    env.reset()
    place_food(env, slot_0=under_torso(env), slot_6=under_torso(env))
    assert env.step(np.zeros(8)).reward == pytest.approx(10.0)


# -------------------------------------------------------------------- determinism
def rollout(seed: int, n_steps: int):
    env = neural_homeostat.load("trp", seed=seed)
    rs = np.random.RandomState(123)
    ts = env.reset()
    obs, rewards, food = [ts.observation["observation"]], [], [env.task.food_xy]
    for _ in range(n_steps):
        ts = env.step(rs.uniform(-1, 1, size=8))
        obs.append(ts.observation["observation"])
        rewards.append(ts.reward)
        food.append(env.task.food_xy)
    return np.array(obs), np.array(rewards), np.array(food)


def test_the_same_seed_and_actions_give_the_same_trajectory():
    np.random.seed(0)
    first = rollout(seed=11, n_steps=200)
    np.random.seed(1)  # the global random state must play no part
    second = rollout(seed=11, n_steps=200)
    for a, b in zip(first, second):
        np.testing.assert_array_equal(a, b)
    assert np.abs(first[0][-1, 2:27] - first[0][0, 2:27]).max() > 0.1  # it moved


def test_different_seeds_give_different_food():
    placements = set()
    for seed in range(3):
        env = neural_homeostat.load("trp", seed=seed)
        env.reset()
        placements.add(env.task.food_xy.tobytes())
    assert len(placements) == 3


def test_successive_episodes_draw_fresh_food(env):
    first = env.task.food_xy
    env.reset()
    assert not np.array_equal(first, env.task.food_xy)


# ------------------------------------------------------------- diverged physics
def blow_up(physics, how: str) -> None:
    if how == "qvel_huge":
        physics.data.qvel[:] = 1e12
    elif how == "qvel_nan":
        physics.data.qvel[:] = np.nan
    elif how == "qpos_nan":
        physics.data.qpos[:] = np.nan
    elif how == "force_huge":  # a finite state that diverges inside the step
        physics.data.xfrc_applied[:] = 1e30


@pytest.mark.parametrize("how", ["qvel_huge", "qvel_nan", "qpos_nan", "force_huge"])
def test_diverged_physics_ends_the_episode_cleanly_and_says_why(env, how):
    blow_up(env.physics, how)
    ts = env.step(np.zeros(8))
    assert ts.last()
    assert ts.discount == 0.0
    assert ts.reward == 0.0
    assert env.task.termination_cause == TERMINATION_PHYSICS == "physics"
    assert np.all(np.isfinite(ts.observation["observation"]))


@pytest.mark.parametrize("how", ["qvel_nan", "force_huge"])
def test_the_step_after_diverged_physics_resets_normally(env, how):
    blow_up(env.physics, how)
    env.step(np.zeros(8))
    ts = env.step(np.zeros(8))
    assert ts.first()
    assert env.task.termination_cause is None
    np.testing.assert_array_equal(env.physics.data.xfrc_applied, 0.0)
    ts = env.step(np.zeros(8))
    assert ts.mid()
    assert ts.discount == 1.0
    assert np.all(np.isfinite(env.physics.data.qpos))
