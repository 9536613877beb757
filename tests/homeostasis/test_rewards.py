"""Reward definitions of SPEC 4 against values computed by hand."""

from __future__ import annotations

import numpy as np
import pytest

from neural_homeostat.homeostasis.rewards import (REWARDS, RewardConfig, control_cost,
                                                  roll_pitch, total_reward)

# One known transition: x_t = (0.3, -0.2), one blue ball eaten, so
# x_{t+1} = (0.3 - 0.00015 + 0.1, -0.2 - 0.00015) = (0.39985, -0.20015).
X_PREV = np.array([0.3, -0.2])
X_NEXT = np.array([0.39985, -0.20015])
EATEN = np.array([1, 0])
# D(x_t) = 0.09 + 0.04 = 0.13; D(x_{t+1}) = 0.1598800225 + 0.0400600225 = 0.199940045.
UPRIGHT = np.array([1.0, 0.0, 0.0, 0.0])
# A torso rolled by 0.2 rad about x: q = (cos 0.1, sin 0.1, 0, 0).
ROLLED = np.array([np.cos(0.1), np.sin(0.1), 0.0, 0.0])
ACTION = np.array([0.5, -1.0, 0.0, 0.0, 0.0, 0.0, 0.2, 0.0])  # ||u||^2 = 1.29
# r_cost = -0.005 * 0.2^2 - 0.001 * 1.29 = -0.0002 - 0.00129.
COST = -0.00149

HOMEO_BY_HAND = {
    # name: (r_homeo alive, r_homeo at death)
    "shaped": (100.0 * (0.13 - 0.199940045),) * 2,
    "homeo": (-0.1 * 0.13,) * 2,
    "biased": (1.0 * (-0.13 + 0.1),) * 2,
    "cartpole": (0.0, -100.0),
    "food": (1.0,) * 2,
}


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw])


def axis_quat(axis: int, angle: float) -> np.ndarray:
    q = np.zeros(4)
    q[0] = np.cos(angle / 2)
    q[1 + axis] = np.sin(angle / 2)
    return q


def test_every_reward_of_the_spec_is_registered():
    assert set(REWARDS) == {"shaped", "homeo", "biased", "cartpole", "food"}


@pytest.mark.parametrize("died", [False, True], ids=["alive", "died"])
@pytest.mark.parametrize("name", sorted(HOMEO_BY_HAND))
def test_each_reward_matches_the_hand_computed_value_of_a_known_transition(name, died):
    config = RewardConfig.named(name)
    reward = total_reward(config, X_PREV, X_NEXT, EATEN, np.array(died), ROLLED, ACTION)
    assert float(reward) == pytest.approx(HOMEO_BY_HAND[name][died] + COST, abs=1e-12)


@pytest.mark.parametrize("name, beta1, bias, terminal", [
    ("shaped", 100.0, None, False),
    ("homeo", 0.1, None, False),
    ("biased", 1.0, 0.1, False),
    ("cartpole", 100.0, None, True),
    ("food", 1.0, None, True),
])
def test_named_rewards_carry_the_specs_scales_and_death_semantics(name, beta1, bias,
                                                                  terminal):
    config = RewardConfig.named(name)
    assert config.name == name
    assert config.beta1 == beta1
    if bias is not None:
        assert config.bias == bias
    assert config.death_is_terminal is terminal
    assert config.beta2 == 0.005
    assert config.beta3 == 0.001


def test_named_rewards_accept_overrides_without_changing_the_paper_settings():
    config = RewardConfig.named("biased", beta1=10.0, bias=1.0)
    assert (config.beta1, config.bias) == (10.0, 1.0)
    assert RewardConfig.named("biased").beta1 == 1.0


def test_the_biased_reward_is_positive_near_the_setpoint():
    config = RewardConfig.named("biased")
    x = np.array([0.1, 0.1])  # D = 0.02 < b = 0.1
    reward = total_reward(config, x, x, np.zeros(2), np.array(False), UPRIGHT,
                          np.zeros(8))
    assert float(reward) == pytest.approx(0.08)


def test_the_food_reward_counts_every_ball_eaten_in_the_step():
    config = RewardConfig.named("food", beta1=2.0)
    reward = total_reward(config, X_PREV, X_NEXT, np.array([2, 1]), np.array(False),
                          UPRIGHT, np.zeros(8))
    assert float(reward) == pytest.approx(6.0)


@pytest.mark.parametrize("name", ["shaped", "homeo", "biased"])
def test_rewards_are_batched_over_a_leading_axis(name):
    config = RewardConfig.named(name)
    x_prev = np.stack([X_PREV, np.zeros(2)])
    x_next = np.stack([X_NEXT, np.zeros(2)])
    reward = total_reward(config, x_prev, x_next, np.stack([EATEN, EATEN]),
                          np.array([False, False]), np.stack([ROLLED, UPRIGHT]),
                          np.stack([ACTION, np.zeros(8)]))
    assert reward.shape == (2,)
    assert reward[0] == pytest.approx(HOMEO_BY_HAND[name][0] + COST)


@pytest.mark.parametrize("quat, roll, pitch", [
    (UPRIGHT, 0.0, 0.0),
    (axis_quat(0, 0.2), 0.2, 0.0),
    (axis_quat(1, -0.3), 0.0, -0.3),
    (axis_quat(2, 2.0), 0.0, 0.0),  # yaw alone is neither roll nor pitch
    # z-y-x Euler angles: q = q_z(1.0) q_y(0.3) q_x(-0.4).
    (quat_mul(quat_mul(axis_quat(2, 1.0), axis_quat(1, 0.3)), axis_quat(0, -0.4)),
     -0.4, 0.3),
], ids=["upright", "roll", "pitch", "yaw", "combined"])
def test_roll_and_pitch_are_read_from_the_torso_quaternion(quat, roll, pitch):
    got_roll, got_pitch = roll_pitch(quat)
    assert float(got_roll) == pytest.approx(roll, abs=1e-12)
    assert float(got_pitch) == pytest.approx(pitch, abs=1e-12)


def test_roll_and_pitch_ignore_the_quaternion_norm():
    roll, pitch = roll_pitch(3.0 * axis_quat(0, 0.2))
    assert (float(roll), float(pitch)) == pytest.approx((0.2, 0.0))


def test_control_cost_weighs_posture_and_effort_with_beta2_and_beta3():
    quat = quat_mul(axis_quat(1, 0.3), axis_quat(0, 0.2))  # pitch 0.3, roll 0.2
    # -0.005 (0.04 + 0.09) - 0.001 * 1.29 = -0.00065 - 0.00129
    assert float(control_cost(quat, ACTION, 0.005, 0.001)) == pytest.approx(-0.00194)


def test_control_cost_is_zero_upright_and_at_rest():
    assert float(control_cost(UPRIGHT, np.zeros(8), 0.005, 0.001)) == 0.0


@pytest.mark.parametrize("make", [
    lambda: RewardConfig("nope"),
    lambda: RewardConfig.named("nope"),
], ids=["constructor", "named"])
def test_an_unknown_reward_name_is_refused_with_the_choices(make):
    with pytest.raises(ValueError, match=r"unknown reward 'nope'.*shaped"):
        make()
