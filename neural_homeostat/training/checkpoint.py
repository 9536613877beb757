"""Checkpoints of a training run: written atomically, read back with a clear error.

A checkpoint is a plain dictionary saved with ``torch.save`` and loaded with
``weights_only=True`` (tensors, numbers, strings, lists and dicts only):

- ``format``: :data:`FORMAT`;
- ``iteration``: iterations completed; ``frames``: environment steps collected;
- ``actor``, ``critic``, ``optimizer``: state dicts;
- ``counters``: cumulative training statistics (deaths, physics errors, episodes)
  and ``recent_lengths``, the episode lengths behind the progress bar;
- ``rng``: the torch, numpy and python generator states at the save;
- ``seeds``: the run's seed and the environment seed the collector started from;
- ``config``: the resolved config of the run (a plain dict).
"""

from __future__ import annotations

import os
import random
from pathlib import Path
from typing import Any

import numpy as np
import torch

FORMAT = 1
"""Version of the checkpoint layout."""

LAST = "last.pt"
"""File name of the newest checkpoint in ``<run>/checkpoints/``."""


class CheckpointError(RuntimeError):
    """A checkpoint that is missing, unreadable or not one of ours."""


def checkpoint_dir(run_dir: str | os.PathLike) -> Path:
    return Path(run_dir) / "checkpoints"


def rng_state() -> dict[str, Any]:
    """The global torch, numpy and python generator states, as checkpoint-safe types."""
    kind, keys, pos, has_gauss, cached = np.random.get_state()
    version, state, gauss = random.getstate()
    out = {
        "torch": torch.get_rng_state(),
        "numpy": {"kind": kind, "keys": torch.from_numpy(keys.astype(np.int64)),
                  "pos": int(pos), "has_gauss": int(has_gauss), "cached": float(cached)},
        "python": {"version": version, "state": list(state), "gauss": gauss},
    }
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        out["cuda"] = torch.cuda.get_rng_state_all()
    return out


def set_rng_state(state: dict[str, Any]) -> None:
    """Restores what :func:`rng_state` returned."""
    torch.set_rng_state(state["torch"])
    n = state["numpy"]
    np.random.set_state((n["kind"], n["keys"].numpy().astype(np.uint32), n["pos"],
                         n["has_gauss"], n["cached"]))
    p = state["python"]
    random.setstate((p["version"], tuple(p["state"]), p["gauss"]))
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def save(path: str | os.PathLike, payload: dict[str, Any]) -> Path:
    """Writes ``payload`` to ``path`` atomically (a temporary file, then a rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "wb") as f:
        torch.save({"format": FORMAT, **payload}, f)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    return path


REQUIRED = ("iteration", "frames", "actor", "critic", "optimizer", "counters", "rng",
            "seeds", "config")


def load(path: str | os.PathLike, map_location: str | torch.device = "cpu"
         ) -> dict[str, Any]:
    """Reads a checkpoint written by :func:`save`.

    Raises:
      CheckpointError: the file is missing, cannot be read (truncated, corrupt) or
        lacks an entry; the message names the file.
    """
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"no checkpoint at {path}")
    try:
        payload = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as err:  # torch raises several types for a damaged file
        text = str(err).strip()
        first = text.splitlines()[0] if text else type(err).__name__
        raise CheckpointError(f"checkpoint {path} is corrupt or unreadable ({first})"
                              ) from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise CheckpointError(f"{path} is not a neural_homeostat checkpoint "
                              f"(format {FORMAT})")
    missing = [k for k in REQUIRED if k not in payload]
    if missing:
        raise CheckpointError(f"checkpoint {path} lacks {', '.join(missing)}")
    return payload


__all__ = ["CheckpointError", "FORMAT", "LAST", "checkpoint_dir", "load",
           "rng_state", "save", "set_rng_state"]
