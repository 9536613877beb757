"""Where metrics go: ``metrics.csv`` and TorchRL's loggers (CSV, TensorBoard, W&B).

``<run>/metrics.csv`` has one row per iteration and a fixed set of columns
(:func:`~neural_homeostat.training.metrics.columns`), NaN where a value does not exist;
it is what sweep reports read. TorchRL's :class:`~torchrl.record.loggers.CSVLogger`
always writes ``<run>/torchrl/scalars/<prefix>/<name>.csv`` too; TensorBoard events
(``<run>/tensorboard``) and a W&B run are optional.
"""

from __future__ import annotations

import csv
import math
import os
from pathlib import Path
from typing import Any, Mapping, Sequence

from torchrl.record.loggers import CSVLogger, Logger

from neural_homeostat.training.config import ConfigError

METRICS_FILE = "metrics.csv"


def _format(value: Any) -> str:
    if isinstance(value, float):
        return "nan" if math.isnan(value) else repr(value)
    return str(value)


class MetricsCSV:
    """``metrics.csv``: one row per iteration, the same columns in every row.

    Args:
      path: the file.
      columns: every column, in order.
      resume_from: on a resumed run, the last iteration its checkpoint holds: rows of
        later iterations (logged after that checkpoint, then lost) are dropped.
    """

    def __init__(self, path: str | os.PathLike, columns: Sequence[str],
                 resume_from: int | None = None) -> None:
        self.path = Path(path)
        self.columns = tuple(columns)
        rows: list[dict[str, str]] = []
        if resume_from is not None and self.path.is_file():
            with open(self.path, newline="") as f:
                reader = csv.DictReader(f)
                if tuple(reader.fieldnames or ()) != self.columns:
                    raise ConfigError(f"{self.path} has other columns than this run logs")
                rows = [r for r in reader if int(r["iteration"]) <= resume_from]
        self._file = open(self.path, "w", newline="")
        self._writer = csv.DictWriter(self._file, fieldnames=self.columns)
        self._writer.writeheader()
        self._writer.writerows(rows)
        self._file.flush()

    def write(self, row: Mapping[str, Any]) -> None:
        unknown = set(row) - set(self.columns)
        if unknown:
            raise KeyError(f"metrics not declared as columns: {sorted(unknown)}")
        self._writer.writerow({c: _format(row.get(c, math.nan)) for c in self.columns})
        self._file.flush()

    def close(self) -> None:
        self._file.close()


def make_loggers(run_dir: str | os.PathLike, name: str, tensorboard: bool, wandb: bool,
                 wandb_project: str, wandb_offline: bool) -> list[Logger]:
    """TorchRL loggers of a run: CSV always, TensorBoard and W&B when asked.

    Raises:
      ConfigError: TensorBoard or W&B was asked for but its package is missing.
    """
    run_dir = Path(run_dir)
    loggers: list[Logger] = [CSVLogger(exp_name="torchrl", log_dir=str(run_dir))]
    if tensorboard:
        try:
            import tensorboard as _tb  # noqa: F401
            from torchrl.record.loggers import TensorboardLogger
        except ImportError:
            raise ConfigError("logger.tensorboard=true needs the tensorboard package "
                              "(pip install tensorboard)") from None
        loggers.append(TensorboardLogger(exp_name="tensorboard", log_dir=str(run_dir)))
    if wandb:
        try:
            import wandb as _wandb  # noqa: F401
            from torchrl.record.loggers import WandbLogger
        except ImportError:
            raise ConfigError("logger.wandb=true needs the wandb package "
                              "(pip install wandb)") from None
        loggers.append(WandbLogger(exp_name=name, save_dir=str(run_dir),
                                   project=wandb_project, offline=wandb_offline))
    return loggers


class RunLogger:
    """Sends one iteration's metrics to ``metrics.csv`` and every TorchRL logger."""

    def __init__(self, run_dir: str | os.PathLike, columns: Sequence[str],
                 loggers: Sequence[Logger], resume_from: int | None = None) -> None:
        self.csv = MetricsCSV(Path(run_dir) / METRICS_FILE, columns, resume_from)
        self.loggers = list(loggers)

    def log_hparams(self, flat_config: Mapping[str, Any]) -> None:
        for logger in self.loggers:
            logger.log_hparams(dict(flat_config))

    def log(self, row: Mapping[str, Any]) -> None:
        """``row`` holds ``iteration``, ``frames`` and metric values (NaN: absent)."""
        self.csv.write(row)
        step = int(row["iteration"])
        for key, value in row.items():
            if "/" not in key or value is None or math.isnan(float(value)):
                continue
            for logger in self.loggers:
                logger.log_scalar(key, float(value), step=step)

    def close(self) -> None:
        self.csv.close()
        for logger in self.loggers:
            try:
                logger.close()
            except Exception:  # a logger that fails to close must not lose the run
                pass


__all__ = ["METRICS_FILE", "MetricsCSV", "RunLogger", "make_loggers"]
