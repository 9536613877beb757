"""The agent: the Beta actor, the critic and the clip+KL PPO loss (SPEC 5)."""

from neural_homeostat.agents.beta import LOG_PROB_EPS, IndependentBeta
from neural_homeostat.agents.loss import (LOSS_KEYS, ClipKLPPOLoss, standardise_advantage,
                                          total_loss)
from neural_homeostat.agents.models import (ACTION_KEY, ALPHA_KEY, BETA_KEY, LOG_PROB_KEY,
                                            OBSERVATION_KEY, VALUE_KEY, BetaPolicyNet,
                                            make_actor, make_critic)

__all__ = ["LOG_PROB_EPS", "IndependentBeta", "LOSS_KEYS", "ClipKLPPOLoss",
           "standardise_advantage", "total_loss", "ACTION_KEY", "ALPHA_KEY", "BETA_KEY",
           "LOG_PROB_KEY", "OBSERVATION_KEY", "VALUE_KEY", "BetaPolicyNet", "make_actor",
           "make_critic"]
