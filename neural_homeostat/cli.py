"""Small helpers shared by the command-line entry points (``key=value`` arguments)."""

from __future__ import annotations

import dataclasses
import os
import sys
from typing import Sequence, TypeVar

from omegaconf import OmegaConf
from omegaconf.errors import OmegaConfBaseException

T = TypeVar("T")


class UsageError(Exception):
    """A bad command line or option; printed as one line, exit status 2."""


def parse_args(schema: type[T], argv: Sequence[str]) -> T:
    """Parses ``key=value`` arguments into the dataclass ``schema``, checking types."""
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
        return OmegaConf.to_object(merged)
    except OmegaConfBaseException as e:
        key = getattr(e, "full_key", None)
        first = str(e).splitlines()[0]
        raise UsageError(f"{key}: {first}" if key else first) from None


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
