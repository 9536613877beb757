"""The batched fast path matches composer's own step and behaves as a TorchRL env."""

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs

import neural_homeostat as nh
from neural_homeostat.envs.batched import BatchedHomeostatEnv
from neural_homeostat.homeostasis.foraging import quat_yaw
from neural_homeostat.envs.composer_env import ComposerHomeostatEnv
from neural_homeostat.envs.factory import make_env
from neural_homeostat.homeostasis.rewards import RewardConfig

# A crowded, hungry world: balls start 2 m away and are eaten within 1.95 m, and
# nutrients decay fast, so a short random run has meals, respawns and deaths.
BUSY_TRP = dict(lattice_extent=2.0, n_blue=3, n_red=2, eat_radius=1.95,
                nutrient_decay=0.004)
BUSY_THERMAL = dict(lattice_extent=2.0, n_food=5, eat_radius=1.95,
                    nutrient_decay=0.01, climate="sunny", terrain_seed=7)
BUSY_TRP3 = dict(lattice_extent=2.0, n_blue=2, n_red=2, n_green=1, eat_radius=1.95,
                 nutrient_decay=0.004)
BUSY = {"trp": (BUSY_TRP, 400), "trp3": (BUSY_TRP3, 400),
        "thermal": (BUSY_THERMAL, 300)}
"""Per task: the busy world and the steps of the parity run."""


def _parity_run(task, overrides, steps, n_envs=2, seed=3):
    reward = RewardConfig.named("shaped")
    batched = BatchedHomeostatEnv(task, reward, num_envs=n_envs, seed=seed,
                                  task_overrides=overrides)
    refs = [nh.load(task, reward=reward, seed=s, **overrides)
            for s in batched.slot_seeds]
    out = batched.reset()
    first = [r.reset() for r in refs]
    worst = max(np.abs(out["observation"][i].numpy()
                       - first[i].observation["observation"]).max()
                for i in range(n_envs))
    rs = np.random.RandomState(0)
    action_dim = batched.action_dim
    meals = deaths = respawns = 0
    for _ in range(steps):
        a = rs.uniform(-1, 1, (n_envs, action_dim)).astype(np.float32)
        nxt = batched.step(TensorDict({"action": torch.from_numpy(a)}, [n_envs]))["next"]
        for i, ref in enumerate(refs):
            ts = ref.step(a[i].astype(np.float64))
            worst = max(worst,
                        np.abs(nxt["observation"][i].numpy()
                               - ts.observation["observation"]).max(),
                        abs(nxt["reward"][i, 0].item() - ts.reward),
                        np.abs(nxt["interoception"][i].numpy()
                               - ref.task.interoception).max())
            assert bool(nxt["done"][i, 0]) == ts.last()
            meals += int(ref.task.last_eaten.sum())
            respawns += int(ref.task.last_eaten.sum() > 0)
            if ts.last():
                deaths += 1
                ref.reset()
        if nxt["done"].any():
            batched.reset(TensorDict({"_reset": nxt["done"].clone()}, [n_envs]))
    return worst, meals, deaths, respawns




@pytest.mark.parametrize("task", sorted(BUSY))
def test_batched_env_matches_composer_step_through_meals_respawns_and_deaths(task):
    overrides, steps = BUSY[task]
    worst, meals, deaths, respawns = _parity_run(task, overrides, steps=steps)
    assert meals > 0 and respawns > 0 and deaths > 0
    assert worst < 1e-6


@pytest.mark.parametrize("terminal", [False, True])
def test_batched_env_passes_check_env_specs(terminal):
    reward = RewardConfig.named("cartpole" if terminal else "shaped")
    check_env_specs(BatchedHomeostatEnv("trp", reward, num_envs=3, seed=0))


@pytest.mark.parametrize("terminal", [False, True])
def test_composer_env_passes_check_env_specs(terminal):
    reward = RewardConfig.named("food" if terminal else "homeo")
    env = ComposerHomeostatEnv(nh.load("trp", reward=reward, seed=0),
                               death_is_terminal=reward.death_is_terminal)
    check_env_specs(env)


def test_policy_side_env_takes_actions_in_unit_box():
    env = make_env("trp", RewardConfig.named("shaped"), num_envs=2, seed=0)
    assert torch.all(env.action_spec.space.low == 0)
    assert torch.all(env.action_spec.space.high == 1)
    check_env_specs(env)


def test_partial_reset_resets_only_the_masked_environment():
    reward = RewardConfig.named("shaped")
    env, twin = (BatchedHomeostatEnv("trp", reward, num_envs=3, seed=1)
                 for _ in range(2))
    env.reset()
    twin.reset()
    td = TensorDict({"action": torch.full((3, 8), 0.3)}, [3])
    for _ in range(20):
        env.step(td)
        twin.step(td)
    mask = torch.tensor([[False], [True], [False]])
    env.reset(TensorDict({"_reset": mask}, [3]))
    nxt, twin_nxt = env.step(td)["next"], twin.step(td)["next"]
    assert nxt["step_count"][:, 0].tolist() == [21, 1, 21]
    assert torch.equal(nxt["observation"][[0, 2]], twin_nxt["observation"][[0, 2]])
    assert not torch.equal(nxt["observation"][1], twin_nxt["observation"][1])


def test_death_is_truncation_under_reset_semantics_and_termination_otherwise():
    for name, terminated in (("shaped", False), ("cartpole", True)):
        env = BatchedHomeostatEnv("trp", RewardConfig.named(name), num_envs=1, seed=0,
                                  task_overrides=dict(nutrient_decay=1.5))
        env.reset()
        nxt = env.step(TensorDict({"action": torch.zeros(1, 8)}, [1]))["next"]
        assert bool(nxt["done"][0, 0])
        assert bool(nxt["terminated"][0, 0]) is terminated
        assert bool(nxt["truncated"][0, 0]) is (not terminated)


def test_episode_cap_truncates_without_terminating():
    env = BatchedHomeostatEnv("trp", RewardConfig.named("cartpole"), num_envs=2,
                              seed=0, max_episode_steps=5)
    env.reset()
    td = TensorDict({"action": torch.zeros(2, 8)}, [2])
    for t in range(5):
        nxt = env.step(td)["next"]
        assert bool(nxt["done"].any()) is (t == 4)
    assert nxt["truncated"].all() and not nxt["terminated"].any()


def test_yaw_from_quaternion_matches_rotation_about_z():
    for yaw in (-3.0, -1.0, 0.0, 0.5, 2.9):
        q = np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])
        assert quat_yaw(q) == pytest.approx(yaw)


def test_bad_num_envs_is_refused():
    with pytest.raises(ValueError, match="num_envs"):
        BatchedHomeostatEnv("trp", RewardConfig.named("shaped"), num_envs=0)




@pytest.mark.parametrize("task", ["thermal", "trp3"])
def test_batched_env_of_every_task_passes_check_env_specs(task):
    check_env_specs(BatchedHomeostatEnv(task, RewardConfig.named("shaped"),
                                        num_envs=2, seed=0))


def test_batched_env_refuses_per_episode_terrain():
    with pytest.raises(ValueError, match="terrain_per_episode"):
        BatchedHomeostatEnv("thermal", RewardConfig.named("shaped"), num_envs=2,
                            task_overrides=dict(terrain_per_episode=True))


def test_physics_threads_do_not_change_the_results():
    reward = RewardConfig.named("shaped")
    envs = [BatchedHomeostatEnv("trp", reward, num_envs=5, seed=2, physics_threads=n)
            for n in (1, 3)]
    outs = [env.reset() for env in envs]
    rs = np.random.RandomState(0)
    for _ in range(30):
        a = torch.from_numpy(rs.uniform(-1, 1, (5, 8)).astype(np.float32))
        outs = [env.step(TensorDict({"action": a}, [5]))["next"] for env in envs]
        assert torch.equal(outs[0]["observation"], outs[1]["observation"])
        assert torch.equal(outs[0]["reward"], outs[1]["reward"])
    for env in envs:
        env.close()


def _blow_up(data, how: str) -> None:
    if how == "qvel_nan":
        data.qvel[:] = np.nan
    elif how == "qpos_nan":
        data.qpos[:] = np.nan
    elif how == "force_huge":  # a finite state that diverges inside the step
        data.xfrc_applied[:] = 1e30


@pytest.mark.parametrize("how", ["qvel_nan", "qpos_nan", "force_huge"])
def test_diverged_physics_ends_only_that_slots_episode_and_its_reset_is_clean(how):
    env = BatchedHomeostatEnv("trp", RewardConfig.named("shaped"), num_envs=3, seed=0)
    env.reset()
    _blow_up(env.data[1], how)
    zeros = np.zeros((3, env.action_dim))
    out = env.step_arrays(zeros)
    assert out["physics_error"][:, 0].tolist() == [False, True, False]
    assert out["done"][:, 0].tolist() == [False, True, False]
    assert out["reward"][1, 0] == 0.0 and out["eaten"][1].sum() == 0
    assert np.isfinite(out["observation"]).all()
    env.reset_slots(out["done"][:, 0])
    for _ in range(3):
        out = env.step_arrays(zeros)
        assert not out["physics_error"].any() and not out["done"].any()
    np.testing.assert_array_equal(env.data[1].xfrc_applied, 0.0)


def test_a_loaded_state_continues_exactly_as_the_saved_env_would():
    def make():
        return BatchedHomeostatEnv("trp", RewardConfig.named("shaped"), num_envs=3,
                                   seed=4, task_overrides=BUSY_TRP)

    def run(env, rs, steps):
        outs = []
        for _ in range(steps):
            out = env.step_arrays(rs.uniform(-1, 1, (3, env.action_dim)))
            env.reset_slots(out["done"][:, 0])
            outs.append(out)
        return outs

    saved, other = make(), make()
    saved.reset()
    other.set_seed(99)
    other.reset()
    run(saved, np.random.RandomState(0), 150)  # meals, respawns and deaths
    other.load_env_state(saved.env_state())
    for key, value in saved.observation_arrays().items():
        np.testing.assert_array_equal(other.observation_arrays()[key], value)
    a = run(saved, np.random.RandomState(1), 200)
    b = run(other, np.random.RandomState(1), 200)
    assert sum(int(o["done"].sum()) for o in a) >= 2
    for x, y in zip(a, b):
        for key in x:
            np.testing.assert_array_equal(x[key], y[key])


def test_a_state_of_another_env_is_refused():
    small = BatchedHomeostatEnv("trp", RewardConfig.named("shaped"), num_envs=2)
    large = BatchedHomeostatEnv("trp", RewardConfig.named("shaped"), num_envs=3)
    with pytest.raises(ValueError, match="does not fit this env"):
        large.load_env_state(small.env_state())


@pytest.mark.parametrize("task", ["trp", "thermal"])
def test_returned_arrays_are_the_callers_and_later_steps_leave_them_alone(task):
    # The env updates its per-step arrays in place; what a step returned (and what
    # TorchRL holds of it) must not change with the steps and resets after it.
    overrides = BUSY[task][0]
    env = BatchedHomeostatEnv(task, RewardConfig.named("shaped"), num_envs=3, seed=1,
                              task_overrides=overrides, max_episode_steps=40)
    env.reset_slots()
    rs = np.random.RandomState(0)
    kept, copies = [], []
    ate = ended = False
    for _ in range(120):
        out = env.step_arrays(rs.uniform(-1, 1, (3, env.action_dim)))
        kept.append(out)
        copies.append({key: value.copy() for key, value in out.items()})
        ate |= bool(out["eaten"].any())
        ended |= bool(out["done"].any())
        if out["done"].any():
            env.reset_slots(out["done"][:, 0])
    assert ate and ended
    for out, copy in zip(kept, copies):
        for key, value in copy.items():
            assert np.array_equal(out[key], value), key
    obs = env.observation_arrays()
    before = {key: value.copy() for key, value in obs.items()}
    env.step_arrays(np.zeros((3, env.action_dim)))
    env.reset_slots()
    for key, value in before.items():
        assert np.array_equal(obs[key], value), key
