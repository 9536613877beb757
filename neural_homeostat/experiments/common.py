"""What every experiment command shares: its output folder, its record, its progress bar.

Each command writes into ``out=<folder>``: its data (CSV, NPZ, JSON), its figure
(PNG) and ``command.json``, which records the command's arguments, the agents it
ran, the package version and the wall time in seconds.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
import time
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np
from tqdm import tqdm

COMMAND_FILE = "command.json"


def check_options(cfg: Any) -> Any:
    """Checks a command's choice options before anything is loaded or written (an
    ``exploration`` and an ``integrator`` field, where the command has them); returns
    ``cfg``."""
    exploration = getattr(cfg, "exploration", None)
    if exploration is not None:
        from neural_homeostat.experiments.driving.agent import exploration_type
        exploration_type(exploration)
    integrator = getattr(cfg, "integrator", None)
    if integrator is not None:
        from neural_homeostat.composer.tasks.config import integrator_name
        integrator_name(integrator)
    return cfg


def prepare_out(out: str | Path) -> Path:
    """Creates the output folder (and its parents); returns it."""
    path = Path(out)
    path.mkdir(parents=True, exist_ok=True)
    return path


def _jsonable(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return _jsonable(dataclasses.asdict(value))
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, (np.floating, float)):
        v = float(value)
        return None if math.isnan(v) or math.isinf(v) else v
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, Path):
        return str(value)
    return value


def write_json(path: str | Path, payload: Any) -> Path:
    """Writes ``payload`` as indented JSON (NaN and inf become null)."""
    path = Path(path)
    path.write_text(json.dumps(_jsonable(payload), indent=2) + "\n")
    return path


class Stopwatch:
    """Wall time since construction, in seconds."""

    def __init__(self) -> None:
        self.start = time.perf_counter()

    @property
    def seconds(self) -> float:
        return time.perf_counter() - self.start


def write_command(out: Path, name: str, cfg: Any, wall_s: float,
                  agents: Iterable[Any] = (), keep_unchanged: bool = False,
                  **extra: Any) -> Path:
    """Writes ``command.json``: what ran, on which agents, and how long it took.

    ``keep_unchanged``: the command's outputs came out as they were, so a
    ``command.json`` that says the same apart from the wall time is left as it is (a
    command rerun on unchanged inputs leaves a git tree clean)."""
    from neural_homeostat import __version__
    payload = {
        "command": f"python -m neural_homeostat.experiments.{name}",
        "config": cfg,
        "agents": [{"checkpoint": str(a.source), "task": a.task, "reward": a.reward.name,
                    "iteration": a.iteration} for a in agents],
        "version": __version__,
        "wall_time_s": round(float(wall_s), 3),
        **extra,
    }
    path = out / COMMAND_FILE
    if keep_unchanged and path.is_file():
        try:
            stored = json.loads(path.read_text())
        except (OSError, ValueError):
            stored = None
        if isinstance(stored, dict) and _without_wall_time(stored) == _without_wall_time(
                _jsonable(payload)):
            return path
    return write_json(path, payload)


def _without_wall_time(payload: Mapping[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in payload.items() if k != "wall_time_s"}


def progress(total: int, desc: str, enabled: bool = True, unit: str = "step") -> tqdm:
    """A progress bar on stderr (``enabled=False`` hides it)."""
    return tqdm(total=total, desc=desc, unit=unit, disable=not enabled,
                dynamic_ncols=True, file=sys.stderr, smoothing=0.1)


def single_thread() -> None:
    """One torch thread: the networks are small and the batches short, so more threads
    only contend with the physics (measured: 3x slower on two busy cores)."""
    import torch
    torch.set_num_threads(1)


def positive(name: str, value: int) -> None:
    """Raises a one-line ``ValueError`` unless ``value >= 1``."""
    if value < 1:
        raise ValueError(f"{name} must be >= 1, got {value}")


__all__ = ["COMMAND_FILE", "Stopwatch", "positive", "prepare_out", "progress",
           "single_thread", "write_command", "write_json"]
