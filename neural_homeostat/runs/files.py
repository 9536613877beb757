"""Writing a run's files safely: atomic writes, temporaries, and file-system errors as
sentences.

- Files a run rewrites as a whole (``last.pt``, ``summary.json``, ``metrics.csv`` on
  resume, snapshots, policy files) are written to a temporary file of this writer's
  own (:func:`temporary_path`) and renamed, so a kill leaves the old file or the new
  one, never half of one; :func:`remove_temporaries` clears what a killed writer left.
- A refusal of the file system is one sentence naming the path and the cause
  (:func:`fs_error`); a directory made for a start that then fails is removed again
  (:func:`make_dirs`, :func:`remove_empty`, :func:`remove_if_fresh`).
"""

from __future__ import annotations

import errno
import os
import shutil
import time
import uuid
from pathlib import Path

from neural_homeostat.runs.layout import HYDRA_OWN_FILES


class RunDirError(RuntimeError):
    """A directory this run may not write in: another run's files, or a run in it."""


def fs_error(what: str, path: Path, err: OSError) -> RunDirError:
    """A file-system failure as one sentence naming the path and the cause."""
    causes = {errno.EROFS: "the file system is read-only",
              errno.ENOTDIR: "a part of the path is a file, not a folder",
              errno.ENAMETOOLONG: "a name in it is longer than the file system allows",
              errno.ENOSPC: "no space is left on the device",
              errno.EDQUOT: "the disk quota is exceeded",
              errno.EACCES: "permission denied", errno.EPERM: "permission denied",
              errno.EISDIR: "it is a folder, not a file",
              errno.EEXIST: "a file of that name is in the way"}
    cause = causes.get(err.errno, err.strerror or str(err))
    return RunDirError(f"cannot {what} {path}: {cause}")


def make_dirs(path: Path, what: str = "make the run directory") -> Path | None:
    """Makes ``path`` and its missing parents; the top-most folder it made, or None.

    Raises:
      RunDirError: the file system refuses (read-only, a file on the way, a name too
        long, no space); what it made before refusing is removed again.
    """
    missing = [p for p in (path, *path.parents) if not p.exists()]
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        if missing:
            remove_empty(path.parent, missing[-1])
        raise fs_error(what, path, err) from None
    return missing[-1] if missing else None


def remove_empty(path: Path, made: Path | None) -> None:
    """Removes ``path`` and its parents up to ``made`` while they are empty."""
    if made is None:
        return
    for folder in (path, *path.parents):
        try:
            folder.rmdir()
        except OSError:
            return
        if folder == made:
            return


def temporary_path(path: Path) -> Path:
    """A temporary name beside ``path`` of this writer's own (see
    :func:`remove_temporaries`)."""
    return path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp")


def write_text_atomic(path: str | os.PathLike, text: str) -> None:
    """Writes ``text`` to ``path`` through a temporary file and a rename."""
    _write_atomic(Path(path), text.encode())


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> Path:
    """Writes ``data`` to ``path`` (its folder made if missing) through a temporary
    file and a rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    _write_atomic(path, data)
    return path


def _write_atomic(path: Path, data: bytes) -> None:
    """``data`` to a temporary file of this writer's own, ``fsync``, then renamed to
    ``path``: a kill leaves the old file or the new one, never half of one."""
    tmp = temporary_path(path)
    try:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def copy_atomic(source: str | os.PathLike, path: str | os.PathLike) -> None:
    """Copies ``source`` to ``path`` through a temporary file and a rename: a kill
    mid-copy leaves a temporary (removed on resume), never a truncated ``path``."""
    path = Path(path)
    tmp = temporary_path(path)
    try:
        shutil.copyfile(source, tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def remove_temporaries(folder: str | os.PathLike) -> list[Path]:
    """Removes the temporary files a killed writer left in ``folder`` (``.<name>.<pid>.
    <hex>.tmp``, of :func:`temporary_path` and the checkpoint's save); call it only
    while holding the run's lock, when no other writer can be mid-write. Returns them."""
    removed = []
    for tmp in Path(folder).glob(".*.tmp"):
        parts = tmp.name.split(".")
        if len(parts) >= 5 and parts[-3].isdigit():
            tmp.unlink(missing_ok=True)
            removed.append(tmp)
    return removed


STARTED = time.time()
"""When this process started (imported this module), in seconds since the epoch."""

def remove_if_fresh(path: str | os.PathLike, since: float = STARTED) -> bool:
    """Removes ``path`` if this process made it (created after ``since``) and it holds
    nothing but Hydra's own files: a failed start leaves no directory behind. Returns
    whether it did; a directory with anything else in it is never touched."""
    path = Path(path)
    try:
        if not path.is_dir() or path.stat().st_ctime < since - 1:
            return False
        if any(child.name not in HYDRA_OWN_FILES for child in path.iterdir()):
            return False
    except OSError:
        return False
    shutil.rmtree(path, ignore_errors=True)
    # Hydra's dated folder and the ``runs/`` or ``multirun/`` above it, where this
    # process made them and they are now empty (never the working directory).
    for parent in list(path.absolute().parents)[:2]:
        try:
            if parent == Path.cwd() or parent.stat().st_ctime < since - 1 \
                    or any(parent.iterdir()):
                break
            parent.rmdir()
        except OSError:
            break
    return True


__all__ = ["RunDirError", "STARTED", "copy_atomic", "fs_error", "make_dirs",
           "remove_empty", "remove_if_fresh", "remove_temporaries", "temporary_path",
           "write_bytes_atomic", "write_text_atomic"]
