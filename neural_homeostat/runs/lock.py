"""One writer at a time: the lock of a run directory.

While a run writes, it holds ``<run>/.lock``: an exclusive ``flock`` on a file that
names the holder (``"<pid> <host>"``). A second writer, a new run or a second
``resume=``, fails at once naming the holder (:class:`RunDirError`). The kernel drops a
``flock`` when its process ends, however it ends; a clean end (an exception, Ctrl-C
included) also removes the file. A file left by a process that was killed (``kill -9``,
a power cut) is taken over with a warning when that process is gone from this host;
one that names another host, or a process of this host that still runs, is never taken
over: the error says to remove it if no run uses the directory. A Slurm job that was
requeued (``SLURM_RESTART_COUNT`` >= 1) takes over the lock its earlier attempt left
(the same ``SLURM_JOB_ID``, maybe on another node).
"""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import logging
import os
import socket
from pathlib import Path
from typing import Iterator

from neural_homeostat.runs.files import RunDirError, fs_error, make_dirs, remove_empty
from neural_homeostat.runs.layout import LOCK_FILE

log = logging.getLogger(__name__)

HOST = socket.gethostname()

def slurm_job() -> str | None:
    """This process's Slurm job id (``SLURM_JOB_ID``; an array task has its own), or
    None outside Slurm."""
    return os.environ.get("SLURM_JOB_ID") or None


def requeued() -> bool:
    """Whether this process is a Slurm job run again after a requeue (a preemption, a
    timeout under submitit, ``scontrol requeue``): ``SLURM_RESTART_COUNT`` >= 1.
    Slurm runs one attempt of a job at a time, so the earlier one has ended."""
    try:
        return slurm_job() is not None and int(
            os.environ.get("SLURM_RESTART_COUNT", "0")) > 0
    except ValueError:
        return False


@dataclasses.dataclass(frozen=True)
class Holder:
    """The process a lock file names (and its Slurm job, if it was one)."""

    pid: int
    host: str
    job: str | None = None

    def __str__(self) -> str:
        return f"PID {self.pid} on {self.host}"

    def gone(self) -> bool:
        """Whether it surely no longer runs: it was on this host and is not there now
        (or is this very process, which does not hold the lock)."""
        if self.job is not None and self.job == slurm_job() and requeued():
            return True  # an earlier attempt of this very job, which Slurm ended
        if self.host != HOST:
            return False
        if self.pid == os.getpid():
            return True
        try:
            os.kill(self.pid, 0)
        except ProcessLookupError:
            return True
        except PermissionError:  # alive, another user's
            return False
        return False


def _read_holder(fd: int) -> Holder | None:
    os.lseek(fd, 0, os.SEEK_SET)
    words = os.read(fd, 512).decode("utf-8", "replace").split()
    job = next((w[len("slurm="):] for w in words[2:] if w.startswith("slurm=")), None)
    try:
        return Holder(int(words[0]), words[1] if len(words) > 1 else "?", job)
    except (IndexError, ValueError):
        return None


def _same_file(fd: int, path: Path) -> bool:
    try:
        return os.path.samestat(os.fstat(fd), os.stat(path))
    except FileNotFoundError:
        return False


class RunLock:
    """The exclusive lock on a run directory, ``<run_dir>/.lock`` (see the module).

    :meth:`acquire` makes the directory if it is missing; :meth:`release` removes the
    lock file, and the directory again if this lock made it and it is left empty.
    """

    def __init__(self, run_dir: str | os.PathLike) -> None:
        self.run_dir = Path(run_dir)
        self.path = self.run_dir / LOCK_FILE
        self._fd: int | None = None
        self._made: Path | None = None

    def acquire(self) -> None:
        """Takes the lock. Raises :class:`RunDirError` naming the holder when another
        process holds it, or when a lock file it cannot prove stale names one."""
        made = make_dirs(self.run_dir)
        try:
            fd = self._open_locked()
            previous = _read_holder(fd)
            if previous is not None and not previous.gone():
                os.close(fd)
                raise RunDirError(
                    f"{self.run_dir} is locked by {previous} ({self.path}); if no run "
                    f"uses the directory any more, remove that file")
        except BaseException:
            remove_empty(self.run_dir, made)
            raise
        if previous is not None:
            log.warning("%s: taking over the lock of %s, which no longer runs (it was "
                        "killed before it could remove the lock)", self.run_dir, previous)
        os.ftruncate(fd, 0)
        os.lseek(fd, 0, os.SEEK_SET)
        job = f" slurm={slurm_job()}" if slurm_job() else ""
        os.write(fd, f"{os.getpid()} {HOST}{job}\n".encode())
        os.fsync(fd)
        self._fd, self._made = fd, made

    def _open_locked(self) -> int:
        while True:
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
            except OSError as err:
                raise fs_error("open the run's lock file", self.path, err) from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = _read_holder(fd)  # empty for the moment its holder writes it
                os.close(fd)
                raise RunDirError(f"{self.run_dir} is in use by "
                                  f"{holder or 'another process'}, which holds "
                                  f"{self.path}") from None
            if _same_file(fd, self.path):
                return fd
            os.close(fd)  # its holder released and removed it meanwhile: try again

    def release(self) -> None:
        """Removes the lock file and drops the lock (nothing if not held)."""
        if self._fd is None:
            return
        fd, self._fd = self._fd, None
        if _same_file(fd, self.path):
            self.path.unlink(missing_ok=True)
        os.close(fd)
        remove_empty(self.run_dir, self._made)

    @property
    def held(self) -> bool:
        return self._fd is not None

HELD: dict[str, RunLock] = {}
"""The locks this process holds, by the run directory's real path."""

@contextlib.contextmanager
def locked(run_dir: str | os.PathLike) -> Iterator[RunLock]:
    """Holds the lock of ``run_dir`` for the block (see :class:`RunLock`); within one
    process it is re-entrant, so ``train.py`` can take it before Hydra starts and the
    training run inside take it again."""
    key = os.path.realpath(run_dir)
    if key in HELD:
        yield HELD[key]
        return
    lock = RunLock(run_dir)
    lock.acquire()
    HELD[key] = lock
    try:
        yield lock
    finally:
        del HELD[key]
        lock.release()


def live_holder(run_dir: Path) -> Holder | str | None:
    """Who holds ``run_dir``'s lock now, without taking it (None: nobody)."""
    try:
        fd = os.open(run_dir / LOCK_FILE, os.O_RDONLY | os.O_CLOEXEC)
    except OSError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return _read_holder(fd) or "another process"
    else:
        return None
    finally:
        os.close(fd)  # drops the shared lock this took


__all__ = ["HELD", "HOST", "Holder", "RunLock", "live_holder", "locked", "requeued", "slurm_job"]
