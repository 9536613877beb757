"""The fast collector returns torchrl's Collector's batches, value for value."""

import pytest
import torch
from tensordict import TensorDict
from torchrl.collectors import Collector
from torchrl.envs.utils import ExplorationType

from neural_homeostat.agents import make_actor
from neural_homeostat.envs.factory import make_env
from neural_homeostat.homeostasis.rewards import RewardConfig
from neural_homeostat.training import factories
from neural_homeostat.training.collector import BatchCollector
from neural_homeostat.training.config import ConfigError, validate
from neural_homeostat.training.metrics import batch_episodes

# Balls 2 m away, eaten within 1.95 m, fast hunger: meals, respawns and deaths early.
BUSY_TRP = dict(lattice_extent=2.0, n_blue=3, n_red=2, eat_radius=1.95,
                nutrient_decay=0.01)


def _batches(kind, task, reward, overrides, cap, n_envs=3, frames=300, count=2,
             physics_threads=1, exploration=ExplorationType.RANDOM, plain=False):
    env = make_env(task, RewardConfig.named(reward), num_envs=n_envs, seed=11,
                   max_episode_steps=cap, task_overrides=overrides,
                   physics_threads=physics_threads)
    torch.manual_seed(0)
    actor = make_actor(env.observation_spec["observation"].shape[-1],
                       env.action_spec.shape[-1])
    if kind == "fast":
        collector = BatchCollector(env, actor, frames, exploration_type=exploration)
        if plain:  # the general path: module call, distribution object, torch writes
            collector._forward = collector._net
            collector._fused_beta = collector._numpy_writes = False
    else:
        collector = Collector(env, actor, frames_per_batch=frames, total_frames=-1,
                              env_device="cpu", policy_device="cpu",
                              storing_device="cpu", exploration_type=exploration,
                              split_trajs=False, auto_register_policy_transforms=False)
    collector.set_seed(5)
    collector.reset()
    torch.manual_seed(1)
    out = [collector.next().clone() for _ in range(count)]
    collector.shutdown()
    return out


def _assert_same(fast, reference):
    assert set(fast.keys(True, True)) == set(reference.keys(True, True))
    assert fast.batch_size == reference.batch_size
    for key in reference.keys(True, True):
        a, b = fast[key], reference[key]
        assert a.dtype == b.dtype and a.shape == b.shape, key
        assert torch.equal(a, b), key


@pytest.mark.parametrize("task, reward, overrides, cap", [
    ("trp", "shaped", BUSY_TRP, None),       # deaths (truncations) and meals
    ("trp", "cartpole", BUSY_TRP, 40),       # terminal deaths and caps
    ("thermal", "shaped", {}, 35),
])
def test_fast_batches_equal_torchrls_collector(task, reward, overrides, cap):
    fast = _batches("fast", task, reward, overrides, cap)
    reference = _batches("torchrl", task, reward, overrides, cap)
    ends = sum(int(b["next", "done"].sum()) for b in reference)
    assert ends >= 3  # the comparison covered resets
    if task == "trp":
        assert sum(int(b["next", "eaten"].sum()) for b in reference) > 0
    for a, b in zip(fast, reference):
        _assert_same(a, b)


def test_physics_threads_do_not_change_the_batch():
    one = _batches("fast", "trp", "shaped", BUSY_TRP, 50, n_envs=4, frames=200, count=1)
    two = _batches("fast", "trp", "shaped", BUSY_TRP, 50, n_envs=4, frames=200, count=1,
                   physics_threads=2)
    _assert_same(two[0], one[0])


def test_the_fast_paths_give_the_general_paths_batches():
    fast = _batches("fast", "thermal", "shaped", {}, 30, frames=150)
    plain = _batches("fast", "thermal", "shaped", {}, 30, frames=150, plain=True)
    for a, b in zip(fast, plain):
        _assert_same(a, b)


def test_deterministic_collection_takes_the_mean_action():
    batch = _batches("fast", "trp", "shaped", BUSY_TRP, None, frames=30, count=1,
                     exploration=ExplorationType.DETERMINISTIC)[0]
    mean = batch["alpha"] / (batch["alpha"] + batch["beta"])
    assert torch.allclose(batch["action"], mean)


def test_trajectory_ids_change_exactly_where_an_episode_ended():
    batch = _batches("fast", "trp", "shaped", BUSY_TRP, 20, count=1)[0]
    ids, done = batch["collector", "traj_ids"], batch["next", "done"][..., 0]
    changed = ids[:, 1:] != ids[:, :-1]
    assert torch.equal(changed, done[:, :-1])
    assert ids.unique().numel() == 3 + int(done[:, :-1].sum())


def test_the_fast_collector_refuses_what_it_cannot_step():
    env = make_env("trp", RewardConfig.named("shaped"), num_envs=2, backend="composer")
    actor = make_actor(69, 8)
    with pytest.raises(ValueError, match="collector.backend=torchrl"):
        BatchCollector(env, actor, 10)
    env.close(raise_if_closed=False)
    env = make_env("trp", RewardConfig.named("shaped"), num_envs=2)
    with pytest.raises(AssertionError, match="multiple of num_envs"):
        BatchCollector(env, actor, 11)  # the config's rule (validate), asserted here
    env.close()


def test_training_builds_the_fast_collector_by_default(compose_config):
    cfg = compose_config()
    validate(cfg)
    env_fn = factories.env_maker(cfg)
    obs_dim, act_dim = factories.env_sizes(env_fn)
    actor, _ = factories.make_models(cfg.agent, obs_dim, act_dim, torch.device("cpu"))
    collector = factories.make_collector(cfg.collector, env_fn, actor,
                                         torch.device("cpu"), 0)
    assert isinstance(collector, BatchCollector)
    batch = collector.next()
    assert batch.numel() == cfg.collector.frames_per_batch
    collector.shutdown()
    cfg.collector.backend = "torchrl"
    collector = factories.make_collector(cfg.collector, env_fn, actor,
                                         torch.device("cpu"), 0)
    assert isinstance(collector, Collector)
    collector.shutdown()


def test_the_fast_backend_with_workers_is_a_config_error(compose_config):
    with pytest.raises(ConfigError, match="collector.backend=torchrl"):
        validate(compose_config("collector.workers=2"))


@pytest.mark.parametrize("overrides", [(), ("env.backend=composer",
                                            "collector.backend=torchrl")])
def test_the_training_env_counts_a_nonfinite_action_as_a_physics_error(
        compose_config, overrides):
    cfg = compose_config(*overrides)
    env = factories.env_maker(cfg)(2, 0, None)
    env.reset()
    action = torch.full((2, env.action_spec.shape[-1]), 0.5)
    action[1, 0] = float("nan")
    batch = env.step(TensorDict({"action": action}, batch_size=[2]))
    env.close()
    nxt = batch["next"]
    assert nxt["physics_error"][:, 0].tolist() == [False, True]
    assert torch.isfinite(nxt["reward"]).all() and nxt["reward"][1, 0] == 0.0
    episodes = batch_episodes(batch, cap=None, bound=1.0)
    assert episodes.physics_errors == 1 and episodes.deaths == 0


def test_a_policy_gone_nan_shows_as_physics_errors_not_as_nan_in_the_batch(
        compose_config):
    cfg = compose_config()
    env_fn = factories.env_maker(cfg)
    obs_dim, act_dim = factories.env_sizes(env_fn)
    actor, _ = factories.make_models(cfg.agent, obs_dim, act_dim, torch.device("cpu"))
    with torch.no_grad():
        for p in actor.parameters():
            p.fill_(float("nan"))
    # The mean of a NaN Beta is NaN (torch samples a NaN Beta as 0.5).
    collector = BatchCollector(env_fn(2, 0, None), actor, 10,
                               exploration_type=ExplorationType.DETERMINISTIC)
    batch = collector.next()
    collector.shutdown()
    assert batch["action"].isnan().all()
    nxt = batch["next"]
    for key in ("observation", "interoception", "reward"):
        assert torch.isfinite(nxt[key]).all(), key
    episodes = batch_episodes(batch, cap=None, bound=1.0)
    assert episodes.physics_errors == 10 and episodes.deaths == 0
