"""The GPU backend's env (MuJoCo Warp + the transition on torch tensors), on warp's CPU
device: its homeostat is the numpy core's, its resets draw the composer task's
distributions, and training runs on it end to end."""

from __future__ import annotations

import numpy as np
import pytest
import torch

pytest.importorskip("mujoco_warp", reason="MuJoCo Warp is not installed: "
                    'pip install -e ".[gpu]"')

from neural_homeostat.envs import specs  # noqa: E402
from neural_homeostat.envs.warp_env import WarpHomeostatEnv  # noqa: E402
from neural_homeostat.homeostasis import foraging  # noqa: E402
from neural_homeostat.homeostasis.rewards import PAPER_REWARDS  # noqa: E402
from neural_homeostat.homeostasis.transition import (PhysicsOut, exteroception,  # noqa: E402
                                                     homeostatic_step)

N = 6


@pytest.fixture(scope="module")
def env():
    return WarpHomeostatEnv("trp", PAPER_REWARDS["shaped"], num_envs=N, seed=2,
                            device="cpu", max_episode_steps=3)


@pytest.fixture(scope="module")
def cartpole_env():
    return WarpHomeostatEnv("trp", PAPER_REWARDS["cartpole"], num_envs=N, seed=3,
                            device="cpu")


@pytest.mark.parametrize("which", ["env", "cartpole_env"])
def test_a_step_is_the_numpy_cores_step_for_the_same_physics(which, request):
    env = request.getfixturevalue(which)
    # Meals for two environments (a ball at the walker), a death for one (a nutrient at
    # the edge), then the step is recomputed by the numpy core from the physics Warp
    # produced: every output agrees to 1e-6.
    env.reset_slots()
    walker = env.physics.qpos[:, :2].double()
    env._food_xy[0, 0] = walker[0]
    env._food_xy[3, 5] = walker[3]
    env._state["x"][1, 0] = -1.0 + 1e-5
    before_food = env._food_xy.clone().numpy()
    before_state = {k: v.clone().numpy() for k, v in env._state.items()}
    action = torch.as_tensor(np.random.default_rng(0).uniform(-1, 1, (N, 8)))
    out = env.step_arrays(action)
    q = env.physics.qpos.double().numpy()
    step = homeostatic_step(env._world, env._body, before_state, before_food,
                            PhysicsOut(q[:, :2], q[:, 3:7], np.zeros(N, dtype=bool)),
                            action.numpy(), env.reward_config)
    np.testing.assert_allclose(out["reward"][:, 0].numpy(), step.reward, atol=1e-6)
    np.testing.assert_allclose(out[specs.INTEROCEPTION].numpy(), step.interoception,
                               atol=1e-6)
    np.testing.assert_array_equal(out[specs.EATEN].numpy(), step.eaten)
    assert out[specs.EATEN][0].sum() == 1 and out[specs.EATEN][3].sum() == 1
    assert step.died[1] and out["done"][1, 0]
    flags = specs.death_flags(step.died[:, None], np.zeros((N, 1), dtype=bool),
                              env.death_is_terminal)
    for key in ("done", "terminated", "truncated"):
        np.testing.assert_array_equal(out[key].numpy(), flags[key])
    # the observation: proprioception, the sensor over the respawned food, interoception
    extero = exteroception(env._world, q[:, :2], foraging.quat_yaw(q[:, 3:7]),
                           env._food_xy.numpy())
    expected = np.concatenate([q[:, 2:], env.physics.qvel.double().numpy(), extero,
                               step.interoception], axis=1)
    np.testing.assert_allclose(out[specs.OBSERVATION].numpy(), expected, atol=1e-6)


def test_eaten_balls_respawn_on_free_lattice_points_away_from_the_walker(env):
    env.reset_slots()
    walker = env.physics.qpos[:, :2].double()
    env._food_xy[:, 0] = walker
    env.step_arrays(torch.zeros(N, 8, dtype=torch.float64))
    food = env._food_xy
    points = torch.as_tensor(env.task.lattice)
    on_lattice = (food[..., None, :] - points).abs().amax(-1).min(-1).values < 1e-9
    assert on_lattice.all()
    walker = env.physics.qpos[:, :2].double()
    assert (torch.linalg.norm(food[:, 0] - walker, dim=-1) >= 2.0).all()


def test_resets_draw_the_composer_tasks_distributions(env):
    cfg = env.task.config
    qpos, food, nutrients = [], [], []
    for _ in range(10):
        env.reset_slots()
        qpos.append(env.physics.qpos.double().clone())
        food.append(env._food_xy.clone())
        nutrients.append(env._state["x"].clone())
    qpos, food, x = torch.cat(qpos), torch.cat(food), torch.cat(nutrients)
    pose = torch.zeros(15, dtype=torch.float64)
    pose[2], pose[3] = 0.75, 1.0
    noise = qpos - pose
    assert noise.abs().max() <= cfg.reset_qpos_noise + 1e-6
    assert noise.std().item() == pytest.approx(0.2 / np.sqrt(12), rel=0.15)
    assert x.abs().max() <= cfg.nutrient_init and x.std().item() == pytest.approx(
        2 * cfg.nutrient_init / np.sqrt(12), rel=0.2)
    dist = torch.linalg.norm(food - qpos[:, None, :2], dim=-1)
    assert (dist >= cfg.respawn_min_distance).all()
    assert len({tuple(p) for p in food.reshape(-1, 2).tolist()}) > 30


def test_the_step_cap_truncates_and_nonfinite_actions_are_refused(env):
    env.reset_slots()
    for _ in range(3):
        out = env.step_arrays(torch.zeros(N, 8, dtype=torch.float64))
    assert out["truncated"].all() and out[specs.STEP_COUNT].eq(3).all()
    with pytest.raises(ValueError, match="NaN"):
        env.step_arrays(torch.full((N, 8), float("nan"), dtype=torch.float64))


def test_the_task_time_limit_truncates_on_the_step_composer_ends():
    from neural_homeostat.registry import make_config
    # 0.1 s of 0.05 s steps: composer's clock reads 0.0999... after two, so step 3.
    env = WarpHomeostatEnv("trp", PAPER_REWARDS["cartpole"], num_envs=2, seed=0,
                           device="cpu", config=make_config("trp", time_limit=0.1))
    for step in (1, 2, 3):
        out = env.step_arrays(torch.zeros(2, 8, dtype=torch.float64))
        assert bool(out["truncated"].all()) is (step == 3), step
    assert not out["terminated"].any() and out[specs.STEP_COUNT].eq(3).all()


def test_the_env_state_round_trips(env):
    env.reset_slots()
    env.step_arrays(torch.zeros(N, 8, dtype=torch.float64))
    saved = env.env_state()
    a = env.step_arrays(torch.full((N, 8), 0.5, dtype=torch.float64))
    env.load_env_state(saved)
    b = env.step_arrays(torch.full((N, 8), 0.5, dtype=torch.float64))
    torch.testing.assert_close(a[specs.INTEROCEPTION], b[specs.INTEROCEPTION])
    torch.testing.assert_close(a[specs.OBSERVATION], b[specs.OBSERVATION], atol=1e-5,
                               rtol=0)


@pytest.mark.parametrize("name", ["euler", "implicitfast"])
def test_the_warp_model_takes_the_integrator_of_the_config(name):
    import mujoco

    import neural_homeostat
    from neural_homeostat.envs.batched import MJ_INTEGRATORS

    config = neural_homeostat.make_config("trp", integrator=name)
    env = WarpHomeostatEnv("trp", PAPER_REWARDS["shaped"], num_envs=2, seed=2,
                           device="cpu", config=config)
    assert env.physics.mj_model.opt.integrator == MJ_INTEGRATORS[name]
    assert int(env.physics.model.opt.integrator) == int(MJ_INTEGRATORS[name])
    assert MJ_INTEGRATORS[name] != mujoco.mjtIntegrator.mjINT_RK4
