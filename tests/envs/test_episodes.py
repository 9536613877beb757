"""The episode rules every env shares: composer's time limit counted in control steps,
and a step's reward and done flags."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

import neural_homeostat as nh
from neural_homeostat.envs import episodes
from neural_homeostat.envs.batched import BatchedHomeostatEnv
from neural_homeostat.homeostasis.rewards import RewardConfig


def _replayed(time_limit: float, timestep: float, substeps: int) -> int:
    """Composer's clock, one float addition per physics step."""
    clock, n = 0.0, 0
    while True:
        n += 1
        for _ in range(substeps):
            clock += timestep
        if clock >= time_limit:
            return n


@pytest.mark.parametrize("time_limit", [0.01, 0.05, 0.1, 0.225, 0.3, 0.5, 1.0, 2.3,
                                        204.8, 204.85, 300.0])
def test_the_time_limit_step_is_composers_clock_not_a_division(time_limit):
    # 0.1 s: the clock reads 0.0999... after two steps, so the third ends the episode;
    # 204.8 s and on: beyond the first block of the replay (4096 steps of 0.05 s).
    assert episodes.time_limit_steps(time_limit, 0.01, 5) == _replayed(time_limit,
                                                                       0.01, 5)
    assert episodes.time_limit_steps(0.1, 0.01, 5) == 3 != math.ceil(0.1 / 0.05)


def test_no_time_limit_and_very_long_ones():
    assert episodes.time_limit_steps(math.inf, 0.01, 5) is None
    long = 10.0 * episodes.EXACT_STEPS * 0.05
    assert episodes.time_limit_steps(long, 0.01, 5) == math.ceil(long / 0.05)


def test_the_step_limit_is_the_earlier_of_the_cap_and_the_time_limit():
    assert episodes.step_limit(None, math.inf, 0.01, 5) is None
    assert episodes.step_limit(7, math.inf, 0.01, 5) == 7
    assert episodes.step_limit(None, 0.5, 0.01, 5) == 10
    assert episodes.step_limit(7, 0.5, 0.01, 5) == 7
    assert episodes.step_limit(12, 0.5, 0.01, 5) == 10


@pytest.mark.parametrize("array", [np.asarray, torch.as_tensor], ids=["numpy", "torch"])
@pytest.mark.parametrize("terminal", [False, True])
def test_the_step_outcome_truncates_at_the_limit_and_on_an_other_end(array, terminal):
    died = array(np.array([False, True, False, True]))
    steps = array(np.array([3, 3, 1, 1]))
    ended = array(np.array([False, False, True, False]))
    out = episodes.step_outcome(array(np.array([0.5, -1.0, 0.25, 2.0])), died, steps, 3,
                                terminal, ended=ended)
    assert out["reward"].dtype in (np.float32, torch.float32)
    assert out["reward"].shape == (4, 1)
    flags = {k: np.asarray(v)[:, 0].tolist() for k, v in out.items() if k != "reward"}
    assert flags["done"] == [True, True, True, True]
    assert flags["terminated"] == ([False, True, False, True] if terminal else [False] * 4)
    assert flags["truncated"] == ([True, False, True, False] if terminal else [True] * 4)


@pytest.mark.parametrize("time_limit", [0.1, 0.225, 0.5])
def test_the_batched_env_truncates_on_the_step_composer_ends_at_its_time_limit(
        time_limit):
    composer = nh.load("trp", seed=0, time_limit=time_limit)
    composer.reset()
    n = 1
    while not composer.step(np.zeros(8)).last():
        n += 1
    assert composer.task.termination_cause is None  # the time limit, not a death
    env = BatchedHomeostatEnv("trp", RewardConfig.named("cartpole"), num_envs=2,
                              seed=0, task_overrides={"time_limit": time_limit})
    env.reset_slots()
    for step in range(1, n + 1):
        out = env.step_arrays(np.zeros((2, 8)))
        assert out["truncated"].all() == (step == n), step
    assert not out["terminated"].any()
    env.reset_slots(out["done"][:, 0])
    assert not env.step_arrays(np.zeros((2, 8)))["done"].any()  # the clock restarted
