"""Training: Hydra configs, the PPO loop, logging, evaluation and checkpoints.

``train(cfg, run_dir)`` runs the loop of :mod:`neural_homeostat.training.loop` on a
config composed from ``conf/`` (``train.py`` at the repository root is the command
line). ``register_configs()`` stores the structured configs Hydra composes
``conf/`` with. The names below are the package's public API, what the bench and
the experiments use; the modules behind them are its internals.
"""

from neural_homeostat.runs.checkpoint import LAST as LAST_CHECKPOINT
from neural_homeostat.runs.checkpoint import CheckpointError, checkpoint_dir
from neural_homeostat.runs.checkpoint import load as load_checkpoint
from neural_homeostat.runs.files import RunDirError
from neural_homeostat.runs.policy_file import read_policy_file, write_policy_file
from neural_homeostat.training.config import (ENV_SCHEMAS, ConfigError, RewardSchema,
                                              TrainConfig, register_configs,
                                              reward_config, task_config)
from neural_homeostat.training.evaluate import EvalResult
from neural_homeostat.training.evaluate import evaluate as run_episodes
from neural_homeostat.training.factories import (Learner, env_maker, env_sizes,
                                                 make_collector, make_learner,
                                                 make_models)
from neural_homeostat.training.loop import train
from neural_homeostat.training.policy import ACTOR, policy_sizes, read_policy
from neural_homeostat.training.runtime import TrainingInterrupted, torch_threads
from neural_homeostat.training.update import ppo_update

__all__ = ["ACTOR", "CheckpointError", "ConfigError", "ENV_SCHEMAS", "EvalResult",
           "LAST_CHECKPOINT",
           "Learner", "RewardSchema", "RunDirError", "TrainConfig", "TrainingInterrupted",
           "checkpoint_dir", "env_maker", "env_sizes",
           "load_checkpoint", "make_collector", "make_learner", "make_models",
           "policy_sizes", "ppo_update", "read_policy", "read_policy_file", "write_policy_file", "register_configs", "run_episodes",
           "reward_config", "task_config", "torch_threads",
           "train"]
