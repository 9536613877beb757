"""The layout of a run directory: every name in it, written here once.

    <run>/
      config.yaml            CONFIG_FILE: the resolved config (a new run writes it first)
      metrics.csv            METRICS_FILE: a row per iteration (runs.metrics)
      summary.json           SUMMARY_FILE: the final evaluation
      checkpoints/last.pt    last_checkpoint(): rewritten every iteration (runs.checkpoint)
      checkpoints/iter_00010.pt  snapshot(): a copy every checkpoint.interval iterations
      torchrl/scalars/...    TORCHRL_DIR: TorchRL's CSV log
      tensorboard/, wandb/   the optional loggers' (WANDB_ID_FILE: the W&B run id)
      .lock                  LOCK_FILE: held while a run writes (runs.lock)
      .hydra/, train.log     HYDRA_OWN_FILES: what Hydra writes for the call
      resumed/<time>/        RESUMED_DIR: Hydra's files of each resuming call
"""

from __future__ import annotations

import os
from pathlib import Path

CONFIG_FILE = "config.yaml"
"""The resolved config, at the root of the run directory."""
HYDRA_CONFIG = ".hydra/config.yaml"
"""Hydra's copy of the composed config (what runs of old versions have instead)."""
METRICS_FILE = "metrics.csv"
"""One row per iteration; what the reports read."""
SUMMARY_FILE = "summary.json"
"""The final evaluation, written when the run ends."""
CHECKPOINTS = "checkpoints"
"""The folder of the checkpoints."""
LAST_CHECKPOINT = "last.pt"
"""The newest checkpoint's name in :data:`CHECKPOINTS`."""
LOCK_FILE = ".lock"
"""The lock of a run directory, at its root, while a run writes in it."""
TORCHRL_DIR = "torchrl"
"""TorchRL's CSV logger's folder (its ``exp_name``)."""
TENSORBOARD_DIR = "tensorboard"
"""TensorBoard's events (``logger.tensorboard=true``)."""
WANDB_ID_FILE = "wandb/run_id"
"""The run's W&B run id, relative to the run directory."""
RESUMED_DIR = "resumed"
"""Where Hydra's files of a resuming call go: ``<run>/resumed/<time>``."""
MULTIRUN_FILE = "multirun.yaml"
"""Hydra's record of a sweep, at the root of the sweep directory."""
HYDRA_OWN_FILES = frozenset({".hydra", "train.log", MULTIRUN_FILE})
"""What Hydra itself writes into a run or sweep directory before the job runs."""


def checkpoint_dir(run_dir: str | os.PathLike) -> Path:
    """``<run>/checkpoints``."""
    return Path(run_dir) / CHECKPOINTS


def last_checkpoint(run_dir: str | os.PathLike) -> Path:
    """``<run>/checkpoints/last.pt``."""
    return checkpoint_dir(run_dir) / LAST_CHECKPOINT


def snapshot(run_dir: str | os.PathLike, iteration: int) -> Path:
    """The copy of ``last.pt`` kept after ``iteration``: ``checkpoints/iter_00010.pt``."""
    return checkpoint_dir(run_dir) / f"iter_{iteration:05d}.pt"


__all__ = ["CHECKPOINTS", "CONFIG_FILE", "HYDRA_CONFIG", "HYDRA_OWN_FILES",
           "LAST_CHECKPOINT", "LOCK_FILE", "METRICS_FILE", "MULTIRUN_FILE", "RESUMED_DIR", "SUMMARY_FILE",
           "TENSORBOARD_DIR", "TORCHRL_DIR", "WANDB_ID_FILE", "checkpoint_dir",
           "last_checkpoint", "snapshot"]
