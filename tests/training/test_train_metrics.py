"""Episode statistics: how episodes ended, from a batch and from an evaluation."""

from __future__ import annotations

import math

import numpy as np
import torch
from tensordict import TensorDict

from neural_homeostat.agents import make_actor
from neural_homeostat.envs.factory import make_env
from neural_homeostat.homeostasis.rewards import RewardConfig
from neural_homeostat.training.evaluate import evaluate
from neural_homeostat.training.metrics import (END_CAP, END_DEATH, END_PHYSICS,
                                               batch_episodes, batch_metrics,
                                               classify_ends, columns, eval_keys)


def test_ends_are_deaths_physics_errors_or_caps():
    ends = classify_ends(physics_error=np.array([False, True, False, False]),
                         step_count=np.array([7, 9, 50, 50]),
                         interoception=np.array([[1.2, 0.0], [0.0, 0.0], [0.5, 0.5],
                                                 [-1.01, 0.0]]),
                         cap=50, bound=1.0)
    assert list(ends) == [END_DEATH, END_PHYSICS, END_CAP, END_DEATH]


def test_without_a_cap_every_non_physics_end_is_a_death():
    ends = classify_ends(np.array([False, True]), np.array([50, 50]),
                         np.zeros((2, 2)), cap=None, bound=1.0)
    assert list(ends) == [END_DEATH, END_PHYSICS]


def hand_batch() -> TensorDict:
    """Two environments, four steps: env 0 dies at t=1 (length 12), env 1 has a physics
    error at t=3 (length 30)."""
    done = torch.zeros(2, 4, 1, dtype=torch.bool)
    done[0, 1] = done[1, 3] = True
    physics = torch.zeros(2, 4, 1, dtype=torch.bool)
    physics[1, 3] = True
    steps = torch.tensor([[11, 12, 1, 2], [27, 28, 29, 30]]).unsqueeze(-1)
    intero = torch.zeros(2, 4, 2)
    intero[0, 1, 0] = -1.05
    nxt = TensorDict({"done": done, "physics_error": physics, "step_count": steps,
                      "interoception": intero, "reward": torch.ones(2, 4, 1)}, [2, 4])
    return TensorDict({"next": nxt}, [2, 4])


def test_a_batch_reports_the_episodes_that_ended_in_it():
    episodes = batch_episodes(hand_batch(), cap=None, bound=1.0)
    assert list(episodes.lengths) == [12, 30]
    assert (episodes.deaths, episodes.physics_errors) == (1, 1)
    m = batch_metrics(hand_batch(), episodes)
    assert m["train/episodes"] == 2 and m["train/episode_length_mean"] == 21


def test_a_batch_without_an_ended_episode_reports_nan_lengths():
    batch = hand_batch()
    batch["next", "done"].zero_()
    m = batch_metrics(batch, batch_episodes(batch, cap=None, bound=1.0))
    assert m["train/episodes"] == 0 and math.isnan(m["train/episode_length_mean"])


def test_columns_are_fixed_and_grouped_by_prefix():
    cols = columns(("blue", "red"))
    assert cols[:2] == ("iteration", "frames") and len(set(cols)) == len(cols)
    assert all(c.split("/")[0] in ("train", "loss", "update", "eval") for c in cols[2:])
    kinds = set(eval_keys(("blue", "red")))
    assert {"eval/eaten_blue_mean", "eval/eaten_red_mean"} <= kinds


def fast_dying_env(num_envs: int, seed: int, max_steps: int):
    # Nutrients fall by 0.03 a step: a walker starves after 28 to 39 steps.
    return make_env("trp", RewardConfig.named("shaped"), num_envs=num_envs, seed=seed,
                    max_episode_steps=max_steps, task_overrides={"nutrient_decay": 0.03})


def first_episodes_by_hand(env, actor, max_steps: int):
    """Each slot's first episode, stepped here: (lengths, returns)."""
    n = env.batch_size[0]
    lengths, returns = [None] * n, [0.0] * n
    td = env.reset()
    for t in range(max_steps):
        td["action"] = actor(td.select("observation"))["action"]
        td, td_next = env.step_and_maybe_reset(td)
        for i in range(n):
            if lengths[i] is None:
                returns[i] += float(td["next", "reward"][i])
                if td["next", "done"][i]:
                    lengths[i] = t + 1
        td = td_next
    return lengths, returns


def test_an_evaluation_counts_only_the_first_episode_of_each_slot():
    torch.manual_seed(0)
    actor = make_actor(69, 8, hidden=(16,))
    torch.manual_seed(1)
    result = evaluate(fast_dying_env(3, seed=1, max_steps=100), actor, max_steps=100,
                      kinds=("blue", "red"), bound=1.0)
    assert list(result.ends) == [END_DEATH] * 3
    torch.manual_seed(1)
    lengths, returns = first_episodes_by_hand(fast_dying_env(3, seed=1, max_steps=100),
                                              actor, max_steps=60)
    assert list(result.lengths) == lengths and len(set(lengths)) > 1
    np.testing.assert_allclose(result.returns, returns, rtol=1e-6)


def test_an_evaluation_caps_episodes_at_max_steps():
    torch.manual_seed(0)
    actor = make_actor(69, 8, hidden=(16,))
    env = make_env("trp", RewardConfig.named("shaped"), num_envs=2, seed=0,
                   max_episode_steps=20)
    result = evaluate(env, actor, max_steps=20, kinds=("blue", "red"), bound=1.0)
    assert list(result.lengths) == [20, 20] and list(result.ends) == [END_CAP] * 2
    m = result.metrics()
    assert m["eval/capped"] == 2 and m["eval/length_median"] == 20
    assert 0 < m["eval/intero_norm_mean"] < 1
