"""Run directories: one writer at a time, and never into another run's files.

- A new run writes only in a directory that is new, empty, or holds nothing but what
  Hydra wrote (``.hydra/``, ``train.log``: for this very call, or for a start killed
  before its ``config.yaml``) and a stale lock: a directory with another
  run's files is continued with ``resume=``, never written over (:func:`check_new_run`;
  ``train.py`` checks the directories its command line names before Hydra writes in
  them, :func:`claim_command_line`).
- While a run writes, it holds ``<run>/.lock``: an exclusive ``flock`` on a file that
  names the holder (``"<pid> <host>"``). A second writer, a new run or a second
  ``resume=``, fails at once naming the holder (:class:`RunDirError`). The kernel drops a
  ``flock`` when its process ends, however it ends; a clean end (an exception, Ctrl-C
  included) also removes the file. A file left by a process that was killed
  (``kill -9``, a power cut) is taken over with a warning when that process is gone
  from this host; one that names another host, or a process of this host that still
  runs, is never taken over: the error says to remove it if no run uses the directory.
- A Slurm job that was requeued (preempted, or timed out under submitit;
  ``SLURM_RESTART_COUNT`` >= 1) runs its command line again: where its run directory
  holds a checkpoint of the same config it continues it (:func:`requeued`), and the
  lock its earlier attempt left (the same ``SLURM_JOB_ID``, maybe on another node) is
  taken over.
- Files a run rewrites as a whole (``summary.json``, ``metrics.csv`` on resume) are
  written to a temporary file and renamed (:func:`write_text_atomic`), so a kill leaves
  the old file or the new one, never half of one.
"""

from __future__ import annotations

import contextlib
import dataclasses
import errno
import fcntl
import logging
import os
import shlex
import socket
import uuid
from pathlib import Path
from typing import Iterator, Sequence

from neural_homeostat.cli import HYDRA_OWN_FILES, hydra_unescape, remove_if_fresh

log = logging.getLogger(__name__)

LOCK_FILE = ".lock"
"""The lock of a run directory, at its root, while a run writes in it."""
HOST = socket.gethostname()


class RunDirError(RuntimeError):
    """A directory this run may not write in: another run's files, or a run in it."""


# ---------------------------------------------------------------------------- lock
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
        made = _make_dirs(self.run_dir)
        try:
            fd = self._open_locked()
            previous = _read_holder(fd)
            if previous is not None and not previous.gone():
                os.close(fd)
                raise RunDirError(
                    f"{self.run_dir} is locked by {previous} ({self.path}); if no run "
                    f"uses the directory any more, remove that file")
        except BaseException:
            _remove_empty(self.run_dir, made)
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
        _remove_empty(self.run_dir, self._made)

    @property
    def held(self) -> bool:
        return self._fd is not None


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


def _make_dirs(path: Path, what: str = "make the run directory") -> Path | None:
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
            _remove_empty(path.parent, missing[-1])
        raise fs_error(what, path, err) from None
    return missing[-1] if missing else None


def _remove_empty(path: Path, made: Path | None) -> None:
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


_HELD: dict[str, RunLock] = {}
"""The locks this process holds, by the run directory's real path."""


@contextlib.contextmanager
def locked(run_dir: str | os.PathLike) -> Iterator[RunLock]:
    """Holds the lock of ``run_dir`` for the block (see :class:`RunLock`); within one
    process it is re-entrant, so ``train.py`` can take it before Hydra starts and the
    training run inside take it again."""
    key = os.path.realpath(run_dir)
    if key in _HELD:
        yield _HELD[key]
        return
    lock = RunLock(run_dir)
    lock.acquire()
    _HELD[key] = lock
    try:
        yield lock
    finally:
        del _HELD[key]
        lock.release()


# ----------------------------------------------------------------- whose files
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
    return (Path(run_dir) / "checkpoints" / "last.pt").is_file()




def unstarted_run(run_dir: str | os.PathLike) -> bool:
    """Whether ``run_dir`` holds a run killed before its first checkpoint (``kill -9``
    between its ``config.yaml`` and ``checkpoints/last.pt``; a Ctrl-C or an error
    there leaves nothing): ``config.yaml``, no checkpoint, no ``summary.json`` and no
    row in ``metrics.csv`` (rows come with their checkpoints, so a run whose
    checkpoints were removed is none). ``resume=`` starts it again from iteration 0."""
    run_dir = Path(run_dir)
    if not (run_dir / "config.yaml").is_file() or has_checkpoint(run_dir) \
            or (run_dir / "summary.json").exists():
        return False
    try:
        rows = (run_dir / "metrics.csv").read_text().splitlines()[1:]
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
        raise RunDirError(_taken_message(f"the run directory {run_dir}", Path(run_dir),
                                         others, resuming=False))


def _taken_message(what: str, path: Path, names: list[str], resuming: bool) -> str:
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


def _check_unused(key: str, path: Path, resuming: bool) -> None:
    """``key=path`` of the command line names a directory that is absent or empty;
    otherwise raises :class:`RunDirError`, naming the run that holds it if one does.
    Reads only: changes nothing in ``path``."""
    if path.exists() and not path.is_dir():
        raise RunDirError(f"{key}={path} is a file; expected a directory")
    names = foreign_files(path, ())
    if not names:
        return
    holder = None if os.path.realpath(path) in _HELD else _live_holder(path)
    if holder is not None:  # (this very command's resume=, if it holds the lock)
        raise RunDirError(f"{key}={path} is in use by {holder}, which holds "
                          f"{path / LOCK_FILE}")
    if not resuming and not foreign_files(path, _START_UP_FILES):
        return  # a start killed in its start-up: Hydra's files, no run's
    raise RunDirError(_taken_message(f"{key}={path}", path, names, resuming))


_START_UP_FILES = (*HYDRA_OWN_FILES, LOCK_FILE)
"""All that a start killed (``kill -9``) in its start-up leaves, before its
``config.yaml``: a new run may start in such a directory (Hydra writes its files
again), so that no kill leaves a directory neither a new run nor ``resume=`` takes."""


def _live_holder(run_dir: Path) -> Holder | str | None:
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


@contextlib.contextmanager
def _new_directory(key: str, path: Path, resuming: bool) -> Iterator[None]:
    """Holds the lock of the directory ``key=path`` names for a new run (or a sweep),
    made if missing; if the command fails, a directory left with nothing but Hydra's
    files of this call is removed."""
    ok = False
    try:
        with locked(path):
            # a run that started into it meanwhile
            others = foreign_files(path, (LOCK_FILE,) if resuming else _START_UP_FILES)
            if others:
                raise RunDirError(_taken_message(f"{key}={path}", path, others, resuming))
            try:
                yield
                ok = True
            except SystemExit as exit_:
                ok = exit_.code in (0, None)
                raise
    finally:
        if not ok:
            remove_if_fresh(path)


def _override(argv: Sequence[str], key: str) -> str | None:
    """The value of ``key=value`` on a Hydra command line (None if absent)."""
    for arg in argv:
        name, eq, value = arg.partition("=")
        if eq and name.lstrip("+") == key:
            return hydra_unescape(value)  # quotes and escapes as Hydra reads them
    return None


def claim_command_line(argv: Sequence[str]) -> contextlib.ExitStack:
    """Before Hydra starts (it writes ``.hydra/`` and ``train.log`` into the run
    directory first thing): checks and locks the directories a ``train.py`` command
    line names, and holds them until the returned stack is closed.

    - ``resume=<run>``: the run's lock. With ``-m`` the job may run in another process
      (a Slurm job, joblib's workers), which takes the lock itself: the run must
      only not be locked now;
    - ``hydra.run.dir=<dir>`` (or ``hydra.sweep.dir`` with ``-m``): it must be absent
      or empty; it is made, and its lock held (a run that starts into it at the same
      moment fails on the lock).

    Hydra's default directories carry the time and are made unique (see
    :func:`unused_path`); an interpolated value is left to the run's own check.

    Raises:
      RunDirError: a directory holds another run's files, or a run holds it.
    """
    multirun = any(a in ("-m", "--multirun") for a in argv) or (
        (_override(argv, "hydra.mode") or "").upper() == "MULTIRUN")
    resume = _override(argv, "resume")
    resuming = resume not in (None, "", "null", "None")
    stack = contextlib.ExitStack()
    try:
        if resuming and multirun:
            holder = _live_holder(Path(resume))
            if holder is not None:
                raise RunDirError(f"{resume} is in use by {holder}, which holds "
                                  f"{Path(resume) / LOCK_FILE}")
        elif resuming:
            stack.enter_context(locked(resume))
        key = "hydra.sweep.dir" if multirun else "hydra.run.dir"
        value = _override(argv, key)
        if value and "${" not in value and not multirun and not resuming \
                and _requeued_into(Path(value), argv):
            # a requeued job's own run: train() continues it if its config is this one
            stack.enter_context(locked(value))
        elif value and "${" not in value:
            _check_unused(key, Path(value), resuming)
            stack.enter_context(_new_directory(key, Path(value), resuming))
    except BaseException:
        stack.close()
        raise
    return stack


def _requeued_into(run_dir: Path, argv: Sequence[str]) -> bool:
    """Whether this is a requeued Slurm job (:func:`requeued`) given its own run
    directory again: one that holds a checkpoint, and whose Hydra files record this
    very command line's overrides (so Hydra rewrites them unchanged)."""
    if not (requeued() and has_checkpoint(run_dir)):
        return False
    import yaml
    try:
        recorded = yaml.safe_load((run_dir / ".hydra" / "overrides.yaml").read_text())
    except (OSError, yaml.YAMLError):
        return False
    given = [a for a in argv if not a.startswith(("-", "hydra.", "hydra/"))]
    return recorded == given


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
        made = _make_dirs(parent, "make the sweep directory")
        candidate, n = path, 0
        while True:
            try:
                os.mkdir(candidate)
                break
            except FileExistsError:
                n += 1
                candidate = f"{path}_{n}"
            except OSError as err:
                _remove_empty(parent, made)
                raise fs_error("make the sweep directory", Path(candidate), err
                               ) from None
        _CLAIMED[path] = candidate
    return _CLAIMED[path]


# ---------------------------------------------------------------- atomic files
def temporary_path(path: Path) -> Path:
    """A temporary name beside ``path`` of this writer's own (see
    :func:`remove_temporaries`)."""
    return path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp")


def write_text_atomic(path: str | os.PathLike, text: str) -> None:
    """Writes ``text`` to ``path`` through a temporary file and a rename."""
    path = Path(path)
    tmp = temporary_path(path)
    try:
        with open(tmp, "w", newline="") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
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


__all__ = ["HOST", "Holder", "LOCK_FILE", "RunDirError", "RunLock", "check_new_run",
           "claim_command_line", "claim_sweep_dir", "foreign_files", "has_checkpoint", "locked",
           "remove_temporaries", "requeued", "slurm_job", "temporary_path",
           "unstarted_run", "unused_path", "write_text_atomic"]
