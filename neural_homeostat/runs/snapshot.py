"""Copies what a run directory needs to be committed and carried on in a later session.

    python -m neural_homeostat.runs.snapshot RUN_DIR DEST_DIR

Copies ``config.yaml``, ``metrics.csv`` and ``summary.json``; a run without
``summary.json`` (unfinished) also gets ``checkpoints/last.pt`` (about 1 MB), so that
``python train.py resume=DEST_DIR`` continues it exactly on a machine of the same CPU
kind (see docs/training.md, "What is exact on which machine"). The copy is made into a fresh
temporary folder and renamed into place, so a half-written snapshot never replaces a
whole one.
"""

from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path

from neural_homeostat.runs.layout import (CHECKPOINTS, CONFIG_FILE, LAST_CHECKPOINT,
                                          METRICS_FILE, SUMMARY_FILE, last_checkpoint)

FILES = (CONFIG_FILE, METRICS_FILE, SUMMARY_FILE)


def snapshot(run: Path, dest: Path) -> list[str]:
    """Copies ``run`` to ``dest`` (replaced as a whole); the names copied."""
    if not (run / CONFIG_FILE).is_file():
        raise SystemExit(f"error: {run} holds no run (no config.yaml)")
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{dest.name}.", dir=dest.parent))
    copied = []
    for name in FILES:
        if (run / name).is_file():
            shutil.copy2(run / name, tmp / name)
            copied.append(name)
    if not (run / SUMMARY_FILE).is_file():
        (tmp / CHECKPOINTS).mkdir()
        shutil.copy2(last_checkpoint(run), last_checkpoint(tmp))
        copied.append(f"{CHECKPOINTS}/{LAST_CHECKPOINT}")
    if dest.exists():
        shutil.rmtree(dest)
    tmp.rename(dest)
    return copied


if __name__ == "__main__":
    if len(sys.argv) != 3:
        raise SystemExit("usage: python -m neural_homeostat.runs.snapshot RUN_DIR DEST_DIR")
    print(", ".join(snapshot(Path(sys.argv[1]), Path(sys.argv[2]))))
