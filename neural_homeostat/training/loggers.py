"""Where metrics go: ``metrics.csv`` and TorchRL's loggers (CSV, TensorBoard, W&B).

``<run>/metrics.csv`` has one row per iteration and a fixed set of columns
(:func:`~neural_homeostat.training.metrics.columns`), NaN where a value does not exist;
it is what sweep reports read. TorchRL's :class:`~torchrl.record.loggers.CSVLogger`
always writes ``<run>/torchrl/scalars/<prefix>/<name>.csv`` too; TensorBoard events
(``<run>/tensorboard``) and a W&B run are optional.
"""

from __future__ import annotations

import csv
import io
import logging
import math
import os
import secrets
from pathlib import Path
from typing import Any, Mapping, Sequence

from torchrl.record.loggers import CSVLogger, Logger

from neural_homeostat.training.config import ConfigError
from neural_homeostat.training.run_dir import write_text_atomic

log = logging.getLogger(__name__)

METRICS_FILE = "metrics.csv"
WANDB_ID_FILE = "wandb/run_id"
"""The run's W&B run id, relative to the run directory."""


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
        later iterations (logged after that checkpoint, then lost) are dropped, and so
        is a row a kill cut short. The kept rows are rewritten atomically, so a resumed
        run killed at that moment loses none.
    """

    def __init__(self, path: str | os.PathLike, columns: Sequence[str],
                 resume_from: int | None = None) -> None:
        self.path = Path(path)
        self.columns = tuple(columns)
        if resume_from is not None and self.path.is_file():
            write_text_atomic(self.path, self._kept(resume_from))
            self._file = open(self.path, "a", newline="")
            self._writer = csv.DictWriter(self._file, fieldnames=self.columns)
            return
        self._file = open(self.path, "w", newline="")
        self._writer = csv.DictWriter(self._file, fieldnames=self.columns)
        self._writer.writeheader()
        self._file.flush()

    def _kept(self, resume_from: int) -> str:
        """The file's text up to iteration ``resume_from``: whole rows only."""
        with open(self.path, newline="") as f:
            reader = csv.DictReader(f)
            if tuple(reader.fieldnames or ()) != self.columns:
                raise ConfigError(f"{self.path} has other columns than this run logs")
            rows = [r for r in reader
                    if None not in r and None not in r.values()
                    and r["iteration"].isdigit() and int(r["iteration"]) <= resume_from]
        out = io.StringIO()
        writer = csv.DictWriter(out, fieldnames=self.columns)
        writer.writeheader()
        writer.writerows(rows)
        return out.getvalue()

    def write(self, row: Mapping[str, Any]) -> None:
        unknown = set(row) - set(self.columns)
        if unknown:
            raise KeyError(f"metrics not declared as columns: {sorted(unknown)}")
        self._writer.writerow({c: _format(row.get(c, math.nan)) for c in self.columns})
        self._file.flush()

    def close(self) -> None:
        self._file.close()


def wandb_run_id(run_dir: str | os.PathLike, resume: bool) -> str:
    """The W&B run id of a run: drawn for a new run and kept in ``<run>/wandb/run_id``,
    read back when the run resumes, so that a resumed run continues its W&B run."""
    path = Path(run_dir) / WANDB_ID_FILE
    if resume and path.is_file():
        return path.read_text().strip()
    path.parent.mkdir(parents=True, exist_ok=True)
    run_id = secrets.token_hex(8)
    path.write_text(run_id + "\n")
    return run_id


def make_loggers(run_dir: str | os.PathLike, name: str, tensorboard: bool, wandb: bool,
                 wandb_project: str, wandb_offline: bool, resume: bool = False
                 ) -> list[Logger]:
    """TorchRL loggers of a run: CSV always, TensorBoard and W&B when asked.

    W&B writes under ``<run>/wandb``; offline (``wandb_offline``, or
    ``WANDB_MODE=offline`` in the environment) it needs no network or account, and
    ``wandb sync`` uploads the run later. ``resume``: the run continues, and so does
    its W&B run.

    Raises:
      ConfigError: TensorBoard or W&B was asked for but its package is missing, or W&B
        cannot start a run (online without an account, say).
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
            import wandb as _wandb
            from torchrl.record.loggers import WandbLogger
        except ImportError:
            raise ConfigError("logger.wandb=true needs the wandb package "
                              "(pip install wandb)") from None
        # `mode` rather than TorchRL's `offline`, which sets WANDB_MODE for the whole
        # process and every later run in it.
        try:
            loggers.append(WandbLogger(
                exp_name=name, save_dir=str(run_dir), project=wandb_project,
                id=wandb_run_id(run_dir, resume),
                mode="offline" if wandb_offline else None))
        except _wandb.errors.Error as err:
            raise ConfigError(f"W&B could not start a run ({err}); log in with "
                              "`wandb login`, or use logger.wandb_offline=true"
                              ) from None
    return loggers


class RunLogger:
    """Sends one iteration's metrics to ``metrics.csv`` and every TorchRL logger."""

    def __init__(self, run_dir: str | os.PathLike, columns: Sequence[str],
                 loggers: Sequence[Logger], resume_from: int | None = None) -> None:
        self.csv = MetricsCSV(Path(run_dir) / METRICS_FILE, columns, resume_from)
        self.loggers = list(loggers)

    def log_hparams(self, flat_config: Mapping[str, Any]) -> None:
        """Sends the flattened config (``"agent.lr": 3e-4``) to every logger; values
        other than numbers, strings, booleans and None (e.g. ``agent.hidden``, a list)
        go as their text, which TensorBoard's hparams require."""
        hparams = {k: v if v is None or isinstance(v, (bool, int, float, str)) else str(v)
                   for k, v in flat_config.items()}
        for logger in self.loggers:
            logger.log_hparams(dict(hparams))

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
            except Exception as err:  # a logger that fails to close must not lose the run
                log.warning("%s did not close cleanly: %s", type(logger).__name__, err)


__all__ = ["METRICS_FILE", "MetricsCSV", "RunLogger", "WANDB_ID_FILE", "make_loggers",
           "wandb_run_id"]
