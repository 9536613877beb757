"""Where metrics go: ``metrics.csv`` and TorchRL's loggers (CSV, TensorBoard, W&B).

``<run>/metrics.csv`` has one row per iteration and a fixed set of columns
(:func:`~neural_homeostat.training.metrics.columns`), NaN where a value does not exist;
it is what sweep reports read. TorchRL's :class:`~torchrl.record.loggers.CSVLogger`
always writes ``<run>/torchrl/scalars/<prefix>/<name>.csv`` too; TensorBoard events
(``<run>/tensorboard``) and a W&B run are optional.

A row reaches ``metrics.csv`` before its iteration's checkpoint is written, and the
other loggers after it (:meth:`RunLogger.record`, :meth:`RunLogger.publish`): a run
killed between the two repeats that iteration on resume, and ``metrics.csv`` drops the
row it already had (:class:`MetricsCSV`), while the other loggers never had it. So no
logger gets an iteration twice. A kill after the checkpoint and before the loggers
leaves them one row short: the resumed run sends them the rows ``metrics.csv`` holds
beyond what TorchRL's CSV log has (:func:`logged_through`), and TensorBoard, opened
with ``purge_step``, hides whatever it held beyond that point.
"""

from __future__ import annotations

import logging
import math
import os
import secrets
from pathlib import Path
from typing import Any, Mapping, Sequence

from torchrl.record.loggers import CSVLogger, Logger

from neural_homeostat.runs.layout import (METRICS_FILE, TENSORBOARD_DIR, TORCHRL_DIR,
                                          WANDB_ID_FILE)
from neural_homeostat.runs.metrics import (ColumnsError, MetricsCSV, logged_through, span,
                                           trim_torchrl_log)
from neural_homeostat.training.config import ConfigError

log = logging.getLogger(__name__)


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


def tensorboard_logger(run_dir: str | os.PathLike, purge_step: int | None = None
                       ) -> Logger:
    """TorchRL's TensorBoard logger of a run (``<run>/tensorboard``), whose writer is
    opened with ``purge_step`` (TensorBoard hides the events of that step and later
    written before, by an attempt of the run that was killed).

    TorchRL's :class:`~torchrl.record.loggers.TensorboardLogger` takes no argument for
    it; this overrides its ``_create_experiment``, the hook TorchRL's ``Logger`` makes
    its writer with (a test fails if that hook goes)."""
    from torch.utils.tensorboard import SummaryWriter
    from torchrl.record.loggers import TensorboardLogger

    class PurgingTensorboardLogger(TensorboardLogger):
        def _create_experiment(self) -> SummaryWriter:
            return SummaryWriter(log_dir=os.path.join(self.log_dir, self.exp_name),
                                 purge_step=purge_step)

    return PurgingTensorboardLogger(exp_name=TENSORBOARD_DIR, log_dir=str(run_dir))


def make_loggers(run_dir: str | os.PathLike, name: str, tensorboard: bool, wandb: bool,
                 wandb_project: str, wandb_offline: bool, resume: bool = False,
                 purge_step: int | None = None) -> list[Logger]:
    """TorchRL loggers of a run: CSV always, TensorBoard and W&B when asked.

    W&B writes under ``<run>/wandb``; offline (``wandb_offline``, or
    ``WANDB_MODE=offline`` in the environment) it needs no network or account, and
    ``wandb sync`` uploads the run later. ``resume``: the run continues, and so does
    its W&B run. ``purge_step``: TensorBoard hides the events of this step and later
    that an earlier attempt of the run wrote (:class:`PurgingTensorboardLogger`).

    Raises:
      ConfigError: TensorBoard or W&B was asked for but its package is missing, or W&B
        cannot start a run (online without an account, say).
    """
    run_dir = Path(run_dir)
    loggers: list[Logger] = [CSVLogger(exp_name=TORCHRL_DIR, log_dir=str(run_dir))]
    if tensorboard:
        try:
            import tensorboard as _tb  # noqa: F401
        except ImportError:
            raise ConfigError("logger.tensorboard=true needs the tensorboard package "
                              "(pip install tensorboard)") from None
        loggers.append(tensorboard_logger(run_dir, purge_step))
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
    """One iteration's metrics, to ``metrics.csv`` (:meth:`record`) and to every
    TorchRL logger (:meth:`publish`): see the module for why apart.

    Args:
      run_dir: the run directory.
      columns: ``metrics.csv``'s columns.
      loggers: TorchRL's loggers (:func:`make_loggers`).
      resume_from: on a resumed run, the iteration of its checkpoint (see
        :class:`MetricsCSV`); the rows after ``logged_through`` are sent to the
        loggers again.
      logged_through: the last iteration the loggers got before (:func:`logged_through`).
      frames_per_iteration: the run's batch size (for rows rebuilt on resume).
    """

    def __init__(self, run_dir: str | os.PathLike, columns: Sequence[str],
                 loggers: Sequence[Logger], resume_from: int | None = None,
                 logged_through: int = 0, frames_per_iteration: int | None = None
                 ) -> None:
        try:
            self.csv = MetricsCSV(Path(run_dir) / METRICS_FILE, columns, resume_from,
                                  Path(run_dir) / TORCHRL_DIR, frames_per_iteration)
        except ColumnsError as err:
            raise ConfigError(str(err)) from None
        self.loggers = list(loggers)
        unsent = [r for r in self.csv.rows if int(r["iteration"]) > logged_through]
        if unsent:
            log.info("sending the loggers iteration %s, which they do not hold (a kill "
                     "after its checkpoint, or a run copied without its torchrl/ log)",
                     span([int(r["iteration"]) for r in unsent]))
        for row in unsent:
            self.publish({k: v if k == "iteration" else float(v) for k, v in row.items()})

    def log_hparams(self, flat_config: Mapping[str, Any]) -> None:
        """Sends the flattened config (``"agent.lr": 3e-4``) to every logger; values
        other than numbers, strings, booleans and None (e.g. ``agent.hidden``, a list)
        go as their text, which TensorBoard's hparams require."""
        hparams = {k: v if v is None or isinstance(v, (bool, int, float, str)) else str(v)
                   for k, v in flat_config.items()}
        for logger in self.loggers:
            logger.log_hparams(dict(hparams))

    def record(self, row: Mapping[str, Any]) -> None:
        """Writes ``row`` (``iteration``, ``frames`` and metric values, NaN where
        absent) to ``metrics.csv``: before the iteration's checkpoint."""
        self.csv.write(row)

    def publish(self, row: Mapping[str, Any]) -> None:
        """Sends the metric values of ``row`` but NaN to every TorchRL logger: after the
        iteration's checkpoint."""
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


def open_loggers(run_dir: Path, cfg: Any, columns: Sequence[str],
                 resume_from: int | None) -> RunLogger:
    """The loggers of a run (``cfg.logger``), new, or continued from iteration
    ``resume_from``: TorchRL's CSV log trimmed to it, the rows the loggers lost sent to
    them, TensorBoard purged of what they replace (see the module)."""
    lg, through = cfg.logger, 0
    if resume_from is not None:
        trim_torchrl_log(run_dir, resume_from)
        through = logged_through(run_dir) or 0
    loggers = make_loggers(run_dir, run_dir.name, lg.tensorboard, lg.wandb,
                           lg.wandb_project, lg.wandb_offline,
                           resume=resume_from is not None,
                           purge_step=through + 1 if resume_from is not None else None)
    return RunLogger(run_dir, columns, loggers, resume_from, through,
                     int(cfg.collector.frames_per_batch))


__all__ = ["RunLogger", "make_loggers", "open_loggers", "tensorboard_logger",
           "wandb_run_id"]
