"""Simulator-free homeostat core: drive, nutrients, heat model, rewards (plain numpy)."""

from neural_homeostat.homeostasis.drive import drive, is_viable
from neural_homeostat.homeostasis.nutrients import NutrientModel
from neural_homeostat.homeostasis.rewards import (REWARDS, RewardConfig, control_cost,
                                                  roll_pitch, total_reward)

__all__ = ["drive", "is_viable", "NutrientModel", "REWARDS", "RewardConfig",
           "control_cost", "roll_pitch", "total_reward"]
