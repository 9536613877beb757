"""The update's health metrics and its size controls (``agent.target_kl``,
``agent.lr_schedule=adaptive`` and ``adaptive_update``): measured once on the whole batch, stopping or steering
the update as SB3 and RSL-RL do, and resuming exactly."""

from __future__ import annotations


import pandas as pd
import pytest
import torch
from omegaconf import OmegaConf
from tensordict import TensorDict

from neural_homeostat.runs import checkpoint as ckpt
from neural_homeostat.training import factories
from neural_homeostat.training.config import ConfigError, validate
from neural_homeostat.training.metrics import UPDATE_KEYS, columns
from neural_homeostat.training.update import adapted_lr, ppo_update, update_health

OBS_DIM, ACT_DIM, ENVS, STEPS = 11, 3, 4, 64   # a batch of 256, minibatches of 64
TIMING = ("train/fps", "train/time_collect_s", "train/time_update_s")


def make_learner(agent) -> factories.Learner:
    torch.manual_seed(0)
    return factories.make_learner(agent, OBS_DIM, ACT_DIM, torch.device("cpu"), ENVS)


def collected(learner: factories.Learner) -> TensorDict:
    """A batch ``[ENVS, STEPS]`` as the collector leaves it, acted by ``learner``."""
    g = torch.Generator().manual_seed(1)
    obs = torch.randn(ENVS, STEPS, OBS_DIM, generator=g)
    with torch.no_grad():
        td = learner.actor(TensorDict({"observation": obs}, [ENVS, STEPS]))
    done = torch.zeros(ENVS, STEPS, 1, dtype=torch.bool)
    return TensorDict({
        "observation": obs, "action": td["action"],
        "action_log_prob": td["action_log_prob"],
        "next": {"observation": torch.randn(ENVS, STEPS, OBS_DIM, generator=g),
                 "reward": torch.randn(ENVS, STEPS, 1, generator=g),
                 "done": done, "terminated": done.clone(), "truncated": done.clone()},
    }, [ENVS, STEPS])


@pytest.fixture
def agent(compose_config):
    return compose_config("agent.minibatch_size=64", "agent.epochs=4",
                          "agent.head_gain=1.0").agent


def with_(agent, **values):
    agent = agent.copy()
    OmegaConf.set_struct(agent, False)
    agent.update(values)
    return agent


def test_every_update_metric_is_a_metrics_csv_column():
    assert set(UPDATE_KEYS) <= set(columns(("blue", "red")))


def test_the_update_kl_is_zero_before_any_step_and_positive_after_the_update(agent):
    learner = make_learner(agent)
    batch = collected(learner)
    learner.gae(batch)
    flat = batch.reshape(-1)
    before = update_health(flat, learner, agent)
    assert before["update/kl"] == 0.0 and before["update/clip_fraction"] == 0.0
    out = ppo_update(collected(learner), learner, agent)
    assert out["update/kl"] > 1e-4
    assert out["update/steps"] == 16 and out["update/epochs"] == 4


def test_the_update_kl_is_the_batchs_mean_of_rho_minus_one_minus_log_rho(agent):
    learner = make_learner(agent)
    batch = collected(learner)
    ppo_update(batch, learner, agent)
    flat = batch.reshape(-1)
    with torch.no_grad():
        new = learner.actor.get_dist(flat).log_prob(flat["action"])
    log_rho = new - flat["action_log_prob"]
    want = float((log_rho.exp() - 1 - log_rho).mean())
    got = update_health(flat, learner, agent)
    assert got["update/kl"] == pytest.approx(want, rel=1e-5)
    clipped = float(((log_rho.exp() - 1).abs() > agent.clip_epsilon).float().mean())
    assert got["update/clip_fraction"] == pytest.approx(clipped)


def test_the_concentration_and_std_are_the_beta_policys(agent):
    learner = make_learner(agent)
    flat = collected(learner).reshape(-1)
    flat["value_target"] = torch.randn(flat.numel(), 1)
    with torch.no_grad():
        dist = learner.actor.get_dist(flat)
    a, b = dist.alpha, dist.beta
    got = update_health(flat, learner, agent)
    assert got["update/concentration"] == pytest.approx(float((a + b).mean()), rel=1e-5)
    var = a * b / ((a + b) ** 2 * (a + b + 1))
    assert got["update/action_std"] == pytest.approx(float(var.sqrt().mean()), rel=1e-5)


def test_a_target_kl_stops_the_epochs_at_the_first_minibatch_past_1_5_times_it(agent):
    learner = make_learner(agent)
    out = ppo_update(collected(learner), learner, with_(agent, target_kl=1e-9))
    # The first minibatch is measured before any step (KL 0) and stepped; the second
    # sees the moved policy and stops the update without its step.
    assert out["update/steps"] == 1 and out["update/epochs"] == 1


def test_the_kl_that_stops_an_adaptive_update_lowers_its_rate_too(agent):
    # First minibatch: KL 0, the rate rises x1.5 and steps; the second is past the
    # target and stops the update, and its KL (past twice the desired) divides the
    # rate again, so the next update does not start from the raised rate.
    learner = make_learner(agent)
    a = with_(agent, lr_schedule="adaptive", target_kl=1e-9, desired_kl=1e-9,
              adaptive_lr_factor=1.5)
    out = ppo_update(collected(learner), learner, a)
    assert out["update/steps"] == 1
    assert out["update/lr_peak"] == pytest.approx(1.5 * agent.lr)
    assert learner.lr == pytest.approx(agent.lr) and out["update/lr_end"] == learner.lr


def test_without_a_target_kl_every_minibatch_of_every_epoch_steps(agent):
    learner = make_learner(agent)
    out = ppo_update(collected(learner), learner, with_(agent, target_kl=None))
    assert out["update/steps"] == 16


def test_the_adaptive_rate_falls_above_twice_the_desired_kl_and_rises_below_half(agent):
    a = with_(agent, desired_kl=0.01, adaptive_lr_factor=1.5, adaptive_lr_min=1e-5,
              adaptive_lr_max=1e-2)
    assert adapted_lr(3e-4, 0.03, a) == pytest.approx(2e-4)
    assert adapted_lr(3e-4, 0.001, a) == pytest.approx(4.5e-4)
    assert adapted_lr(3e-4, 0.01, a) == 3e-4
    assert adapted_lr(1e-5, 1.0, a) == 1e-5 and adapted_lr(1e-2, 0.0, a) == 1e-2


def test_an_adaptive_update_moves_the_optimisers_rate_and_a_linear_one_does_not(agent):
    learner = make_learner(agent)
    ppo_update(collected(learner), learner, agent)
    assert learner.lr == agent.lr
    out = ppo_update(collected(learner), learner, with_(agent, lr_schedule="adaptive"))
    assert learner.lr != agent.lr and out["update/lr_end"] == learner.lr
    assert learner.optimizer.state_dict()["param_groups"][0]["lr"] == learner.lr


def test_lr_peak_is_the_top_of_the_adaptive_ramp_and_the_rate_of_a_fixed_one(agent):
    learner = make_learner(agent)
    out = ppo_update(collected(learner), learner, agent)
    assert out["update/lr_peak"] == out["update/lr_end"] == agent.lr
    # From the floor, a KL far below the desired one raises the rate every step.
    a = with_(agent, lr_schedule="adaptive", desired_kl=1.0, adaptive_lr_min=1e-5,
              adaptive_lr_max=1e-2, adaptive_lr_factor=1.5)
    learner = make_learner(a)
    learner.set_lr(1e-5)
    out = ppo_update(collected(learner), learner, a)
    assert out["update/lr_peak"] == learner.lr == pytest.approx(
        min(1e-5 * 1.5 ** out["update/steps"], 1e-2))
    # A tiny desired KL: the first step (KL 0) raises the rate, every later one (the
    # policy has moved) lowers it, so the peak is the first step's and the end below.
    a = with_(a, desired_kl=1e-12)
    learner = make_learner(a)
    out = ppo_update(collected(learner), learner, a)
    assert out["update/lr_peak"] == pytest.approx(a.lr * 1.5)
    assert out["update/lr_end"] < out["update/lr_peak"]


def test_an_update_adaptive_rate_is_one_rate_an_update_adapted_to_its_whole_kl(agent):
    # adaptive_update: every step takes the update's starting rate (no ramp), and only
    # after the last one is the rate adapted, to the whole update's KL.
    for desired, factor in ((1e-12, 1 / 1.5), (1.0, 1.5)):
        a = with_(agent, lr_schedule="adaptive_update", desired_kl=desired,
                  adaptive_lr_factor=1.5)
        learner = make_learner(a)
        out = ppo_update(collected(learner), learner, a)
        assert out["update/steps"] == 16
        assert out["update/lr_peak"] == a.lr
        assert learner.lr == out["update/lr_end"] == pytest.approx(a.lr * factor)
        assert out["update/lr_end"] == adapted_lr(a.lr, out["update/kl"], a)
    # A KL inside [desired / 2, 2 desired] leaves the rate where it is.
    a = with_(agent, lr_schedule="adaptive_update", desired_kl=out["update/kl"])
    learner = make_learner(a)
    out = ppo_update(collected(learner), learner, a)
    assert learner.lr == a.lr


def test_adamw_decays_the_weights_it_was_asked_to(agent):
    learner = make_learner(with_(agent, optimizer="adamw", weight_decay=1e-2))
    assert isinstance(learner.optimizer, torch.optim.AdamW)
    assert learner.optimizer.param_groups[0]["weight_decay"] == 1e-2
    assert type(make_learner(agent).optimizer) is torch.optim.Adam


@pytest.mark.parametrize("override, message", [
    ("agent.target_kl=0", "agent.target_kl must be > 0"),
    ("agent.desired_kl=-1", "agent.desired_kl must be > 0"),
    ("agent.adaptive_lr_factor=1.0", "agent.adaptive_lr_factor must be > 1"),
    ("agent.weight_decay=0.1", "needs agent.optimizer=adamw"),
    ("agent.weight_decay=-0.1", "agent.weight_decay must be >= 0"),
])
def test_a_bad_control_value_is_refused_naming_its_key(compose_config, override, message):
    with pytest.raises(ConfigError, match=message):
        validate(compose_config(override))


@pytest.mark.parametrize("schedule", ["adaptive", "adaptive_update"])
def test_an_adaptive_rate_outside_its_bounds_is_refused(compose_config, schedule):
    with pytest.raises(ConfigError, match=f"agent.lr .* must lie in .*={schedule}$"):
        validate(compose_config(f"agent.lr_schedule={schedule}", "agent.lr=0.1"))


@pytest.mark.parametrize("controls", [
    ("agent.lr_schedule=adaptive", "agent.desired_kl=0.001"),
    ("agent.lr_schedule=adaptive_update", "agent.desired_kl=0.000001"),
    ("agent.target_kl=0.00001",),
])
def test_a_resumed_run_with_a_control_repeats_an_uninterrupted_one_exactly(
        straight_and_resumed, controls):
    straight_dir, resumed_dir = straight_and_resumed("iterations=3", "agent.epochs=4",
                                                     *controls)
    a = ckpt.load(straight_dir / "checkpoints" / "last.pt")
    b = ckpt.load(resumed_dir / "checkpoints" / "last.pt")
    assert a["optimizer"]["param_groups"][0]["lr"] == b["optimizer"]["param_groups"][0]["lr"]
    for net in ("actor", "critic"):
        assert all(torch.equal(a[net][k], b[net][k]) for k in a[net]), net
    straight = pd.read_csv(straight_dir / "metrics.csv").drop(columns=list(TIMING))
    resumed = pd.read_csv(resumed_dir / "metrics.csv").drop(columns=list(TIMING))
    pd.testing.assert_frame_equal(straight, resumed)
    lrs = straight["train/lr"].tolist()
    if controls[0].startswith("agent.lr_schedule="):
        assert len(set(lrs)) == 3  # the rate moved from iteration to iteration
    else:
        assert (straight["update/steps"] < 8).any()  # 8 = 4 epochs x 2 minibatches
