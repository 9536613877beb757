"""The simulator-free foraging world: lattice, eating, respawn, range sensing (SPEC 2)."""

from __future__ import annotations

import numpy as np
import pytest

from neural_homeostat.homeostasis import foraging

LATTICE = foraging.lattice_points(6.0, 2.0)
N_BINS = 20
RANGE = 16.0


def on_lattice(xy: np.ndarray) -> np.ndarray:
    """True for every row of ``xy`` that is a point of the TRP lattice."""
    return np.all((np.abs(xy) <= 6.0 + 1e-9) & (np.abs(np.mod(xy, 2.0)) < 1e-9), axis=-1)


def sense(walker_xy, yaw, food_xy, food_kind=None, n_kinds=1):
    food_xy = np.asarray(food_xy, dtype=np.float64).reshape(-1, 2)
    if food_kind is None:
        food_kind = np.zeros(len(food_xy), dtype=np.int64)
    return foraging.range_sensor(np.asarray(walker_xy, dtype=np.float64)[None],
                                 np.array([yaw]), food_xy[None], np.asarray(food_kind),
                                 n_kinds, N_BINS, RANGE)[0]


def polar(walker_xy, angle_deg, distance):
    a = np.deg2rad(angle_deg)
    return np.asarray(walker_xy) + distance * np.array([np.cos(a), np.sin(a)])


# ------------------------------------------------------------------------ lattice
def test_the_trp_lattice_is_the_even_points_from_minus_six_to_six():
    assert LATTICE.shape == (49, 2)
    np.testing.assert_array_equal(np.unique(LATTICE[:, 0]), [-6, -4, -2, 0, 2, 4, 6])
    np.testing.assert_array_equal(np.unique(LATTICE[:, 1]), [-6, -4, -2, 0, 2, 4, 6])
    assert len(np.unique(LATTICE, axis=0)) == 49


def test_the_larger_lattice_reaches_plus_and_minus_42():
    points = foraging.lattice_points(42.0, 2.0)
    assert points.shape == (43 * 43, 2)
    assert points.min() == -42.0 and points.max() == 42.0


@pytest.mark.parametrize("extent, spacing, message", [
    (6.0, 0.0, "spacing must be > 0"),
    (-1.0, 2.0, "extent must be >= 0"),
])
def test_an_impossible_lattice_is_refused(extent, spacing, message):
    with pytest.raises(ValueError, match=message):
        foraging.lattice_points(extent, spacing)


def test_capacity_accepts_the_paper_counts():
    foraging.check_capacity(10, 49, 2.0, 2.0)


@pytest.mark.parametrize("n_food, message", [
    (46, "do not fit"),  # 46 balls + up to 4 points near the walker > 49
    (-1, "must be >= 0"),
])
def test_capacity_refuses_counts_that_cannot_always_be_placed(n_food, message):
    with pytest.raises(ValueError, match=message):
        foraging.check_capacity(n_food, 49, 2.0, 2.0)


def test_at_most_four_lattice_points_are_ever_within_two_metres_of_the_walker():
    # The bound check_capacity relies on, checked against many walker positions.
    rs = np.random.RandomState(0)
    walkers = rs.uniform(-7.0, 7.0, size=(5000, 2))
    dist = np.linalg.norm(LATTICE[None] - walkers[:, None], axis=-1)
    assert (dist < 2.0).sum(axis=1).max() == 4
    foraging.check_capacity(45, 49, 2.0, 2.0)  # 45 + 4 = 49 still fits


# ------------------------------------------------------------------------ placing
def test_initial_placement_is_distinct_lattice_points_at_least_two_metres_away():
    rs = np.random.RandomState(0)
    for _ in range(300):
        walker = rs.uniform(-6.5, 6.5, size=2)
        idx = foraging.place_all(rs, LATTICE, 10, walker, 2.0)
        assert len(set(idx.tolist())) == 10
        assert np.all(np.linalg.norm(LATTICE[idx] - walker, axis=-1) >= 2.0)


def test_sampling_a_free_point_fails_clearly_when_none_is_left():
    occupied = np.ones(len(LATTICE), dtype=bool)
    with pytest.raises(RuntimeError, match="no free lattice point"):
        foraging.sample_free_point(np.random.RandomState(0), LATTICE, occupied,
                                   np.zeros(2), 2.0)


def test_occupied_points_marks_exactly_the_points_under_balls():
    mask = foraging.occupied_points(LATTICE, np.array([[6.0, 6.0], [-2.0, 0.0]]))
    assert mask.sum() == 2
    assert {tuple(p) for p in LATTICE[mask]} == {(6.0, 6.0), (-2.0, 0.0)}
    assert not foraging.occupied_points(LATTICE, np.zeros((0, 2))).any()


# ------------------------------------------------------------------------- eating
def test_a_ball_is_eaten_only_when_strictly_closer_than_the_radius():
    food = np.array([[0.999, 0.0], [0.0, 1.0], [0.6, 0.6], [3.0, 3.0]])
    np.testing.assert_array_equal(foraging.eaten_mask(np.zeros(2), food, 1.0),
                                  [True, False, True, False])


def test_several_balls_can_be_eaten_at_once_in_a_batch():
    walker = np.array([[0.0, 0.0], [5.0, 5.0]])
    food = np.array([[[0.2, 0.0], [0.0, -0.5]], [[0.0, 0.0], [5.5, 5.0]]])
    np.testing.assert_array_equal(foraging.eaten_mask(walker, food, 1.0),
                                  [[True, True], [False, True]])


# ------------------------------------------------------------------------ respawn
def test_respawned_balls_obey_every_placement_rule_over_many_random_draws():
    rs = np.random.RandomState(0)
    for _ in range(2000):
        n_food = rs.randint(1, 20)
        walker = rs.uniform(-7.0, 7.0, size=2)
        food = LATTICE[foraging.place_all(rs, LATTICE, n_food, walker, 0.0)]
        eaten = rs.rand(n_food) < 0.5
        new = foraging.respawn(rs, LATTICE, food, eaten, walker, 2.0)
        assert new.shape == food.shape
        np.testing.assert_array_equal(new[~eaten], food[~eaten])  # the rest stay
        assert np.all(on_lattice(new[eaten]))
        assert np.all(np.linalg.norm(new[eaten] - walker, axis=-1) >= 2.0)
        assert len(np.unique(new, axis=0)) == n_food  # never on an occupied point


def test_respawn_never_reuses_a_point_an_uneaten_ball_holds():
    # 44 balls fill every point but five; the walker blocks one of those five.
    rs = np.random.RandomState(1)
    free = [(6.0, 6.0), (-6.0, -6.0), (6.0, -6.0), (-6.0, 6.0), (0.0, 0.0)]
    held = np.array([p for p in LATTICE if tuple(p) not in free])
    food = np.concatenate([held, [[0.0, 0.0]]])  # the last ball sits at the origin
    eaten = np.zeros(len(food), dtype=bool)
    eaten[-1] = True
    seen = set()
    for _ in range(200):
        new = foraging.respawn(rs, LATTICE, food, eaten, np.array([0.5, 0.0]), 2.0)
        seen.add(tuple(new[-1]))
    assert seen == set(free[:4])


def test_respawn_reaches_every_point_of_the_symmetric_lattice():
    # The reference respawned on {-6..4} only; the SPEC uses the whole lattice.
    rs = np.random.RandomState(2)
    walker = np.array([0.0, 0.0])
    food = np.array([[0.0, 0.0]])
    counts = {}
    for _ in range(5000):
        new = foraging.respawn(rs, LATTICE, food, np.array([True]), walker, 2.0)
        counts[tuple(new[0])] = counts.get(tuple(new[0]), 0) + 1
    allowed = {tuple(p) for p in LATTICE if np.linalg.norm(p) >= 2.0}
    assert set(counts) == allowed  # every allowed point, and nothing else
    assert min(counts.values()) > 5000 / len(allowed) / 2  # roughly uniform


def test_respawn_measures_the_distance_from_the_walker_not_the_origin():
    rs = np.random.RandomState(3)
    walker = np.array([5.0, 5.0])
    drawn = np.array([
        foraging.respawn(rs, LATTICE, np.array([[5.0, 5.0]]), np.array([True]), walker,
                         2.0)[0] for _ in range(1000)])
    assert np.all(np.linalg.norm(drawn - walker, axis=1) >= 2.0)
    assert np.any(np.all(drawn == 0.0, axis=1))  # the origin is fair game here


def test_respawn_without_meals_returns_the_positions_unchanged():
    food = np.array([[2.0, 2.0], [-4.0, 6.0]])
    new = foraging.respawn(np.random.RandomState(0), LATTICE, food,
                           np.zeros(2, dtype=bool), np.zeros(2), 2.0)
    np.testing.assert_array_equal(new, food)
    assert new is not food


# ------------------------------------------------------------------------ heading
@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.5, np.pi / 2])
def test_heading_is_the_yaw_of_the_torso_x_axis(yaw):
    c, s = np.cos(yaw), np.sin(yaw)
    xmat = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    assert float(foraging.heading(xmat.ravel())) == pytest.approx(yaw)


def test_heading_ignores_a_pitched_torso():
    yaw, pitch = 0.9, 0.4
    rz = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0],
                   [0, 0, 1]])
    ry = np.array([[np.cos(pitch), 0, np.sin(pitch)], [0, 1, 0],
                   [-np.sin(pitch), 0, np.cos(pitch)]])
    assert float(foraging.heading((rz @ ry).ravel())) == pytest.approx(yaw)


# ------------------------------------------------------------------- range sensor
@pytest.mark.parametrize("angle_deg, expected_bin", [
    (5.0, 10),      # just left of straight ahead
    (-5.0, 9),      # just right of straight ahead
    (0.0, 10),      # straight ahead opens bin 10
    (180.0, 0),     # straight back
    (-175.0, 0),
    (175.0, 19),
    (90.0, 15),     # left
    (-90.0, 5),     # right
    (17.0, 10),
    (19.0, 11),
])
def test_a_ball_lands_in_the_bin_of_its_direction(angle_deg, expected_bin):
    reading = sense(np.zeros(2), 0.0, polar(np.zeros(2), angle_deg, 4.0))
    assert np.flatnonzero(reading).tolist() == [expected_bin]
    assert reading[expected_bin] == pytest.approx(1.0 - 4.0 / 16.0)


@pytest.mark.parametrize("distance, value", [(0.0, 1.0), (8.0, 0.5), (15.9, 0.1 / 16),
                                             (16.0, 0.0), (16.5, 0.0)])
def test_the_reading_falls_linearly_to_zero_at_sixteen_metres(distance, value):
    reading = sense(np.zeros(2), 0.0, polar(np.zeros(2), 40.0, distance))
    assert reading.max() == pytest.approx(value, abs=1e-6)


@pytest.mark.parametrize("order", ["near_first", "far_first"])
def test_the_nearest_ball_wins_a_shared_bin(order):
    near, far = polar(np.zeros(2), 3.0, 2.0), polar(np.zeros(2), 15.0, 6.0)
    food = [near, far] if order == "near_first" else [far, near]
    reading = sense(np.zeros(2), 0.0, food)
    assert np.flatnonzero(reading).tolist() == [10]
    assert reading[10] == pytest.approx(1.0 - 2.0 / 16.0)


def test_each_colour_has_its_own_block_of_bins():
    food = [polar(np.zeros(2), 5.0, 2.0), polar(np.zeros(2), 5.0, 8.0)]
    reading = sense(np.zeros(2), 0.0, food, food_kind=[1, 0], n_kinds=2)
    assert reading.shape == (40,)
    assert np.flatnonzero(reading).tolist() == [10, 30]
    assert reading[10] == pytest.approx(0.5)          # blue, 8 m
    assert reading[30] == pytest.approx(1 - 2 / 16)   # red, 2 m


def test_a_ball_ahead_moves_to_the_right_when_the_walker_turns_left():
    food = [[4.0, 0.0]]
    assert np.flatnonzero(sense(np.zeros(2), 0.0, food)).tolist() == [10]
    assert np.flatnonzero(sense(np.zeros(2), np.pi / 2, food)).tolist() == [5]


def test_directions_are_relative_to_the_walkers_position():
    walker = np.array([-3.0, 2.0])
    reading = sense(walker, np.deg2rad(30.0), polar(walker, 30.0 + 95.0, 5.0))
    assert np.flatnonzero(reading).tolist() == [15]  # 95 deg left: [90, 108)


def test_the_sensor_is_batched_over_walkers():
    walker = np.array([[0.0, 0.0], [10.0, 0.0]])
    food = np.array([[[5.0, 0.0]], [[5.0, 0.0]]])
    reading = foraging.range_sensor(walker, np.zeros(2), food, np.array([0]), 1, N_BINS,
                                    RANGE)
    assert reading.dtype == np.float32
    assert np.flatnonzero(reading[0]).tolist() == [10]
    assert np.flatnonzero(reading[1]).tolist() == [0]


def test_the_yaw_of_a_quaternion_is_the_heading_of_its_matrix_in_numpy_and_torch():
    import mujoco
    import torch
    unit = np.random.RandomState(0).randn(16, 4)
    unit /= np.linalg.norm(unit, axis=1, keepdims=True)
    matrices = np.empty((16, 9))
    for q, mat in zip(unit, matrices):
        mujoco.mju_quat2Mat(mat, q)
    quats = 1.7 * unit  # not unit: quat_yaw normalises
    np.testing.assert_allclose(foraging.quat_yaw(quats), foraging.heading(matrices),
                               atol=1e-12)
    np.testing.assert_allclose(foraging.quat_yaw(torch.from_numpy(quats)).numpy(),
                               foraging.quat_yaw(quats), rtol=0, atol=1e-15)
