"""Time one PPO iteration exactly as ``train.py`` runs it (for ``neural_homeostat.diagnostics.bench``)."""

from __future__ import annotations

import csv
import tempfile
from pathlib import Path

from hydra import compose, initialize_config_dir

from neural_homeostat.runs.layout import METRICS_FILE

CONF = Path(__file__).resolve().parents[2] / "conf"
"""The repository's ``conf/`` (an editable install keeps it beside the package)."""


def compose_config(*overrides: str):
    """The config ``train.py`` would get with ``overrides``."""
    from neural_homeostat.training import register_configs
    if not CONF.is_dir():
        raise FileNotFoundError(f"no conf/ directory at {CONF}: install the package "
                                "editable from a clone (pip install -e .)")
    register_configs()
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return compose("config", overrides=list(overrides))


def time_one_iteration(task: str, frames: int, minibatch_size: int, epochs: int,
                       num_envs: int, workers: int, seed: int = 0,
                       extra: tuple[str, ...] = ()) -> dict:
    """Runs a one-iteration training and returns its collection and update seconds.

    Evaluation is cut to one 10-step episode so that it does not count. ``extra``
    adds overrides (e.g. ``env.backend=warp``, ``device=cuda``).
    """
    from neural_homeostat.training import train
    cfg = compose_config(
        "experiment=paper", f"env={task}", "iterations=1", f"seed={seed}",
        f"collector.frames_per_batch={frames}", f"collector.num_envs={num_envs}",
        f"collector.workers={workers}", f"agent.minibatch_size={minibatch_size}",
        f"agent.epochs={epochs}", "eval.episodes=1", "eval.max_steps=10",
        "progress=false", *extra)
    with tempfile.TemporaryDirectory() as run_dir:
        train(cfg, run_dir=run_dir)
        with open(Path(run_dir) / METRICS_FILE) as f:
            row = list(csv.DictReader(f))[-1]
    return {"frames": frames, "minibatch_size": minibatch_size, "epochs": epochs,
            "num_envs": num_envs, "workers": workers,
            "collect_s": float(row["train/time_collect_s"]),
            "update_s": float(row["train/time_update_s"])}
