"""The vector env over the batched fast path behaves as gymnasium's SyncVectorEnv."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import neural_homeostat.gym  # noqa: F401  (registers the ids)
from neural_homeostat.gym import HomeostatEnv, HomeostatVectorEnv

TRP = "neural_homeostat/TRP-v0"
# Crowded and starving: meals and respawns, and a death 42 to 59 steps after a reset
# (later after meals) unless the step limit truncates the episode first.
BUSY_TRP = dict(lattice_extent=2.0, n_blue=3, n_red=2, eat_radius=1.95,
                nutrient_decay=0.02)
LIMIT = 50


def test_make_vec_builds_the_batched_vector_env():
    envs = gymnasium.make_vec(TRP, num_envs=3, vectorization_mode="vector_entry_point")
    assert isinstance(envs, HomeostatVectorEnv)
    assert envs.num_envs == 3 and envs.batch.num_envs == 3
    assert envs.observation_space.shape == (3, 69)
    assert envs.action_space.shape == (3, 8)
    assert envs.single_observation_space == HomeostatEnv().observation_space
    assert envs.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP
    obs, info = envs.reset(seed=0)
    assert obs.shape == (3, 69) and obs.dtype == np.float32
    assert info["interoception"].shape == (3, 2) and info["_interoception"].all()
    envs.close()


def test_the_batch_matches_sync_vector_envs_through_meals_deaths_and_limits():
    n = 3
    vec = HomeostatVectorEnv(num_envs=n, max_episode_steps=LIMIT, **BUSY_TRP)
    sync = SyncVectorEnv([lambda: gymnasium.make(TRP, max_episode_steps=LIMIT,
                                                 **BUSY_TRP)] * n,
                         autoreset_mode=AutoresetMode.SAME_STEP)
    obs, info = vec.reset(seed=7)
    ref_obs, ref_info = sync.reset(seed=7)
    np.testing.assert_allclose(obs, ref_obs, atol=1e-6)
    rs = np.random.RandomState(0)
    seen = {"terminated": 0, "truncated": 0, "eaten": 0}
    for _ in range(110):
        actions = rs.uniform(-1, 1, (n, 8)).astype(np.float32)
        obs, reward, term, trunc, info = vec.step(actions)
        r_obs, r_reward, r_term, r_trunc, r_info = sync.step(actions)
        np.testing.assert_array_equal(term, r_term)
        np.testing.assert_array_equal(trunc, r_trunc)
        np.testing.assert_allclose(obs, r_obs, atol=1e-6)
        np.testing.assert_allclose(reward, r_reward, rtol=1e-5, atol=1e-6)
        assert reward.dtype == np.float64
        for key in ("interoception", "eaten", "eaten_total"):
            np.testing.assert_allclose(info[key], r_info[key], atol=1e-6)
        assert list(info["termination_cause"]) == list(r_info["termination_cause"])
        if (term | trunc).any():
            np.testing.assert_array_equal(info["_final_obs"], r_info["_final_obs"])
            for i in np.flatnonzero(term | trunc):
                np.testing.assert_allclose(info["final_obs"][i], r_info["final_obs"][i],
                                           atol=1e-6)
            final, r_final = info["final_info"], r_info["final_info"]
            np.testing.assert_array_equal(final["_eaten_total"], r_final["_eaten_total"])
            np.testing.assert_array_equal(final["eaten_total"], r_final["eaten_total"])
            assert list(final["termination_cause"]) == list(r_final["termination_cause"])
        seen["terminated"] += int(term.sum())
        seen["truncated"] += int(trunc.sum())
        seen["eaten"] += int(info["eaten"].sum())
    assert all(v > 0 for v in seen.values()), seen


def test_a_forced_death_ends_that_episode_and_starts_a_new_one():
    envs = HomeostatVectorEnv(num_envs=2)
    envs.reset(seed=0)
    envs.batch.body.set_interoception(1, np.array([0.0, -1.2]))  # starved of red
    obs, _, term, trunc, info = envs.step(np.zeros((2, 8), np.float32))
    np.testing.assert_array_equal(term, [False, True])
    np.testing.assert_array_equal(trunc, [False, False])
    assert info["final_info"]["termination_cause"][1] == "viability"
    assert info["final_info"]["interoception"][1, 1] < -1.0
    assert info["final_obs"][0] is None and info["final_obs"][1][-1] < -1.0
    assert abs(obs[1, -1]) <= 1 / 6  # the new episode's start level
    assert info["termination_cause"][1] is None


def test_a_reset_mask_resets_only_those_sub_environments():
    envs = HomeostatVectorEnv(num_envs=2)
    start, _ = envs.reset(seed=0)
    moved, *_ = envs.step(np.ones((2, 8), np.float32))
    obs, info = envs.reset(seed=0, options={"reset_mask": np.array([True, False])})
    np.testing.assert_array_equal(obs[0], start[0])
    np.testing.assert_array_equal(obs[1], moved[1])
    np.testing.assert_array_equal(info["_interoception"], [True, False])


@pytest.mark.parametrize("call, error, message", [
    (lambda e: e.step(np.zeros((2, 8))), gymnasium.error.ResetNeeded, "reset"),
    (lambda e: e.reset(options={"seed": 1}), ValueError, "unknown reset option"),
    (lambda e: e.reset(seed=[1]), ValueError, "need 2 seeds"),
    (lambda e: e.reset(options={"reset_mask": [True, False]}), TypeError, "bool array"),
])
def test_bad_calls_raise_a_clear_exception(call, error, message):
    with pytest.raises(error, match=message):
        call(HomeostatVectorEnv(num_envs=2))


def test_a_task_time_limit_truncates_on_the_step_the_single_env_does():
    # 0.225 s: the 5th control step of 0.05 s, as HomeostatEnv's (test_gym_env).
    envs = HomeostatVectorEnv(num_envs=2, time_limit=0.225, seed=0)
    envs.reset(seed=0)
    flags = [envs.step(np.zeros((2, 8)))[2:4] for _ in range(6)]
    assert [bool(t.any()) for t, _ in flags] == [False] * 6
    assert [bool(tr.all()) for _, tr in flags] == [False] * 4 + [True, False]
