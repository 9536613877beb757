"""Copies what a run directory needs to be committed and carried on in a later session.

    python -m neural_homeostat.runs.snapshot RUN_DIR DEST_DIR

Copies ``config.yaml``, ``metrics.csv`` and ``summary.json``; a run without
``summary.json`` (unfinished) also gets ``checkpoints/last.pt`` (about 1 MB), so that
``python train.py resume=DEST_DIR`` continues it exactly on a machine of the same CPU
kind (see docs/training.md, "What is exact on which machine").

A run may be writing while it is copied, and the copy is still one consistent state
of it: whether the run is finished is decided once, at the start; the checkpoint is
copied first (the run replaces it by a rename, so the copy is one whole file) and
loaded back; ``metrics.csv`` is copied after it and cut to its whole lines up to the
checkpoint's iteration (the run writes a row before its checkpoint, so the rows it
has are all there, and any later or half-written one is left out). The copy is made
into a fresh temporary folder and renamed into place, so a half-written snapshot
never replaces a whole one. A run that cannot give such a copy (no checkpoint yet, a
damaged one) is refused in one ``error:`` line, exit status 2, and nothing is written.
"""

from __future__ import annotations

import os
import shutil
import sys
import tempfile
from pathlib import Path
from typing import Sequence

from neural_homeostat.runs import checkpoint as ckpt
from neural_homeostat.runs.checkpoint import CheckpointError
from neural_homeostat.runs.files import RunDirError
from neural_homeostat.runs.layout import (CHECKPOINTS, CONFIG_FILE, LAST_CHECKPOINT,
                                          METRICS_FILE, SUMMARY_FILE, last_checkpoint)

FILES = (CONFIG_FILE, METRICS_FILE, SUMMARY_FILE)


def whole_rows(text: str, through: int | None) -> str:
    """``metrics.csv``'s ``text`` cut to its whole lines (each ending in a newline):
    the header and the rows of iterations up to ``through`` (None: all of them)."""
    lines = text.splitlines(keepends=True)
    if lines and not lines[-1].endswith("\n"):
        lines.pop()  # being written
    if through is None or not lines:
        return "".join(lines)
    header = lines[0].rstrip("\r\n").split(",")
    at = header.index("iteration") if "iteration" in header else 0
    kept = [lines[0]]
    for line in lines[1:]:
        fields = line.rstrip("\r\n").split(",")
        if len(fields) > at and fields[at].isdigit() and int(fields[at]) <= through:
            kept.append(line)
    return "".join(kept)


def _copy_checkpoint(run: Path, tmp: Path) -> int:
    """Copies ``run``'s ``last.pt`` into ``tmp`` and loads the copy; its iteration."""
    source = last_checkpoint(run)
    if not source.is_file():
        raise RunDirError(f"{run} has neither {SUMMARY_FILE} nor {source.relative_to(run)}"
                          f" (a run stopped before its first checkpoint): there is "
                          f"nothing to continue from; resume it first")
    (tmp / CHECKPOINTS).mkdir()
    shutil.copyfile(source, last_checkpoint(tmp))
    try:
        return int(ckpt.load(last_checkpoint(tmp))["iteration"])
    except CheckpointError as err:  # (named as the run's own file, not the copy)
        text = str(err).replace(str(last_checkpoint(tmp)), str(source))
        raise RunDirError(f"{text}; no snapshot written") from None


def snapshot(run: Path, dest: Path) -> list[str]:
    """Copies ``run`` to ``dest`` (replaced as a whole), one consistent state of it
    even while the run writes (see the module); the names copied.

    Raises:
      RunDirError: ``run`` holds no run, or none a snapshot can continue, or ``dest``
        is not a place for a snapshot; nothing is written then.
    """
    run, dest = Path(run), Path(dest)
    if not (run / CONFIG_FILE).is_file():
        raise RunDirError(f"{run} holds no run (no {CONFIG_FILE})")
    if dest.resolve() == run.resolve() or run.resolve() in dest.resolve().parents:
        raise RunDirError(f"{dest} is the run itself or inside it; name a folder outside")
    if dest.is_dir() and any(dest.iterdir()) and not (dest / CONFIG_FILE).is_file():
        raise RunDirError(f"{dest} holds files but no run; a snapshot replaces only an "
                          f"earlier snapshot (name a new or empty folder)")
    finished = (run / SUMMARY_FILE).is_file()
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{dest.name}.", dir=dest.parent))
    try:
        copied = []
        through = None if finished else _copy_checkpoint(run, tmp)
        for name in FILES:
            if name == SUMMARY_FILE and not finished:
                continue  # written meanwhile: the copy is of the checkpoint's state
            try:
                if name == METRICS_FILE:
                    text = (run / name).read_text()
                    (tmp / name).write_text(whole_rows(text, through))
                else:
                    shutil.copyfile(run / name, tmp / name)
            except FileNotFoundError:
                continue
            copied.append(name)
        if through is not None:
            copied.append(f"{CHECKPOINTS}/{LAST_CHECKPOINT}")
        old = None
        if dest.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{dest.name}.old.", dir=dest.parent))
            os.rename(dest, old / dest.name)
        os.rename(tmp, dest)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
    return copied


def main(argv: Sequence[str]) -> int:
    """The command: 0 with the names copied on stdout, or 2 with one ``error:`` line."""
    if len(argv) != 2:
        print("error: usage: python -m neural_homeostat.runs.snapshot RUN_DIR DEST_DIR",
              file=sys.stderr)
        return 2
    try:
        print(", ".join(snapshot(Path(argv[0]), Path(argv[1]))))
    except (RunDirError, OSError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
