"""Whose directory is it: a new run writes only where no other run's files are.

- A new run writes only in a directory that is new, empty, or holds nothing but what
  Hydra wrote (``.hydra/``, ``train.log``: for this very call, or for a start killed
  before its ``config.yaml``) and a stale lock: a directory with another run's files is
  continued with ``resume=``, never written over (:func:`check_new_run`,
  :func:`check_unused`).
- Hydra's default directories carry the time; :func:`unused_path` and
  :func:`claim_sweep_dir` make them unique when two start in one second.
- A run killed before its first checkpoint but after its ``config.yaml`` is one that
  ``resume=`` starts again from iteration 0 (:func:`unstarted_run`).
"""

from __future__ import annotations

import contextlib
import os
import shlex
from pathlib import Path
from typing import Iterator, Sequence

from neural_homeostat.runs.files import (RunDirError, fs_error, make_dirs, remove_empty,
                                         remove_if_fresh)
from neural_homeostat.runs.layout import (CONFIG_FILE, HYDRA_OWN_FILES, LOCK_FILE,
                                          METRICS_FILE, SUMMARY_FILE, last_checkpoint)
from neural_homeostat.runs.lock import HELD, live_holder, locked


def foreign_files(run_dir: str | os.PathLike,
                  allowed: Sequence[str] = (LOCK_FILE,)) -> list[str]:
    """The names in ``run_dir`` other than ``allowed`` (none if it does not exist)."""
    try:
        return sorted(p.name for p in Path(run_dir).iterdir() if p.name not in allowed)
    except (FileNotFoundError, NotADirectoryError):
        return []


def _listing(names: list[str]) -> str:
    shown = ", ".join(names[:4])
    return shown + (f" and {len(names) - 4} more" if len(names) > 4 else "")


def has_checkpoint(run_dir: str | os.PathLike) -> bool:
    """Whether ``run_dir`` holds a run's ``checkpoints/last.pt``."""
    return last_checkpoint(run_dir).is_file()


def unstarted_run(run_dir: str | os.PathLike) -> bool:
    """Whether ``run_dir`` holds a run killed before its first checkpoint (``kill -9``
    between its ``config.yaml`` and ``checkpoints/last.pt``; a Ctrl-C or an error
    there leaves nothing): ``config.yaml``, no checkpoint, no ``summary.json`` and no
    row in ``metrics.csv`` (rows come with their checkpoints, so a run whose
    checkpoints were removed is none). ``resume=`` starts it again from iteration 0."""
    run_dir = Path(run_dir)
    if not (run_dir / CONFIG_FILE).is_file() or has_checkpoint(run_dir) \
            or (run_dir / SUMMARY_FILE).exists():
        return False
    try:
        rows = (run_dir / METRICS_FILE).read_text().splitlines()[1:]
    except FileNotFoundError:
        rows = []
    except OSError:
        return False
    return not any(line.strip() for line in rows)


def check_new_run(run_dir: str | os.PathLike) -> None:
    """Before a new run writes in ``run_dir``: it may hold only Hydra's own files of
    this call and the lock. Raises :class:`RunDirError` naming what else is there."""
    others = foreign_files(run_dir, (*HYDRA_OWN_FILES, LOCK_FILE))
    if others:
        raise RunDirError(taken_message(f"the run directory {run_dir}", Path(run_dir),
                                         others, resuming=False))


def taken_message(what: str, path: Path, names: list[str], resuming: bool) -> str:
    held = f"{what} already holds {_listing(names)}"
    if resuming:
        return (f"{held}; a resumed run keeps Hydra's files in <run>/resumed/: leave "
                f"hydra.run.dir out, or name a new directory")
    if has_checkpoint(path):
        return (f"{held} (a run); continue it with {shlex.quote(f'resume={path}')}, or "
                f"choose another directory")
    if unstarted_run(path):
        return (f"{held} (a run stopped before its first checkpoint); start it again "
                f"with {shlex.quote(f'resume={path}')}, or choose another directory")
    return (f"{held}; a new run needs a new or empty directory (remove it, or choose "
            f"another)")


def check_unused(key: str, path: Path, resuming: bool) -> None:
    """``key=path`` of the command line names a directory that is absent or empty;
    otherwise raises :class:`RunDirError`, naming the run that holds it if one does.
    Reads only: changes nothing in ``path``."""
    if path.exists() and not path.is_dir():
        raise RunDirError(f"{key}={path} is a file; expected a directory")
    names = foreign_files(path, ())
    if not names:
        return
    holder = None if os.path.realpath(path) in HELD else live_holder(path)
    if holder is not None:  # (this very command's resume=, if it holds the lock)
        raise RunDirError(f"{key}={path} is in use by {holder}, which holds "
                          f"{path / LOCK_FILE}")
    if not resuming and not foreign_files(path, START_UP_FILES):
        return  # a start killed in its start-up: Hydra's files, no run's
    raise RunDirError(taken_message(f"{key}={path}", path, names, resuming))

START_UP_FILES = (*HYDRA_OWN_FILES, LOCK_FILE)
"""All that a start killed (``kill -9``) in its start-up leaves, before its
``config.yaml``: a new run may start in such a directory (Hydra writes its files
again), so that no kill leaves a directory neither a new run nor ``resume=`` takes."""


@contextlib.contextmanager
def new_directory(key: str, path: Path, resuming: bool) -> Iterator[None]:
    """Holds the lock of the directory ``key=path`` names for a new run (or a sweep),
    made if missing; if the command fails, a directory left with nothing but Hydra's
    files of this call is removed."""
    ok = False
    try:
        with locked(path):
            # a run that started into it meanwhile
            others = foreign_files(path, (LOCK_FILE,) if resuming else START_UP_FILES)
            if others:
                raise RunDirError(taken_message(f"{key}={path}", path, others, resuming))
            try:
                yield
                ok = True
            except SystemExit as exit_:
                ok = exit_.code in (0, None)
                raise
    finally:
        if not ok:
            remove_if_fresh(path)

_UNUSED: dict[str, str] = {}

def unused_path(path: str) -> str:
    """``path``, or ``path_1``, ``path_2``, ... the first that does not exist: Hydra's
    default run directory names the second, so two runs started in the same second
    get two directories. The same ``path`` gives the same answer for the life of the
    process (Hydra may evaluate the name more than once)."""
    if path not in _UNUSED:
        candidate, n = path, 0
        while os.path.lexists(candidate):
            n += 1
            candidate = f"{path}_{n}"
        _UNUSED[path] = candidate
    return _UNUSED[path]

_CLAIMED: dict[str, str] = {}

def claim_sweep_dir(path: str) -> str:
    """Hydra's default sweep directory, unique per launch: ``path`` (which carries the
    time to the second), or ``path_1``, ``path_2``, ... the first this call could make
    itself. It is made here, with ``mkdir`` that fails where the folder exists, so two
    sweeps started in the same second, even at the same instant, never share a
    folder (and so never lose one of their ``multirun.yaml``).

    Hydra resolves the name in the launching process first and copies its resolver
    cache into every job's config (also those pickled to joblib's or Slurm's
    workers), so each job of the sweep sees this same answer."""
    if path not in _CLAIMED:
        parent = Path(path).parent
        made = make_dirs(parent, "make the sweep directory")
        candidate, n = path, 0
        while True:
            try:
                os.mkdir(candidate)
                break
            except FileExistsError:
                n += 1
                candidate = f"{path}_{n}"
            except OSError as err:
                remove_empty(parent, made)
                raise fs_error("make the sweep directory", Path(candidate), err
                               ) from None
        _CLAIMED[path] = candidate
    return _CLAIMED[path]


def resume_command(run_dir: str | os.PathLike) -> str:
    """The command that continues the run in ``run_dir``, quoted for a POSIX shell;
    ``train.py`` accepts the directory as the shell hands it over (see
    :func:`hydra_value`)."""
    return f"python train.py {shlex.quote(f'resume={run_dir}')}"



__all__ = ["START_UP_FILES", "check_new_run", "check_unused", "claim_sweep_dir",
           "foreign_files", "has_checkpoint", "new_directory", "resume_command",
           "taken_message", "unstarted_run", "unused_path"]
