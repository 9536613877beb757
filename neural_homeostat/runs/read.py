"""Reading training run directories back: what ``train.py`` wrote, no simulator needed.

A run directory holds ``config.yaml`` (or Hydra's ``.hydra/config.yaml``), the
resolved config; ``metrics.csv``, one row per iteration (columns:
:func:`neural_homeostat.training.metrics.columns`); and, once the run has finished,
``summary.json`` with the final evaluation's test episodes. A run still going, or one
that crashed, has no ``summary.json`` and is read up to its last logged iteration.
:mod:`neural_homeostat.experiments.sweep_report` and
:mod:`neural_homeostat.experiments.figures` both read runs through this module.
"""

from __future__ import annotations

import csv
import dataclasses
import json
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import pandas as pd
from omegaconf import OmegaConf

from neural_homeostat.runs.layout import (CHECKPOINTS, CONFIG_FILE, HYDRA_CONFIG, METRICS_FILE, SUMMARY_FILE,
                                          checkpoint_dir)

CONFIGS = (CONFIG_FILE, HYDRA_CONFIG)
"""Where a run's config is: its own, or (runs of old versions) Hydra's copy."""
FRAMES = "frames"
"""Column of ``metrics.csv``: environment steps collected so far (all environments)."""
LENGTH_COLUMNS = {"eval": "eval/length_mean", "train": "train/episode_length_mean"}
"""Average episode length of the test runs and of the training episodes, per iteration."""
DEATHS = "train/deaths_cumulative"
TIME_COLUMNS = ("train/time_collect_s", "train/time_update_s")
"""Columns of ``metrics.csv``: an iteration's seconds of collection and of update."""
HOURS = "hours"
"""Column of :func:`curves`: training hours so far (collection + update; the test runs
left out: they measure the policy, they do not train it)."""
NO_CLIMATE = "-"
"""The climate of a task that has none (TRP)."""
CURVE_COLUMNS = ("run", "group", "task", "reward", "seed", "iteration", "frames",
                 HOURS, "eval_length", "train_length", "deaths_cumulative")
"""Columns of :func:`curves`."""


@dataclasses.dataclass
class Run:
    """One run directory and what was read from it."""

    path: Path
    task: str
    reward: str
    seed: int
    iterations: int | None
    """Iterations the run was configured for."""
    metrics: pd.DataFrame
    """Rows of ``metrics.csv`` with a valid iteration, by increasing iteration."""
    complete: bool
    """The run wrote its ``summary.json`` (it finished)."""
    climate: str = NO_CLIMATE
    """``env.climate`` of the config (thermal), else ``-``."""
    eval_episodes: int | None = None
    """Test episodes per evaluation (``eval.episodes``)."""

    @property
    def last_iteration(self) -> int:
        return int(self.metrics["iteration"].iloc[-1])

    @property
    def finished(self) -> bool:
        """It logged every iteration it was configured for (with or without a summary)."""
        return self.complete or (self.iterations is not None
                                 and self.last_iteration >= self.iterations)

    @property
    def status(self) -> str:
        if self.complete:
            return "complete"
        if self.finished:
            return f"all {self.iterations} iterations, no {SUMMARY_FILE}"
        target = f" of {self.iterations}" if self.iterations else ""
        return f"partial ({self.last_iteration}{target} iterations)"

    @property
    def task_label(self) -> str:
        """The task, with its climate where that is not the default (random) one."""
        if self.climate in (NO_CLIMATE, "random"):
            return self.task
        return f"{self.task}-{self.climate}"

    def summary(self) -> dict[str, Any] | None:
        """``summary.json``, or None when the run has none (or it cannot be read)."""
        try:
            loaded = json.loads((self.path / SUMMARY_FILE).read_text())
        except (OSError, ValueError):
            return None
        return loaded if isinstance(loaded, dict) else None


def _is_run_dir(path: Path) -> bool:
    return ((path / METRICS_FILE).is_file() or checkpoint_dir(path).is_dir()
            or any((path / c).is_file() for c in CONFIGS))


def find_run_dirs(folder: Path) -> list[Path]:
    """Run directories at or below ``folder`` (not inside another run), sorted."""
    found: list[Path] = []
    for path in sorted([folder, *(p for p in folder.rglob("*") if p.is_dir())],
                       key=lambda p: (len(p.parts), str(p))):
        if any(parent in found for parent in path.parents) or path in found:
            continue
        if path.name in (".hydra", CHECKPOINTS) or not _is_run_dir(path):
            continue
        found.append(path)
    return sorted(found)


def _read_config(path: Path) -> dict[str, Any] | str | None:
    """The run's config; None if it has none; why, if it cannot be read."""
    for name in CONFIGS:
        if (path / name).is_file():
            try:
                loaded = OmegaConf.to_container(OmegaConf.load(path / name),
                                                resolve=False)
            except Exception as err:  # yaml's and OmegaConf's errors for a damaged file
                first = str(err).strip().splitlines()[0] if str(err).strip() else ""
                return (f"{name} cannot be read ({first or type(err).__name__}); "
                        f"resuming the run writes it again from its checkpoint")
            return loaded if isinstance(loaded, dict) else {}
    return None


def read_metrics(path: Path) -> pd.DataFrame:
    """``metrics.csv`` without damaged rows (a row torn by a run killed mid-write has
    fewer fields than the header), by increasing iteration."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows or "iteration" not in rows[0]:
        raise ValueError("no header with an iteration column")
    header = rows[0]
    whole = [r for r in rows[1:] if len(r) == len(header)]
    frame = pd.DataFrame(whole, columns=header).apply(pd.to_numeric, errors="coerce")
    frame = frame[frame["iteration"].notna()]
    return frame.drop_duplicates("iteration", keep="last").sort_values(
        "iteration").reset_index(drop=True)


def read_run(path: Path) -> Run | str:
    """The run at ``path``, or why it cannot be used."""
    config = _read_config(path)
    if config is None:
        return "no config.yaml or .hydra/config.yaml"
    if isinstance(config, str):
        return config
    if not (path / METRICS_FILE).is_file():
        return "no metrics.csv (crashed or stopped before its first iteration)"
    try:
        metrics = read_metrics(path / METRICS_FILE)
    except (ValueError, OSError, csv.Error) as err:
        return f"unreadable metrics.csv ({str(err).splitlines()[0] if str(err) else err})"
    if metrics.empty:
        return "metrics.csv has no complete row yet"
    try:
        task = str(config["env"]["name"])
        reward = str(config["reward"]["name"])
        seed = int(config.get("seed", 0))
    except (KeyError, TypeError, ValueError):
        return "its config names no env.name, reward.name or seed"
    iterations = config.get("iterations")
    episodes = (config.get("eval") or {}).get("episodes")
    return Run(path=path, task=task, reward=reward, seed=seed,
               iterations=int(iterations) if iterations is not None else None,
               metrics=metrics, complete=(path / SUMMARY_FILE).is_file(),
               climate=str(config["env"].get("climate", NO_CLIMATE)),
               eval_episodes=int(episodes) if episodes is not None else None)


def read_runs(folder: Path, bar: Any = None) -> tuple[list[Run], list[dict[str, str]]]:
    """Every run below ``folder`` and the directories left out, with the reason
    (``{"run": path, "reason": why}``); ``bar`` (a progress bar) counts the runs."""
    runs, skipped = [], []
    for path in find_run_dirs(folder):
        run = read_run(path)
        if isinstance(run, Run):
            runs.append(run)
        else:
            skipped.append({"run": str(path), "reason": run})
        if bar is not None:
            bar.update(1)
    return runs, skipped


def _column(frame: pd.DataFrame, column: str) -> Any:
    return frame[column] if column in frame.columns else np.nan


def training_hours(metrics: pd.DataFrame) -> pd.Series:
    """Per iteration of ``metrics``, the training hours so far: the cumulative sum of
    :data:`TIME_COLUMNS` over 3,600 (NaN at an iteration that logged neither, and
    everywhere when the run logged no times)."""
    if not all(c in metrics.columns for c in TIME_COLUMNS):
        return pd.Series(np.nan, index=metrics.index)
    seconds = metrics[list(TIME_COLUMNS)].astype(float).sum(axis=1, min_count=1)
    return seconds.cumsum() / 3600.0


def curves(runs: Sequence[Run], group_by_task: bool | None = None) -> pd.DataFrame:
    """Per run and logged iteration: frames, training hours (:func:`training_hours`),
    average test- and training-episode length and cumulative deaths (NaN where not
    logged), one row each.

    ``group`` is the reward, or ``task/reward`` when the runs cover several tasks
    (``group_by_task=None``) or when asked (``True``).
    """
    if group_by_task is None:
        group_by_task = len({r.task_label for r in runs}) > 1
    parts = []
    for r in runs:
        m = r.metrics
        parts.append(pd.DataFrame({
            "run": str(r.path),
            "group": f"{r.task_label}/{r.reward}" if group_by_task else r.reward,
            "task": r.task_label, "reward": r.reward, "seed": r.seed,
            "iteration": m["iteration"].astype(int), "frames": _column(m, FRAMES),
            HOURS: training_hours(m),
            "eval_length": _column(m, LENGTH_COLUMNS["eval"]),
            "train_length": _column(m, LENGTH_COLUMNS["train"]),
            "deaths_cumulative": _column(m, DEATHS)}))
    if not parts:
        return pd.DataFrame(columns=list(CURVE_COLUMNS))
    return pd.concat(parts, ignore_index=True)[list(CURVE_COLUMNS)]


__all__ = ["CONFIGS", "CURVE_COLUMNS", "DEATHS", "FRAMES", "HOURS", "LENGTH_COLUMNS",
           "METRICS_FILE", "NO_CLIMATE", "Run", "SUMMARY_FILE", "TIME_COLUMNS", "curves",
           "find_run_dirs", "read_metrics", "read_run", "read_runs", "training_hours"]
