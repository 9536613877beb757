"""``env.physics.integrator``: every path compiles the task's model with the integrator
asked for (composer, the batched env, the gymnasium ids), the default is the paper's
RK4, and another integrator is another physics."""

from __future__ import annotations

import gymnasium
import mujoco
import numpy as np
import pytest

import neural_homeostat
import neural_homeostat.gym  # noqa: F401  (registers the ids)
from neural_homeostat.composer.tasks.config import INTEGRATORS, PhysicsConfig
from neural_homeostat.envs.batched import MJ_INTEGRATORS, BatchedHomeostatEnv
from neural_homeostat.homeostasis.rewards import PAPER_REWARDS

SHAPED = PAPER_REWARDS["shaped"]
NAMES = list(INTEGRATORS)


def test_the_default_integrator_is_the_papers_rk4():
    assert PhysicsConfig().integrator.lower() == "rk4"
    env = neural_homeostat.load("trp", seed=0)
    assert env.physics.model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4


@pytest.mark.parametrize("name", NAMES + ["Euler", "IMPLICITFAST"])
def test_the_composer_task_compiles_the_integrator_asked_for(name):
    env = neural_homeostat.load("trp", seed=0, integrator=name)
    assert env.physics.model.opt.integrator == MJ_INTEGRATORS[name.lower()]
    assert env.physics.model.opt.timestep == 0.01  # the timestep stays the paper's


@pytest.mark.parametrize("task", ["trp", "thermal"])
def test_the_batched_env_steps_the_integrator_of_its_config(task):
    config = neural_homeostat.make_config(task, integrator="euler")
    env = BatchedHomeostatEnv(task, SHAPED, num_envs=2, seed=0, config=config)
    assert env.slot_integrators == ["euler", "euler"]
    assert env._slot_models[0].opt.integrator == mujoco.mjtIntegrator.mjINT_EULER


def test_the_gymnasium_ids_take_the_integrator():
    env = gymnasium.make("neural_homeostat/TRP-v0", integrator="implicitfast")
    model = env.unwrapped.composer_env.physics.model
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST


def _rollout(env: BatchedHomeostatEnv, steps: int = 30) -> np.ndarray:
    env.set_seed(4)
    env.reset_slots()
    rng = np.random.default_rng(0)
    for _ in range(steps):
        out = env.step_arrays(rng.uniform(-1, 1, (env.num_envs, env.action_dim)))
    return out["observation"]


def test_a_rollout_on_euler_differs_from_rk4_and_each_repeats_itself():
    rk4 = BatchedHomeostatEnv("trp", SHAPED, num_envs=2, seed=4)
    euler = BatchedHomeostatEnv("trp", SHAPED, num_envs=2, seed=4,
                                config=neural_homeostat.make_config("trp",
                                                                    integrator="euler"))
    a, b = _rollout(rk4), _rollout(euler)
    assert not np.allclose(a, b)
    np.testing.assert_array_equal(_rollout(rk4), a)
    # Switching a slot's integrator is the same physics as building the env on it.
    rk4.set_slot_integrators("euler")
    np.testing.assert_array_equal(_rollout(rk4), b)


def test_slots_can_step_different_integrators_in_one_batch():
    env = BatchedHomeostatEnv("trp", SHAPED, num_envs=3, seed=4)
    rk4 = _rollout(env)
    env.set_slot_integrators(["rk4", "euler", "rk4"])
    assert env.slot_integrators == ["rk4", "euler", "rk4"]
    mixed = _rollout(env)
    np.testing.assert_array_equal(mixed[[0, 2]], rk4[[0, 2]])
    assert not np.allclose(mixed[1], rk4[1])


def test_a_bad_integrator_is_refused_naming_the_choices():
    with pytest.raises(ValueError, match=r"integrator must be one of rk4, euler"):
        neural_homeostat.make_config("trp", integrator="leapfrog")
    env = BatchedHomeostatEnv("trp", SHAPED, num_envs=2, seed=0)
    with pytest.raises(ValueError, match="leapfrog"):
        env.set_slot_integrators("leapfrog")
    with pytest.raises(ValueError, match="needs 2 names"):
        env.set_slot_integrators(["rk4"])
