"""Tests of the random heightfield arena ("hill", SPEC 3), alone and inside the task."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from dm_control import mjcf

import neural_homeostat
from neural_homeostat.composer.arenas.hill import Hill, draw_terrain

SIZE, RESOLUTION, RELIEF = 20.0, 50, 0.25
STEP = SIZE / (RESOLUTION - 1)


def compiled(arena: Hill) -> mjcf.Physics:
    return mjcf.Physics.from_mjcf_model(arena.mjcf_model)


def hfield_of(physics: mjcf.Physics, arena: Hill) -> np.ndarray:
    """The compiled heightfield in metres, rows along y from -y up (MuJoCo's layout)."""
    hfield = physics.bind(arena.mjcf_model.find("hfield", "terrain"))
    start, n = int(hfield.adr), RESOLUTION * RESOLUTION
    return RELIEF * physics.model.hfield_data[start:start + n].reshape(RESOLUTION,
                                                                       RESOLUTION)


def test_terrain_spans_the_full_relief_on_a_50_by_50_grid():
    heights = Hill(random_state=0).heights
    assert heights.shape == (RESOLUTION, RESOLUTION)
    assert heights.min() == pytest.approx(0.0, abs=1e-7)
    assert heights.max() == pytest.approx(RELIEF, abs=1e-7)


def test_terrain_is_smooth_not_white_noise():
    # Neighbouring samples 0.41 m apart differ by a few cm at most; white noise over
    # 0.25 m of relief would jump by ~0.1 m on average.
    heights = Hill(random_state=0).heights
    assert np.abs(np.diff(heights, axis=0)).max() < 0.06
    assert np.abs(np.diff(heights, axis=1)).max() < 0.06
    assert heights.std() > 0.02  # but not flat either


def test_same_random_state_gives_the_same_terrain_and_another_gives_another():
    a, b, c = (Hill(random_state=s).heights for s in (7, 7, 8))
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 0.05


def test_compiled_heightfield_holds_the_arena_heights():
    arena = Hill(random_state=3)
    np.testing.assert_allclose(hfield_of(compiled(arena), arena), arena.heights,
                               atol=1e-7)


def test_ground_height_is_the_height_of_the_surface_mujoco_collides_with():
    arena = Hill(random_state=3)
    physics = compiled(arena)
    ground = physics.bind(arena.ground_geoms[0]).element_id
    rng = np.random.RandomState(0)
    xy = rng.uniform(-6.45, 6.45, size=(200, 2))  # inside the walls (free +-6.5 m)
    xy[:4] = [(0.0, 0.0), (STEP, 2 * STEP), (-3.3, 4.1), (6.45, -6.45)]
    for point in xy:
        geomid = np.array([-1], dtype=np.int32)
        top = 2.0
        dist = mujoco.mj_ray(physics.model.ptr, physics.data.ptr,
                             np.array([point[0], point[1], top]),
                             np.array([0.0, 0.0, -1.0]), None, 1, -1, geomid)
        assert geomid[0] == ground
        assert top - dist == pytest.approx(arena.ground_height(point), abs=1e-9)


def test_ground_height_reads_the_samples_at_grid_points_and_takes_batches():
    arena = Hill(random_state=4)
    rows, cols = np.array([0, 10, 49, 25]), np.array([0, 31, 49, 2])
    xy = np.stack([-SIZE / 2 + cols * STEP, -SIZE / 2 + rows * STEP], axis=-1)
    np.testing.assert_allclose(arena.ground_height(xy), arena.heights[rows, cols],
                               atol=1e-12)


def test_draw_terrain_is_normalised_and_depends_only_on_its_random_state():
    a = draw_terrain(np.random.RandomState(5), 20, 10.0, 3, 2.0)
    b = draw_terrain(np.random.RandomState(5), 20, 10.0, 3, 2.0)
    np.testing.assert_array_equal(a, b)
    assert a.min() == 0.0 and a.max() == 1.0


@pytest.mark.parametrize("kwargs, field", [
    ({"relief": 0.0}, "relief"),
    ({"resolution": 1}, "resolution"),
    ({"n_bumps": 0}, "n_bumps"),
    ({"bump_width": -1.0}, "bump_width"),
    ({"terrain_size": 12.0}, "terrain"),
])
def test_bad_arena_arguments_fail_with_a_message_naming_them(kwargs, field):
    with pytest.raises(ValueError, match=field):
        Hill(**kwargs)


# ----------------------------------------------------------------- in the task
def physics_heights(env) -> np.ndarray:
    return hfield_of(env.physics, env.task.arena)


def test_environments_with_the_same_seed_share_a_terrain_and_other_seeds_do_not():
    a, b, c = (neural_homeostat.load("thermal", seed=s) for s in (1, 1, 2))
    for env in (a, b, c):
        env.reset()
    np.testing.assert_array_equal(physics_heights(a), physics_heights(b))
    assert np.abs(physics_heights(a) - physics_heights(c)).max() > 0.05


def test_terrain_seed_fixes_the_terrain_whatever_the_environment_seed():
    a, b = (neural_homeostat.load("thermal", seed=s, terrain_seed=11) for s in (1, 2))
    np.testing.assert_array_equal(a.task.arena.heights, b.task.arena.heights)


def test_default_terrain_is_kept_across_episodes():
    env = neural_homeostat.load("thermal", seed=3)
    env.reset()
    first = physics_heights(env).copy()
    for _ in range(3):
        env.reset()
        np.testing.assert_array_equal(physics_heights(env), first)
        np.testing.assert_allclose(env.task.arena.heights, first, atol=1e-7)


def test_per_episode_terrain_changes_between_episodes_and_physics_follows():
    env = neural_homeostat.load("thermal", seed=3, terrain_per_episode=True)
    seen = []
    for _ in range(3):
        env.reset()
        heights = physics_heights(env).copy()
        np.testing.assert_allclose(env.task.arena.heights, heights, atol=1e-7)
        seen.append(heights)
    assert np.abs(seen[0] - seen[1]).max() > 0.05
    assert np.abs(seen[1] - seen[2]).max() > 0.05


def test_per_episode_terrain_is_reproducible_from_the_seed():
    runs = []
    for _ in range(2):
        env = neural_homeostat.load("thermal", seed=5, terrain_per_episode=True)
        env.reset()
        env.reset()
        runs.append(physics_heights(env).copy())
    np.testing.assert_array_equal(runs[0], runs[1])


def test_hill_walls_leave_the_same_free_area_as_the_floor():
    arena = Hill(random_state=0)
    assert arena.free_half_size == pytest.approx(6.5)
