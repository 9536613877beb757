"""Reward definitions (paper sections 2.1, 2.2; SPEC 4), batched and simulator-free.

Every reward is ``r_homeo + r_cost`` where ``r_homeo`` is chosen by name from
:data:`REWARDS` and ``r_cost = -beta2 (roll^2 + pitch^2) - beta3 ||u||^2`` (eq. 2).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable

import numpy as np

from neural_homeostat.homeostasis.drive import drive
from neural_homeostat.homeostasis.xp import array_namespace

HomeoReward = Callable[..., np.ndarray]
"""Signature: ``f(x_prev, x_next, eaten, died, beta1, bias) -> reward``, batched."""


def _shaped(x_prev, x_next, eaten, died, beta1, bias):
    del eaten, died, bias
    return beta1 * (drive(x_prev) - drive(x_next))


def _homeo(x_prev, x_next, eaten, died, beta1, bias):
    del x_next, eaten, died, bias
    return -beta1 * drive(x_prev)


def _biased(x_prev, x_next, eaten, died, beta1, bias):
    del x_next, eaten, died
    return beta1 * (-drive(x_prev) + bias)


def _cartpole(x_prev, x_next, eaten, died, beta1, bias):
    del x_next, eaten, bias
    del x_prev
    xp = array_namespace(died)
    return xp.where(xp.asarray(died, dtype=bool), -beta1, 0.0)


def _food(x_prev, x_next, eaten, died, beta1, bias):
    del x_next, died, bias
    del x_prev
    xp = array_namespace(eaten)
    return beta1 * xp.astype(xp.sum(eaten, axis=-1), xp.float64)


REWARDS: dict[str, HomeoReward] = {
    "shaped": _shaped,
    "homeo": _homeo,
    "biased": _biased,
    "cartpole": _cartpole,
    "food": _food,
}
"""Registry of homeostatic reward terms by configuration name."""


@dataclasses.dataclass(frozen=True)
class RewardConfig:
    """One reward definition and its scales. The defaults are the paper's ``shaped``
    reward (SPEC 4); :data:`PAPER_REWARDS` states how the other presets differ.

    Attributes:
      name: key of :data:`REWARDS`.
      beta1: scale of the homeostatic term.
      bias: the bias ``b`` of the ``biased`` reward (unused by the others).
      beta2: weight of the posture cost ``roll^2 + pitch^2`` (radians^2).
      beta3: weight of the control cost ``||u||^2`` over the motor actions.
      death_is_terminal: whether a learner should treat death as a terminal state
        (True) or as a reset the value target bootstraps through (False). The
        environment always ends the episode on death; this flag is for the learner.
    """

    name: str = "shaped"
    beta1: float = 100.0
    bias: float = 0.0
    beta2: float = 0.005
    beta3: float = 0.001
    death_is_terminal: bool = False

    def __post_init__(self) -> None:
        if self.name not in REWARDS:
            raise ValueError(
                f"unknown reward {self.name!r}; choose one of {sorted(REWARDS)}")
        for key in ("beta1", "bias", "beta2", "beta3"):
            if not math.isfinite(getattr(self, key)):
                raise ValueError(f"{key} must be finite, got {getattr(self, key)}")

    @classmethod
    def named(cls, name: str, **overrides) -> "RewardConfig":
        """The paper's settings of reward ``name`` (SPEC 4), with optional overrides."""
        if name not in PAPER_REWARDS:
            raise ValueError(
                f"unknown reward {name!r}; choose one of {sorted(PAPER_REWARDS)}")
        return dataclasses.replace(PAPER_REWARDS[name], **overrides)


def roll_pitch(quat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Roll and pitch, in radians, of unit quaternions ``(w, x, y, z)`` on the last axis."""
    xp = array_namespace(quat)
    q = xp.asarray(quat, dtype=xp.float64)
    norm = xp.sqrt((q * q).sum(axis=-1, keepdims=True))  # np.linalg.norm's own sum
    unit = q / xp.where(norm > 0, norm, 1.0)
    w, x, y, z = unit[..., 0], unit[..., 1], unit[..., 2], unit[..., 3]
    roll = xp.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = xp.asin(xp.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    return roll, pitch


def control_cost(quat: np.ndarray, motor_action: np.ndarray, beta2: float,
                 beta3: float) -> np.ndarray:
    """``r_cost`` of eq. 2: ``-beta2 (roll^2 + pitch^2) - beta3 ||u||^2``."""
    roll, pitch = roll_pitch(quat)
    xp = array_namespace(motor_action)
    u = xp.asarray(motor_action, dtype=xp.float64)
    return -beta2 * (roll * roll + pitch * pitch) - beta3 * (u * u).sum(axis=-1)


def total_reward(config: RewardConfig, x_prev: np.ndarray, x_next: np.ndarray,
                 eaten: np.ndarray, died: np.ndarray, quat: np.ndarray,
                 motor_action: np.ndarray) -> np.ndarray:
    """``r_homeo + r_cost`` (eq. 3) for a batch of transitions.

    Args:
      config: which reward and its scales.
      x_prev: interoception before the step, ``(..., k)``.
      x_next: interoception after the step (the value that decided death), ``(..., k)``.
      eaten: balls eaten this step per kind, ``(..., n_kinds)``.
      died: whether the step ended in death, ``(...)``.
      quat: torso orientation ``(w, x, y, z)`` after the step, ``(..., 4)``.
      motor_action: the motor commands applied, in [-1, 1], ``(..., n_motors)``.
    """
    homeo = REWARDS[config.name](x_prev, x_next, eaten, died, config.beta1, config.bias)
    return homeo + control_cost(quat, motor_action, config.beta2, config.beta3)


PAPER_REWARDS: dict[str, RewardConfig] = {
    "shaped": RewardConfig(),
    "homeo": RewardConfig("homeo", beta1=0.1),
    "biased": RewardConfig("biased", beta1=1.0, bias=0.1),
    "cartpole": RewardConfig("cartpole", beta1=100.0, death_is_terminal=True),
    "food": RewardConfig("food", beta1=1.0, death_is_terminal=True),
}
"""The paper's presets (SPEC 4), each what differs from :class:`RewardConfig`'s
defaults; they are the options of Hydra's ``reward`` group (``reward=homeo``)."""
