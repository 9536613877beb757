"""Training: Hydra configs, the PPO loop, logging, evaluation and checkpoints.

``train(cfg, run_dir)`` runs the loop of :mod:`neural_homeostat.training.loop` on a
config composed from ``conf/`` (``train.py`` at the repository root is the command
line). ``register_configs()`` stores the structured-config schemas Hydra validates
``conf/`` against.
"""

from neural_homeostat.training.checkpoint import CheckpointError
from neural_homeostat.training.config import ConfigError, TrainConfig, register_configs
from neural_homeostat.training.loop import TrainingInterrupted, train

__all__ = ["CheckpointError", "ConfigError", "TrainConfig", "TrainingInterrupted",
           "register_configs", "train"]
