"""MuJoCo Warp physics against mj_step, on warp's CPU device (the GPU code path).

Warp compiles its kernels on first use (about a minute here, cached under
``~/.cache/warp``), so these tests are few and share one model per task.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import torch

import neural_homeostat
from neural_homeostat.envs import warp_physics

pytest.importorskip("mujoco_warp", reason="MuJoCo Warp is not installed: "
                    + warp_physics.INSTALL_HINT)

TASKS = ["trp"]  # thermal: see test_the_thermal_terrain_is_refused_not_simulated_otherwise


def _states(task: str) -> tuple[object, list[tuple[np.ndarray, np.ndarray]]]:
    """A composer env and two of its states: just after reset (no contact in the next
    step) and after 2 s of zero torque (feet on the ground)."""
    env = neural_homeostat.load(task, seed=3)
    env.reset()
    physics = env.physics
    airborne = (physics.data.qpos.copy(), physics.data.qvel.copy())
    for _ in range(40):
        env.step(np.zeros(env.action_spec().shape))
    assert physics.data.ncon > 0
    standing = (physics.data.qpos.copy(), physics.data.qvel.copy())
    return env, [airborne, standing]


@pytest.fixture(scope="module", params=TASKS)
def setup(request):
    env, states = _states(request.param)
    model, data = env.physics.model.ptr, env.physics.data.ptr
    physics = warp_physics.WarpPhysics(model, data, num_envs=len(states), substeps=5,
                                       device="cpu")
    return env, states, physics


def _mj_control_step(model, qpos, qvel, ctrl) -> tuple[np.ndarray, np.ndarray]:
    data = mujoco.MjData(model)
    data.qpos[:], data.qvel[:], data.ctrl[:] = qpos, qvel, ctrl
    mujoco.mj_step(model, data, 5)
    return data.qpos.copy(), data.qvel.copy()


def test_one_control_step_agrees_with_mj_step_in_the_air_and_on_the_ground(setup):
    env, states, physics = setup
    model = env.physics.model.ptr
    rng = np.random.default_rng(0)
    ctrl = rng.uniform(-1, 1, (len(states), model.nu))
    physics.set_state(np.stack([q for q, _ in states]), np.stack([v for _, v in states]))
    physics.ctrl.copy_(torch.as_tensor(ctrl))
    physics.step()
    for world, (qpos, qvel) in enumerate(states):
        ref_q, ref_v = _mj_control_step(model, qpos, qvel, ctrl[world])
        assert np.abs(ref_q - qpos).max() > 1e-3  # the step really moved the walker
        np.testing.assert_allclose(physics.qpos[world].numpy(), ref_q, atol=1e-4)
        np.testing.assert_allclose(physics.qvel[world].numpy(), ref_v, atol=1e-4)


def test_resetting_one_world_leaves_the_others_alone(setup):
    env, states, physics = setup
    physics.set_state(np.stack([q for q, _ in states]), np.stack([v for _, v in states]))
    before = physics.qpos.clone(), physics.qvel.clone()
    target_q = torch.zeros_like(physics.qpos)
    target_q[:, 2], target_q[:, 3] = 0.75, 1.0
    mask = torch.tensor([False, True])
    physics.reset_worlds(mask, target_q, torch.zeros_like(physics.qvel))
    torch.testing.assert_close(physics.qpos[0], before[0][0])
    torch.testing.assert_close(physics.qvel[0], before[1][0])
    torch.testing.assert_close(physics.qpos[1], target_q[1])
    assert physics.qvel[1].abs().max() == 0
    # the kinematics follow the new pose: the torso body stands at (0, 0, 0.75)
    torso = env.physics.bind(env.task.walker.root_body).element_id
    torch.testing.assert_close(physics.xpos[1, torso],
                               torch.tensor([0.0, 0.0, 0.75]), atol=1e-6, rtol=0)


def test_the_state_tensors_are_the_simulations_own_memory(setup):
    _, _, physics = setup
    wp = pytest.importorskip("warp")
    physics.qvel[0, 0] = 1.25
    assert physics.data.qvel.numpy()[0, 0] == pytest.approx(1.25)


def test_a_missing_install_is_one_error_naming_the_fix(monkeypatch):
    import importlib
    real = importlib.import_module

    def fake(name, *args):
        if name == "mujoco_warp":
            err = ImportError("No module named 'mujoco_warp'")
            err.name = "mujoco_warp"
            raise err
        return real(name, *args)

    monkeypatch.setattr(warp_physics.importlib, "import_module", fake)
    with pytest.raises(warp_physics.WarpUnavailableError, match=r'pip install -e "\.\[gpu\]"'):
        warp_physics.require_warp()


def test_a_terrain_drawn_per_episode_is_refused_not_shared_silently():
    # the warp env keeps the one terrain compiled in the model for all its worlds
    from neural_homeostat.envs.warp_env import WarpHomeostatEnv
    from neural_homeostat.homeostasis.rewards import PAPER_REWARDS
    config = neural_homeostat.make_config("thermal", terrain_per_episode=True)
    with pytest.raises(ValueError, match="terrain_per_episode=False"):
        WarpHomeostatEnv("thermal", PAPER_REWARDS["shaped"], num_envs=1, device="cpu",
                         config=config)


@pytest.mark.parametrize("task", ["trp", "thermal"])
def test_under_random_actions_torso_height_and_speed_are_distributed_as_on_the_cpu(task):
    # Beyond a few steps two solvers' contact trajectories drift apart (float32 and
    # its own solver); what must agree is the distribution. 128 walkers from the
    # composer's reset distribution, 2 s of the same random actions on both backends;
    # on the thermal task's hill, with the heightfield's contacts corrected
    # (neural_homeostat/envs/warp_hfield.py).
    worlds, steps = 128, 40
    env = neural_homeostat.load(task, seed=11)
    states = []
    for _ in range(worlds):
        env.reset()
        states.append((env.physics.data.qpos.copy(), env.physics.data.qvel.copy()))
    model = env.physics.model.ptr
    ctrl = np.random.default_rng(5).uniform(-1, 1, (steps, worlds, model.nu))
    physics = warp_physics.WarpPhysics(model, env.physics.data.ptr, num_envs=worlds,
                                       substeps=5, device="cpu")
    physics.set_state(np.stack([q for q, _ in states]), np.stack([v for _, v in states]))
    for t in range(steps):
        physics.ctrl.copy_(torch.as_tensor(ctrl[t]))
        physics.step()
    warp_q, warp_v = physics.qpos.numpy().astype(float), physics.qvel.numpy().astype(float)
    cpu_q, cpu_v = np.empty_like(warp_q), np.empty_like(warp_v)
    data = mujoco.MjData(model)
    for i, (qpos, qvel) in enumerate(states):
        data.qpos[:], data.qvel[:] = qpos, qvel
        for t in range(steps):
            data.ctrl[:] = ctrl[t, i]
            mujoco.mj_step(model, data, 5)
        cpu_q[i], cpu_v[i] = data.qpos, data.qvel
    assert np.isfinite(warp_q).all() and np.isfinite(warp_v).all()
    for name, warp_x, cpu_x in (("torso height", warp_q[:, 2], cpu_q[:, 2]),
                                ("torso speed", np.linalg.norm(warp_v[:, :3], axis=1),
                                 np.linalg.norm(cpu_v[:, :3], axis=1))):
        # paired (same start, same actions): a systematic offset as small as the
        # 1 cm of a wrong contact margin is many standard errors
        diff = warp_x - cpu_x
        assert abs(diff.mean()) < 4 * diff.std() / np.sqrt(worlds), name
        assert 0.7 < warp_x.std() / cpu_x.std() < 1.4, name
