"""``train.py``'s command line through Hydra: its override grammar, its errors as one
line, and the directories a command line names, checked and locked before Hydra
writes in them.

- :func:`hydra_value` / :func:`hydra_unescape`: a path written for, and read back from,
  Hydra's override grammar (``resume=multirun/.../0_reward=shaped``).
- :func:`run_hydra`: Hydra's own errors (an unknown key, group option or value type, a
  bad sweep) end in one ``error: ...`` line and exit status 2, and a refused command
  leaves none of the directories it made (:func:`remove_fresh_hydra_dirs`).
- :func:`resolve_resume` and :func:`claim_command_line`: ``resume=`` and
  ``hydra.run.dir=`` / ``hydra.sweep.dir=`` checked, and their locks held, before
  Hydra starts (see :mod:`neural_homeostat.runs`).
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import sys
from pathlib import Path
from typing import Any, Callable, Sequence

from neural_homeostat.cli import UsageError
from neural_homeostat.runs import checkpoint as ckpt
from neural_homeostat.runs.directory import (check_unused, has_checkpoint, new_directory,
                                             unstarted_run)
from neural_homeostat.runs.files import RunDirError, remove_if_fresh
from neural_homeostat.runs.layout import CHECKPOINTS, LOCK_FILE
from neural_homeostat.runs.lock import live_holder, locked, requeued


# ------------------------------------------------------- Hydra's override grammar
_HYDRA_ESCAPED = re.compile(r"[\\()\[\]{}:=, \t]")
"""The characters Hydra's grammar wants escaped in an unquoted value."""

def _parse_hydra_value(text: str) -> Any:
    from hydra.core.override_parser.overrides_parser import OverridesParser
    override = OverridesParser.create().parse_override(f"key={text}")
    return None if override.is_sweep_override() else override.value()


def hydra_value(value: str) -> str:
    """``value`` written as a Hydra override's value that Hydra parses back to exactly
    the string ``value``: special characters (``= , : ( ) [ ] { }``, spaces,
    backslashes) escaped, or, where escaping is not enough (quotes, ``~``, ``#``,
    non-ASCII letters; a value Hydra would read as a number, a bool or null), the
    value in single quotes. ``resume=`` of a sweep job's directory
    (``multirun/.../0_reward=shaped``) needs this. Raises :class:`UsageError` for the
    rare value Hydra cannot be given at all."""
    escaped = _HYDRA_ESCAPED.sub(lambda m: "\\" + m.group(0), value)
    quoted = re.sub(r"(\\*)'", lambda m: m.group(1) * 2 + "\\'", value)
    quoted = "'" + re.sub(r"(\\+)$", lambda m: m.group(1) * 2, quoted) + "'"
    for candidate in (value, escaped, quoted):
        try:
            if _parse_hydra_value(candidate) == value:
                return candidate
        except Exception:  # Hydra's grammar errors  # pylint: disable=broad-except
            continue
    raise UsageError(f"{value!r} cannot be passed through Hydra's command line")


def hydra_unescape(text: str) -> str:
    """What Hydra reads from an override's value ``text`` (quotes and escapes
    removed), as a string; ``text`` itself if it is not a plain value Hydra parses
    (a sweep ``a,b``, a grammar error)."""
    try:
        value = _parse_hydra_value(text)
    except Exception:  # pylint: disable=broad-except
        return text
    return text if value is None or isinstance(value, (list, dict)) else str(value)


# --------------------------------------------------------- Hydra's errors, one line
_HYDRA_NOISE = ("Set the environment variable HYDRA_FULL_ERROR", "full_key:",
                "object_type=", "reference_type=", "To append to your config use",
                "Available options in", "Traceback (most recent call last)")


def summarise_hydra_error(text: str) -> str:
    """One line out of what Hydra prints for a bad command line: its message without
    the hints, the stack trace and the key/type details (which the message repeats)."""
    lines = [line.strip() for line in text.splitlines()]
    if "Traceback (most recent call last):" in lines:  # an exception Hydra did not report
        tail = [line for line in lines if line and not line.startswith(("File ", "^"))]
        lines = tail[-1:]
    keep = [line for line in lines
            if line and not line.startswith(_HYDRA_NOISE) and not text.count("\t" + line)]
    if not keep:
        return "the command line could not be composed into a config"
    message = keep[0].rstrip(".")
    if len(keep) > 1 and not keep[0].startswith("In '"):
        message += ": " + keep[1]
    options, listing = [], False
    for line in text.splitlines():
        if line.startswith("Available options in"):
            listing = True
        elif listing and line.startswith("\t"):
            options.append(line.strip())
        elif listing:
            break
    if options:
        message += " (options: " + ", ".join(options) + ")"
    return message


class _HeldStderr(io.TextIOBase):
    """Stands in for ``sys.stderr``: holds what is written until :meth:`release`, then
    passes everything through to the real stream."""

    def __init__(self, real: Any) -> None:
        self.real, self.held, self.released = real, io.StringIO(), False

    def write(self, text: str) -> int:
        return (self.real if self.released else self.held).write(text)

    def flush(self) -> None:
        if self.released:
            self.real.flush()

    def release(self) -> None:
        if not self.released:
            self.released = True
            self.real.write(self.held.getvalue())
            self.real.flush()

    def isatty(self) -> bool:
        return self.real.isatty()

    def fileno(self) -> int:
        return self.real.fileno()

_held: _HeldStderr | None = None

def _hydra_dirs(argv: Sequence[str]) -> list[Path]:
    """The run and sweep directories a Hydra command line names, or else Hydra's
    default ones that appeared since this process started."""
    named = [Path(arg.split("=", 1)[1]) for arg in argv
             if arg.startswith(("hydra.run.dir=", "hydra.sweep.dir="))]
    if named:
        return named
    found = []
    for pattern in ("runs/*/*", "multirun/*/*", "outputs/*/*"):
        found += [p for p in Path.cwd().glob(pattern) if p.is_dir()]
    return found


def remove_fresh_hydra_dirs(argv: Sequence[str]) -> None:
    """Removes the run and sweep directories of a Hydra command line (``argv``) that
    this process made and that hold nothing but Hydra's own files
    (:func:`remove_if_fresh`): what a refused command leaves of them."""
    for path in _hydra_dirs(argv):
        remove_if_fresh(path)


def hydra_job_started() -> None:
    """Called first thing by a ``@hydra.main`` function run under :func:`run_hydra`:
    from here on, errors and output are the job's own and pass through unchanged."""
    if _held is not None:
        _held.release()


def run_hydra(main: Callable[[], Any]) -> int:
    """Runs a ``@hydra.main`` entry point; Hydra's own errors (an unknown key, group
    option or value type on the command line, a bad sweep) end in one ``error: ...``
    line and exit status 2 instead of Hydra's several lines and status 1.

    Errors after the job has started (see :func:`hydra_job_started`) are left as they
    are. ``NEURAL_HOMEOSTAT_DEBUG=1`` or ``HYDRA_FULL_ERROR=1`` turns this off.
    """
    global _held
    if os.environ.get("NEURAL_HOMEOSTAT_DEBUG") or os.environ.get("HYDRA_FULL_ERROR") == "1":
        main()
        return 0
    real = held = sys.stderr
    held = _held = _HeldStderr(real)
    sys.stderr = held
    message = None
    try:
        main()
    except SystemExit as exit_:
        if held.released or exit_.code in (0, None):
            raise
        text = held.held.getvalue()
        message = (text.strip() if exit_.code == 2 and text.startswith("error:")
                   else f"error: {summarise_hydra_error(text)}")
    except Exception as err:  # raised before the job started: a bad command line
        if held.released:
            raise
        message = f"error: {summarise_hydra_error(held.held.getvalue() + str(err))}"
    finally:
        sys.stderr = real
        _held = None
        if message is None:
            held.release()
    if message is None:
        return 0
    remove_fresh_hydra_dirs(sys.argv[1:])
    real.write(message.splitlines()[0] + "\n")
    return 2


# -------------------------------------------------- the directories a command names
def resolve_resume(argv: list[str]) -> None:
    """Checks ``resume=`` before Hydra makes any directory, and accepts the run
    directory, its ``checkpoints/`` folder or its ``checkpoints/last.pt``: the argument
    is rewritten to the run directory, written for Hydra's grammar. The directory may be
    given as the shell hands it over (``resume=multirun/.../0_reward=shaped``, a space
    in it: what ``runtime.interrupted`` prints, quoted with shlex) or in Hydra's own
    syntax (escaped, or in quotes). Raises CheckpointError naming what is wrong."""
    for i, arg in enumerate(argv):
        key, _, value = arg.partition("=")
        if key.lstrip("+") != "resume" or value in ("", "null", "None"):
            continue
        path = Path(value)
        if not path.exists():  # not a path as given: maybe one in Hydra's syntax
            path = Path(hydra_unescape(value))
            if not path.exists():
                path = Path(value)
        if path.is_file():
            if path.name != ckpt.LAST or path.parent.name != CHECKPOINTS:
                raise ckpt.CheckpointError(f"resume={value}: a run continues from its "
                                      f"checkpoints/{ckpt.LAST}; give the run directory")
            path = path.parent.parent
        elif path.is_dir() and path.name == CHECKPOINTS:
            path = path.parent
        if not (ckpt.checkpoint_dir(path) / ckpt.LAST).is_file() \
                and not unstarted_run(path):  # (killed before its first checkpoint)
            raise ckpt.CheckpointError(f"no checkpoint at {ckpt.checkpoint_dir(path) / ckpt.LAST}"
                                  f" (resume={value})")
        try:
            argv[i] = f"{key}={hydra_value(str(path))}"
        except UsageError as err:
            raise ckpt.CheckpointError(f"resume={value}: {err}") from None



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
            holder = live_holder(Path(resume))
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
            check_unused(key, Path(value), resuming)
            stack.enter_context(new_directory(key, Path(value), resuming))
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


__all__ = ["claim_command_line", "hydra_job_started", "hydra_unescape", "hydra_value",
           "remove_fresh_hydra_dirs", "resolve_resume", "run_hydra",
           "summarise_hydra_error"]
