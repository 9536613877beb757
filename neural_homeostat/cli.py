"""Small helpers shared by the command-line entry points (``key=value`` arguments)."""

from __future__ import annotations

import dataclasses
import os
import sys
from pathlib import Path
from typing import Sequence, TypeVar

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


__all__ = ["OUTPUT_FILES", "UsageError", "check_writable", "parse_args", "run_main"]
