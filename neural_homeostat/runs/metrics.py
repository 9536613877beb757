"""``metrics.csv``, a row per iteration, and TorchRL's CSV log beside it.

``<run>/metrics.csv`` has one row per iteration and a fixed set of columns
(:func:`~neural_homeostat.training.metrics.columns`), NaN where a value does not exist;
it is what sweep reports read. :class:`MetricsCSV` writes it and, on resume, keeps its
whole rows up to the checkpoint, repairing from TorchRL's CSV log
(``<run>/torchrl/scalars/<prefix>/<name>.csv``, a ``step,value`` line per iteration)
what a kill or a user lost.
"""

from __future__ import annotations

import csv
import io
import logging
import math
import os
from pathlib import Path
from typing import Any, Mapping, Sequence

from neural_homeostat.runs.checkpoint import CheckpointError
from neural_homeostat.runs.files import write_text_atomic
from neural_homeostat.runs.layout import TORCHRL_DIR

log = logging.getLogger(__name__)


class ColumnsError(ValueError):
    """``metrics.csv`` has other columns than the run logs."""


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
      ColumnsError: the file has columns that ``columns`` lacks. A file that lacks
        some of ``columns`` (written before they were added) is taken, its rows
        getting NaN in them, with a warning.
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
            have = tuple(reader.fieldnames or ())
            added = [c for c in self.columns if c not in have]
            if set(have) - set(self.columns) or not have:
                raise ColumnsError(f"{self.path} has other columns than this run logs")
            if added:
                log.warning("%s was written by an older version without the columns "
                            "%s: its earlier rows get NaN there", self.path,
                            ", ".join(added))
            later = []
            for r in reader:
                r.update({c: "nan" for c in added})
                if None in r or None in r.values() or not r["iteration"].isdigit():
                    log.warning("%s: dropped a row a kill cut short", self.path)
                elif int(r["iteration"]) <= resume_from:
                    rows[int(r["iteration"])] = r
                else:
                    later.append(int(r["iteration"]))
            if later:
                log.info("%s: dropped the rows of iterations %s, logged after the last "
                         "checkpoint (iteration %d): the run does them again",
                         self.path, span(later), resume_from)
        missing = [k for k in range(1, resume_from + 1) if k not in rows]
        if missing:
            rebuilt = _rows_from_torchrl(torchrl_dir, self.columns, missing,
                                         frames_per_iteration)
            lost = [k for k in missing if k not in rebuilt]
            if lost:
                gone = ("is missing" if text is None else
                        f"lacks iteration{'s' * (len(lost) > 1)} {span(lost)}")
                raise CheckpointError(
                    f"{self.path} {gone}, and TorchRL's log of the run "
                    f"({torchrl_dir}) cannot give {'them' if len(lost) > 1 else 'it'} "
                    f"back; put the file back, or start the run anew")
            rows.update(rebuilt)
            log.warning("%s: rebuilt the rows of iterations %s from TorchRL's log of "
                        "the run (%s)", self.path, span(missing), torchrl_dir)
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


def span(iterations: Sequence[int]) -> str:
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


__all__ = ["ColumnsError", "MetricsCSV", "logged_through", "span", "trim_torchrl_log"]
