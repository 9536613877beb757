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

import csv
import io
import logging
import math
import os
import secrets
from pathlib import Path
from typing import Any, Mapping, Sequence

from torchrl.record.loggers import CSVLogger, Logger

from neural_homeostat.training.checkpoint import CheckpointError
from neural_homeostat.training.config import ConfigError
from neural_homeostat.training.run_dir import write_text_atomic

log = logging.getLogger(__name__)

METRICS_FILE = "metrics.csv"
TORCHRL_DIR = "torchrl"
"""TorchRL's CSV logger's folder in the run directory (its ``exp_name``)."""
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
      resume_from: on a resumed run, the last iteration its checkpoint holds. What the
        run relies on is checked, and repaired where it can be, with a warning:

        - rows of later iterations (logged after that checkpoint, then lost) are
          dropped: the run does them again;
        - a row a kill cut short (fields missing, or the last line without its end:
          its last value may be cut) is dropped;
        - rows of iterations 1 to ``resume_from`` that are missing (the whole file,
          deleted) are rebuilt from TorchRL's CSV log of the run (``torchrl_dir``)
          where it has them; where it has not, the run refuses (CheckpointError),
          unless ``resume_from`` is 0.

        The kept rows are rewritten atomically, so a resumed run killed at that moment
        loses none.
      torchrl_dir: TorchRL's CSV log of the run (``<run>/torchrl``), to rebuild from.
      frames_per_iteration: the run's batch size, for the ``frames`` of rebuilt rows.

    Raises:
      ConfigError: the file has other columns than ``columns``.
      CheckpointError: rows the checkpoint's iterations need are gone for good.
    """

    def __init__(self, path: str | os.PathLike, columns: Sequence[str],
                 resume_from: int | None = None,
                 torchrl_dir: str | os.PathLike | None = None,
                 frames_per_iteration: int | None = None) -> None:
        self.path = Path(path)
        self.columns = tuple(columns)
        if resume_from is not None:
            rows = self._kept(resume_from, torchrl_dir, frames_per_iteration)
            self.rows = rows
            write_text_atomic(self.path, _csv_text(self.columns, rows))
            self._file = open(self.path, "a", newline="")
            self._writer = csv.DictWriter(self._file, fieldnames=self.columns)
            return
        self.rows = []
        self._file = open(self.path, "w", newline="")
        self._writer = csv.DictWriter(self._file, fieldnames=self.columns)
        self._writer.writeheader()
        self._file.flush()

    def _kept(self, resume_from: int, torchrl_dir, frames_per_iteration: int | None
              ) -> list[dict[str, str]]:
        """The rows of iterations 1 to ``resume_from``: whole ones from the file, the
        rest rebuilt from TorchRL's log (see the class)."""
        rows: dict[int, dict[str, str]] = {}
        try:
            text = self.path.read_text()
        except FileNotFoundError:
            text = None
        if text is not None:
            lines = text.splitlines(keepends=True)
            if lines and not lines[-1].endswith("\n"):  # cut short by a kill
                log.warning("%s: dropped its last row, which a kill cut short (%r)",
                            self.path, lines.pop().strip()[:60])
            reader = csv.DictReader(lines)
            if tuple(reader.fieldnames or ()) != self.columns:
                raise ConfigError(f"{self.path} has other columns than this run logs")
            later = []
            for r in reader:
                if None in r or None in r.values() or not r["iteration"].isdigit():
                    log.warning("%s: dropped a row a kill cut short", self.path)
                elif int(r["iteration"]) <= resume_from:
                    rows[int(r["iteration"])] = r
                else:
                    later.append(int(r["iteration"]))
            if later:
                log.info("%s: dropped the rows of iterations %s, logged after the last "
                         "checkpoint (iteration %d): the run does them again",
                         self.path, _span(later), resume_from)
        missing = [k for k in range(1, resume_from + 1) if k not in rows]
        if missing:
            rebuilt = _rows_from_torchrl(torchrl_dir, self.columns, missing,
                                         frames_per_iteration)
            lost = [k for k in missing if k not in rebuilt]
            if lost:
                gone = ("is missing" if text is None else
                        f"lacks iteration{'s' * (len(lost) > 1)} {_span(lost)}")
                raise CheckpointError(
                    f"{self.path} {gone}, and TorchRL's log of the run "
                    f"({torchrl_dir}) cannot give {'them' if len(lost) > 1 else 'it'} "
                    f"back; put the file back, or start the run anew")
            rows.update(rebuilt)
            log.warning("%s: rebuilt the rows of iterations %s from TorchRL's log of "
                        "the run (%s)", self.path, _span(missing), torchrl_dir)
        return [rows[k] for k in sorted(rows)]

    def write(self, row: Mapping[str, Any]) -> None:
        unknown = set(row) - set(self.columns)
        if unknown:
            raise KeyError(f"metrics not declared as columns: {sorted(unknown)}")
        self._writer.writerow({c: _format(row.get(c, math.nan)) for c in self.columns})
        self._file.flush()

    def close(self) -> None:
        self._file.close()


def _csv_text(columns: Sequence[str], rows: Sequence[Mapping[str, str]]) -> str:
    out = io.StringIO()
    writer = csv.DictWriter(out, fieldnames=columns)
    writer.writeheader()
    writer.writerows(rows)
    return out.getvalue()


def _span(iterations: Sequence[int]) -> str:
    """``3``, or ``3-7`` for the first and last of several."""
    return (str(iterations[0]) if len(iterations) == 1
            else f"{min(iterations)}-{max(iterations)}")


def _scalar_files(torchrl_dir: str | os.PathLike | None) -> dict[str, Path]:
    """TorchRL's CSV log: metric name (``train/lr``) -> its file of ``step,value``."""
    if torchrl_dir is None:
        return {}
    scalars = Path(torchrl_dir) / "scalars"
    return {str(f.relative_to(scalars).with_suffix("")): f
            for f in sorted(scalars.rglob("*.csv"))}


def _read_scalars(path: Path) -> dict[int, str]:
    """step -> value of one of TorchRL's scalar files (whole lines only)."""
    out = {}
    text = path.read_text()
    for line in text.splitlines(keepends=True):
        step, _, value = line.strip().partition(",")
        if line.endswith("\n") and step.isdigit() and value:
            out[int(step)] = value
    return out


def _rows_from_torchrl(torchrl_dir, columns: Sequence[str], iterations: Sequence[int],
                       frames_per_iteration: int | None) -> dict[int, dict[str, str]]:
    """The rows of ``iterations`` as TorchRL's CSV log has them: each ``prefix/name``
    column it logged (NaN where it logged none: the values that are NaN in
    ``metrics.csv`` too, which no logger gets), ``iteration``, and ``frames`` from
    ``frames_per_iteration`` (the batch size, the same in every iteration). An
    iteration with no ``train/lr`` in the log is left out."""
    files = _scalar_files(torchrl_dir)
    if "train/lr" not in files or frames_per_iteration is None:
        return {}
    values = {name: _read_scalars(path) for name, path in files.items()}
    values["iteration"] = {k: str(k) for k in iterations}
    values["frames"] = {k: str(k * frames_per_iteration) for k in iterations}
    return {k: {c: values.get(c, {}).get(k, "nan") for c in columns}
            for k in iterations if k in values["train/lr"]}


def logged_through(run_dir: str | os.PathLike) -> int | None:
    """The last iteration TorchRL's CSV log of the run holds (its ``train/lr``), or None
    when it holds none."""
    path = _scalar_files(Path(run_dir) / TORCHRL_DIR).get("train/lr")
    steps = _read_scalars(path) if path is not None else {}
    return max(steps) if steps else None


def trim_torchrl_log(run_dir: str | os.PathLike, resume_from: int) -> None:
    """Drops from TorchRL's CSV log the steps after ``resume_from`` (iterations a run of
    an older version sent before its checkpoint, which the resumed run does again)."""
    for path in _scalar_files(Path(run_dir) / TORCHRL_DIR).values():
        lines = path.read_text().splitlines(keepends=True)
        kept = [ln for ln in lines if ln.endswith("\n")
                and ln.partition(",")[0].isdigit()
                and int(ln.partition(",")[0]) <= resume_from]
        if len(kept) != len(lines):
            write_text_atomic(path, "".join(kept))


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

    return PurgingTensorboardLogger(exp_name="tensorboard", log_dir=str(run_dir))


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
    loggers: list[Logger] = [CSVLogger(exp_name="torchrl", log_dir=str(run_dir))]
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
        self.csv = MetricsCSV(Path(run_dir) / METRICS_FILE, columns, resume_from,
                              Path(run_dir) / TORCHRL_DIR, frames_per_iteration)
        self.loggers = list(loggers)
        unsent = [r for r in self.csv.rows if int(r["iteration"]) > logged_through]
        if unsent:
            log.info("sending the loggers iteration %s, which they lost when the run "
                     "was killed", _span([int(r["iteration"]) for r in unsent]))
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


__all__ = ["METRICS_FILE", "MetricsCSV", "RunLogger", "TORCHRL_DIR", "WANDB_ID_FILE",
           "logged_through", "make_loggers", "open_loggers", "tensorboard_logger",
           "trim_torchrl_log", "wandb_run_id"]
