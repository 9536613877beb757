"""Checkpoints of a training run: written atomically, checksummed, read back with a
clear error.

A checkpoint file holds ``{"format", "sha256", "data"}``: ``data`` is the bytes of the
payload as ``torch.save`` wrote them and ``sha256`` their digest, so a file damaged on
disk is reported as corrupt instead of loading with changed numbers (torch itself does
not check). Files of the first format (the payload itself, no checksum) still load.
Both levels are loaded with ``weights_only=True`` (tensors, numbers, strings, lists
and dicts only). The payload is a plain dictionary:

- ``format``: :data:`FORMAT`;
- ``iteration``: iterations completed; ``frames``: environment steps collected;
- ``actor``, ``critic``, ``optimizer``: state dicts;
- ``counters``: cumulative training statistics (deaths, physics errors, episodes)
  and ``recent_lengths``, the episode lengths behind the progress bar;
- ``rng``: the torch, numpy and python generator states at the save;
- ``seeds``: the run's seed and the environment seed the collector started from;
- ``config``: the resolved config of the run (a plain dict);
- ``machines``: the kinds of machine the run ran on, the one it started on first
  (``neural_homeostat.training.runtime.machine_kind``; absent in older checkpoints,
  and not required).
"""

from __future__ import annotations

import hashlib
import io
import os
import random
from pathlib import Path
from typing import Any

import numpy as np
import torch

from neural_homeostat.runs.files import write_bytes_atomic
from neural_homeostat.runs.layout import LAST_CHECKPOINT, checkpoint_dir

FORMAT = 2
"""Version of the checkpoint layout (1: the payload itself; 2: checksummed bytes)."""

LAST = LAST_CHECKPOINT
"""File name of the newest checkpoint in ``<run>/checkpoints/``."""
ACTOR = "actor"
"""The checkpoint key of the actor's state dict."""


class CheckpointError(RuntimeError):
    """A checkpoint that is missing, unreadable or not one of ours."""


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
    inner = io.BytesIO()
    torch.save({"format": FORMAT, **payload}, inner)
    data = inner.getvalue()
    outer = io.BytesIO()
    torch.save({"format": FORMAT, "sha256": hashlib.sha256(data).hexdigest(),
                "data": torch.frombuffer(bytearray(data), dtype=torch.uint8)}, outer)
    return write_bytes_atomic(path, outer.getvalue())


def _torch_load(source, path: Path, map_location) -> Any:
    try:
        return torch.load(source, map_location=map_location, weights_only=True)
    except Exception as err:  # torch raises several types for a damaged file
        text = str(err).strip()
        first = text.splitlines()[0] if text else type(err).__name__
        raise CheckpointError(f"checkpoint {path} is corrupt or unreadable ({first})"
                              ) from None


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
    payload = _torch_load(path, path, map_location)
    if isinstance(payload, dict) and payload.get("format") == FORMAT:
        data = payload.get("data")
        if not isinstance(data, torch.Tensor) or "sha256" not in payload:
            raise CheckpointError(f"checkpoint {path} is corrupt (no checksummed data)")
        raw = data.numpy().tobytes()
        if hashlib.sha256(raw).hexdigest() != payload["sha256"]:
            raise CheckpointError(f"checkpoint {path} is corrupt (its checksum does not "
                                  "match its contents)")
        payload = _torch_load(io.BytesIO(raw), path, map_location)
    if not isinstance(payload, dict) or payload.get("format") not in (1, FORMAT):
        raise CheckpointError(f"{path} is not a neural_homeostat checkpoint "
                              f"(format {FORMAT})")
    missing = [k for k in REQUIRED if k not in payload]
    if missing:
        raise CheckpointError(f"checkpoint {path} lacks {', '.join(missing)}")
    return payload


__all__ = ["ACTOR", "CheckpointError", "FORMAT", "LAST", "checkpoint_dir", "load",
           "rng_state", "save", "set_rng_state"]
