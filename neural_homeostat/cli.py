"""Small helpers shared by the command-line entry points (``key=value`` arguments)."""

from __future__ import annotations

import dataclasses
import io
import os
import re
import shlex
import shutil
import sys
import time
from pathlib import Path
from typing import Any, Callable, Sequence, TypeVar

from omegaconf import OmegaConf
from omegaconf.errors import OmegaConfBaseException

T = TypeVar("T")


class UsageError(Exception):
    """A bad command line or option; printed as one line, exit status 2."""


OUTPUT_FILES = ("video",)
"""Fields of a command's schema that name a file it will write (besides ``out``)."""


def check_writable(key: str, path: str | os.PathLike, folder: bool) -> None:
    """Checks before any work that ``path`` (a folder if ``folder``) can be written:
    its nearest existing ancestor is a folder this process can create files in, and
    the path is not a file where a folder is wanted or the other way round. Creates
    nothing; raises :class:`UsageError` naming ``key``."""
    import tempfile

    target = Path(path)
    if target.exists() and target.is_dir() != folder:
        kind = "a folder" if target.is_dir() else "a file"
        raise UsageError(f"{key}={path} is {kind}; expected {'a folder' if folder else 'a file'}")
    if target.exists() and not folder and not os.access(target, os.W_OK):
        raise UsageError(f"{key}={path} cannot be written (permission denied)")
    ancestor = (target if folder else target.parent).absolute()
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise UsageError(f"{key}={path} cannot be written: {ancestor} is a file")
    try:
        with tempfile.TemporaryFile(dir=ancestor):
            pass
    except OSError as err:
        raise UsageError(f"{key}={path} cannot be written ({err.strerror or err})"
                         ) from None


def parse_args(schema: type[T], argv: Sequence[str]) -> T:
    """Parses ``key=value`` arguments into the dataclass ``schema``, checking types,
    and checks up front that its output paths (``out``, ``video``) can be written."""
    for arg in argv:
        if arg in ("-h", "--help"):
            fields = dataclasses.fields(schema)
            print(f"usage: key=value ...  ({schema.__doc__.strip().splitlines()[0]})")
            for f in fields:
                print(f"  {f.name}={f.default!r}")
            raise SystemExit(0)
        if "=" not in arg:
            raise UsageError(f"expected key=value, got {arg!r}")
    try:
        merged = OmegaConf.merge(OmegaConf.structured(schema),
                                 OmegaConf.from_dotlist(list(argv)))
        cfg = OmegaConf.to_object(merged)
    except OmegaConfBaseException as e:
        key = getattr(e, "full_key", None)
        first = str(e).splitlines()[0]
        raise UsageError(f"{key}: {first}" if key else first) from None
    defaults = {f.name: f.default for f in dataclasses.fields(schema)}
    for key in ("out", *OUTPUT_FILES):
        value = getattr(cfg, key, None)
        if isinstance(value, str) and value:
            # ``out`` is a folder unless the command's default names a file (trace.npz)
            default = defaults.get(key)
            # (or the schema says so with a class attribute ``OUT_IS_FILE = True``)
            folder = key == "out" and not getattr(schema, "OUT_IS_FILE", False) \
                and not (isinstance(default, str) and Path(default).suffix)
            check_writable(key, value, folder)
    return cfg


def run_main(main, argv: Sequence[str] | None = None) -> int:
    """Runs ``main(argv)``; bad input ends in ``error: ...`` and exit status 2.

    Set ``NEURAL_HOMEOSTAT_DEBUG=1`` to see the full traceback instead.
    """
    try:
        main(list(sys.argv[1:] if argv is None else argv))
    except (UsageError, ValueError, TypeError, FileNotFoundError) as e:
        if os.environ.get("NEURAL_HOMEOSTAT_DEBUG"):
            raise
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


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


def resume_command(run_dir: str | os.PathLike) -> str:
    """The command that continues the run in ``run_dir``, quoted for a POSIX shell;
    ``train.py`` accepts the directory as the shell hands it over (see
    :func:`hydra_value`)."""
    return f"python train.py {shlex.quote(f'resume={run_dir}')}"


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

STARTED = time.time()
"""When this process started (imported this module), in seconds since the epoch."""

HYDRA_OWN_FILES = frozenset({".hydra", "train.log", "multirun.yaml"})
"""What Hydra itself writes into a run or sweep directory before the job runs."""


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
