"""docs/tasks.md, "Make your own task": a four-resource task from a config and a spec alone."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import neural_homeostat as nh
from neural_homeostat.composer.tasks.config import TRPConfig
from neural_homeostat.composer.tasks.trp import TwoResourceTask, nutrient_body, walled_floor
from neural_homeostat.envs.batched import BatchedHomeostatEnv
from neural_homeostat.homeostasis.rewards import RewardConfig
from neural_homeostat.registry import TASKS, TaskSpec, register_task


@dataclasses.dataclass
class FourResourceConfig(TRPConfig):
    """Four kinds of food, one nutrient each."""
    name: str = "trp4_test"
    n_blue: int = 4
    n_red: int = 4
    n_green: int = 3
    n_yellow: int = 3

    @property
    def food_counts(self): return (self.n_blue, self.n_red, self.n_green, self.n_yellow)

    @property
    def food_kinds(self): return ("blue", "red", "green", "yellow")

    @property
    def interoception_names(self): return self.food_kinds


@pytest.fixture
def trp4():
    register_task(TaskSpec("trp4_test", FourResourceConfig, walled_floor, nutrient_body,
                           TwoResourceTask))
    yield "trp4_test"
    del TASKS["trp4_test"]


def test_a_four_resource_task_needs_only_a_config_and_a_spec(trp4):
    env = nh.load(trp4, seed=0)
    ts = env.reset()
    assert ts.observation["observation"].shape == (27 + 4 * 20 + 4,)
    x0 = env.task.interoception.copy()
    for _ in range(3):
        ts = env.step(np.zeros(8))
    np.testing.assert_allclose(env.task.interoception, x0 - 3 * 0.00015)
    batched = BatchedHomeostatEnv(trp4, RewardConfig(), num_envs=3, seed=0)
    batched.reset_slots()
    out = batched.step_arrays(np.zeros((3, 8)))
    assert out["observation"].shape == (3, 111) and out["eaten"].shape == (3, 4)
