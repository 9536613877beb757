"""Policy files: the part of a checkpoint that acting needs.

A policy file (:func:`write_policy_file`) holds the actor, the config's ``env``,
``reward`` and ``agent`` nodes, the iteration and frames, and a provenance record; a
few hundred kB (the package's pretrained agents are such files). :func:`read_policy_file`
gives back a payload that :func:`~neural_homeostat.training.policy.read_policy` and the
experiments read like a checkpoint's.
"""

from __future__ import annotations

import io
import os
from pathlib import Path
from typing import Any, Mapping, Optional

import torch

from neural_homeostat.runs.checkpoint import ACTOR
from neural_homeostat.runs.files import write_bytes_atomic


POLICY_FORMAT = "neural_homeostat-policy-1"
"""The ``format`` entry of a policy file."""

def write_policy_file(state: Mapping[str, Any], path: str | os.PathLike,
                      provenance: Mapping[str, Any]) -> Path:
    """Writes the policy of a loaded checkpoint ``state`` to ``path`` with
    ``provenance`` (run, command, frames, test episode length, ...)."""
    payload = {"format": POLICY_FORMAT, ACTOR: state[ACTOR],
               "config": {key: state["config"][key] for key in ("env", "reward", "agent")},
               "iteration": int(state["iteration"]), "frames": int(state["frames"]),
               "provenance": dict(provenance)}
    data = io.BytesIO()
    torch.save(payload, data)
    return write_bytes_atomic(path, data.getvalue())


def read_policy_file(path: str | os.PathLike) -> Optional[dict[str, Any]]:
    """The payload of a policy file, or None if ``path`` is not one (a checkpoint).

    Raises:
      ValueError: a policy file that lacks an entry.
    """
    try:
        raw = torch.load(path, map_location="cpu", weights_only=True)
    except Exception:  # not a plain torch file (a checkpoint, or damaged)
        return None
    if not (isinstance(raw, dict) and raw.get("format") == POLICY_FORMAT):
        return None
    missing = [k for k in (ACTOR, "config", "iteration") if k not in raw]
    if missing:
        raise ValueError(f"policy file {path} lacks {', '.join(missing)}")
    return raw


__all__ = ["POLICY_FORMAT", "read_policy_file", "write_policy_file"]
