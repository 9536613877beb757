"""The GPU path never waits for the device inside a batch: the fast collector over
the warp env (on warp's CPU device) makes no call that would read the device back to
the host per step (``if t.any()``, ``int(t)``, ``.item()``, ``.cpu()``, a boolean-mask
index, a tensor built from host data; see
:mod:`neural_homeostat.diagnostics.host_syncs`), only a constant number per batch."""

from __future__ import annotations

import logging

import pytest
import torch

pytest.importorskip("mujoco_warp", reason="MuJoCo Warp is not installed: "
                    'pip install -e ".[gpu]"')

from neural_homeostat.agents import make_actor  # noqa: E402
from neural_homeostat.diagnostics.host_syncs import HostSyncs  # noqa: E402
from neural_homeostat.envs.factory import make_env  # noqa: E402
from neural_homeostat.homeostasis.rewards import RewardConfig  # noqa: E402
from neural_homeostat.training.collector import BatchCollector  # noqa: E402

# Balls within reach and fast hunger: meals, respawns and deaths within a batch.
BUSY_TRP = dict(lattice_extent=2.0, n_blue=3, n_red=2, eat_radius=1.95,
                nutrient_decay=0.05)
N, STEPS = 4, 24
PER_BATCH = 1
"""Host reads a batch may make: the one check of its actions (ActionGate.check)."""


@pytest.fixture(scope="module")
def collector():
    env = make_env("trp", RewardConfig.named("cartpole"), num_envs=N, seed=1,
                   max_episode_steps=5, backend="warp", device="cpu",
                   task_overrides=BUSY_TRP)
    torch.manual_seed(0)
    actor = make_actor(env.observation_spec["observation"].shape[-1],
                       env.action_spec.shape[-1])
    return BatchCollector(env, actor, N * STEPS)


def test_a_batch_reads_the_device_a_constant_number_of_times_not_per_step(collector):
    collector.next()  # the first batch compiles warp's kernels
    with HostSyncs() as syncs:
        batch = collector.next()
    assert len(syncs) <= PER_BATCH, (
        f"{len(syncs)} host synchronisations in {STEPS} steps "
        f"({len(syncs) / STEPS:.2f} per step):\n{syncs.summary()}")
    # the batch is still right: resets happened (cap 5) and trajectory ids are new
    # and unique per episode, in env order
    done = batch["next", "done"][..., 0]
    assert done.sum() >= N * (STEPS // 5)
    ids = batch["collector", "traj_ids"]
    starts = torch.cat([torch.ones(N, 1, dtype=torch.bool), done[:, :-1]], dim=1)
    fresh = ids[starts]  # one id per episode in the batch, each new
    assert len(set(fresh.tolist())) == len(fresh)
    assert (ids[:, 1:] - ids[:, :-1] >= 0).all()
    for t in range(1, STEPS):  # per step, the new ids grow with the env index
        new = ids[:, t][done[:, t - 1]]
        assert (new[1:] > new[:-1]).all()


def test_a_nonfinite_action_still_raises_once_per_batch_naming_it(collector):
    real = collector._act

    def poisoned(obs):
        action, env_action, *rest = real(obs)
        env_action = env_action.clone()
        env_action[2, 5] = float("nan")
        return (action, env_action, *rest)

    collector._act = poisoned
    try:
        with pytest.raises(ValueError, match=r"NaN or infinite values \(environment 2: "
                                             r"elements \[5\]\)"):
            collector.next()
    finally:
        collector._act = real
    collector.next()  # the next clean batch passes


def test_in_physics_error_mode_the_warning_is_logged_once(collector, caplog):
    collector._base._gate.nonfinite = "physics_error"
    real = collector._act

    def poisoned(obs):
        action, env_action, *rest = real(obs)
        env_action = env_action.clone()
        env_action[1, 0] = float("inf")
        return (action, env_action, *rest)

    collector._act = poisoned
    try:
        with caplog.at_level(logging.WARNING, logger="neural_homeostat"):
            batch = collector.next()
            collector.next()
    finally:
        collector._act = real
        collector._base._gate.nonfinite = "raise"
    messages = [r.getMessage() for r in caplog.records]
    assert len(messages) == 1 and "environment 1: elements [0]" in messages[0]
    assert batch["next", "physics_error"][1].all()
    assert not batch["next", "physics_error"][0].any()
