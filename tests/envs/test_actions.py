"""Actions at the environment's boundary, in both backends and both tasks: NaN and
infinities are an error (or, as training asks, a physics error), values beyond [-1, 1]
step as the edge of the box, and a wrong shape is refused."""

import logging
import re

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from neural_homeostat.envs.factory import make_env
from neural_homeostat.homeostasis.rewards import RewardConfig

BACKENDS = ("composer", "batched")
TASKS = ("trp", "thermal")
NUM_ENVS = {"composer": 1, "batched": 2}
"""The composer env of one environment has batch ``[]``; the batched env has 2 slots,
so a test can tell the slot with the bad action from the other."""
BAD_ELEMENT = 3
"""Where the bad value goes: this element of the last environment's action."""

backends_and_tasks = pytest.mark.parametrize(
    "backend, task", [(b, t) for b in BACKENDS for t in TASKS])


def _env(backend, task, nonfinite_actions="raise", unit_actions=False):
    env = make_env(task, RewardConfig.named("shaped"), num_envs=NUM_ENVS[backend],
                   seed=4, backend=backend, unit_actions=unit_actions,
                   nonfinite_actions=nonfinite_actions)
    env.reset()
    return env


def _shape(env):
    return (*env.batch_size, env.action_spec.shape[-1])


def _uniform(env, low=-1.0, high=1.0, seed=0):
    return np.random.RandomState(seed).uniform(low, high, _shape(env))


def _with_bad_value(action, value):
    bad = action.copy()
    bad.reshape(-1, action.shape[-1])[-1, BAD_ELEMENT] = value
    return bad


def _step(env, action):
    td = TensorDict({"action": torch.as_tensor(action, dtype=torch.float32)},
                    batch_size=env.batch_size)
    return env.step(td)["next"]


def _flat(out, key):
    return out[key].reshape(-1)


@backends_and_tasks
@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_a_nonfinite_action_is_an_error_naming_where_it_is(backend, task, value):
    env = _env(backend, task)
    where = "environment 1: " if backend == "batched" else ""
    with pytest.raises(ValueError,
                       match=rf"NaN or infinite values \({where}elements \[3\]\)"):
        _step(env, _with_bad_value(_uniform(env), value))
    out = _step(env, _uniform(env))  # the refused step left the env as it was
    assert _flat(out, "step_count").eq(1).all()
    assert torch.isfinite(out["reward"]).all() and not out["physics_error"].any()


@backends_and_tasks
@pytest.mark.parametrize("value", [np.nan, np.inf])
def test_in_physics_error_mode_a_nonfinite_action_ends_its_episode_with_reward_0(
        backend, task, value, caplog):
    env = _env(backend, task, nonfinite_actions="physics_error")
    good = _uniform(env)
    bad = _with_bad_value(good, value)
    with caplog.at_level(logging.WARNING, logger="neural_homeostat"):
        out = _step(env, bad)
        env.reset()
        again = _step(env, bad)
    n = NUM_ENVS[backend]
    for result in (out, again):
        assert _flat(result, "physics_error").tolist() == [False] * (n - 1) + [True]
        assert _flat(result, "done").tolist() == [False] * (n - 1) + [True]
        assert _flat(result, "reward")[-1].item() == 0.0
        assert result["eaten"].reshape(n, -1)[-1].eq(0).all()
        for key, tensor in result.items():
            if tensor.is_floating_point():
                assert torch.isfinite(tensor).all(), key
    warnings = [r for r in caplog.records if "NaN or infinite" in r.getMessage()]
    assert len(warnings) == 1
    if backend == "batched":  # the other slot steps as if nothing had happened
        expected = _step(_env(backend, task), _with_bad_value(good, 0.0))
        for key in ("observation", "interoception", "reward"):
            torch.testing.assert_close(out[key][0], expected[key][0], rtol=0, atol=0)


@backends_and_tasks
@pytest.mark.parametrize("big", [1e6, -1e6])
def test_an_action_beyond_the_box_steps_as_the_edge_of_the_box(backend, task, big):
    clipped, edge = _env(backend, task), _env(backend, task)
    action = _uniform(clipped, seed=1)
    beyond, at_edge = action.copy(), action.copy()
    beyond[..., ::2] = big
    at_edge[..., ::2] = np.sign(big)
    for _ in range(3):
        a, b = _step(clipped, beyond), _step(edge, at_edge)
        for key in a.keys():
            torch.testing.assert_close(a[key], b[key], rtol=0, atol=0, msg=key)
    assert torch.isfinite(a["reward"]).all()


@backends_and_tasks
def test_a_policy_action_beyond_the_unit_box_steps_as_its_edge(backend, task):
    clipped = _env(backend, task, unit_actions=True)
    edge = _env(backend, task, unit_actions=True)
    action = _uniform(clipped, 0.0, 1.0, seed=2)
    beyond, at_edge = action.copy(), action.copy()
    beyond[..., ::3], at_edge[..., ::3] = 1e6, 1.0
    beyond[..., 1::3], at_edge[..., 1::3] = -1e6, 0.0
    a, b = _step(clipped, beyond), _step(edge, at_edge)
    for key in a.keys():
        torch.testing.assert_close(a[key], b[key], rtol=0, atol=0, msg=key)


@backends_and_tasks
@pytest.mark.parametrize("extra", [1, -1])
def test_an_action_of_the_wrong_length_is_refused(backend, task, extra):
    env = _env(backend, task)
    *batch, d = _shape(env)
    expected, given = (*batch, d), (*batch, d + extra)
    message = f"action must have shape {expected}, got {given}"
    with pytest.raises(ValueError, match=re.escape(message)):
        _step(env, np.zeros(given))


@pytest.mark.parametrize("task", TASKS)
def test_the_batched_env_refuses_a_flat_action_it_used_to_reshape(task):
    env = _env("batched", task)
    n, d = _shape(env)
    with pytest.raises(ValueError, match=rf"must have shape \({n}, {d}\), "
                                         rf"got \({n * d},\)"):
        env.step_arrays(np.zeros(n * d))


def test_an_unknown_nonfinite_mode_is_refused():
    with pytest.raises(ValueError, match="nonfinite_actions must be one of"):
        make_env("trp", RewardConfig.named("shaped"), backend="batched",
                 nonfinite_actions="ignore")
    with pytest.raises(ValueError, match="nonfinite_actions must be one of"):
        make_env("trp", RewardConfig.named("shaped"), backend="composer",
                 nonfinite_actions="ignore")
