"""Tiny trained agents (the real training loop, ``experiment=tiny``) and command runs."""

from __future__ import annotations

import struct
from pathlib import Path
from typing import Callable, Sequence

import pytest
import torch
from hydra import compose, initialize_config_dir

from neural_homeostat.cli import run_main
from neural_homeostat.training import register_configs, train

CONF = Path(__file__).resolve().parents[2] / "conf"


def _train_tiny(run_dir: Path, *overrides: str) -> Path:
    """Trains ``experiment=tiny`` (seconds) into ``run_dir``; returns it."""
    register_configs()
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose("config", overrides=["experiment=tiny", *overrides])
    threads = torch.get_num_threads()
    try:
        train(cfg, run_dir=run_dir)
    finally:
        torch.set_num_threads(threads)
    return run_dir


@pytest.fixture(scope="session")
def tiny_runs(tmp_path_factory) -> dict[str, Path]:
    """One tiny run per task: ``{"trp": run_dir, "thermal": run_dir}``."""
    root = tmp_path_factory.mktemp("runs")
    return {"trp": _train_tiny(root / "trp_shaped"),
            "thermal": _train_tiny(root / "thermal_shaped", "env=thermal")}


def _command(main: Callable[[Sequence[str]], None], *argv: str) -> int:
    """Runs a command's ``main`` as the shell would (exit status), keeping torch's
    thread count as it was."""
    threads = torch.get_num_threads()
    try:
        return run_main(main, list(argv))
    finally:
        torch.set_num_threads(threads)


def _assert_png(path: Path, min_bytes: int = 10_000, min_side: int = 300) -> None:
    """``path`` is a PNG of at least ``min_bytes`` and ``min_side`` pixels a side."""
    data = Path(path).read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
    assert data[12:16] == b"IHDR"
    width, height = struct.unpack(">II", data[16:24])
    assert min(width, height) >= min_side, (width, height)
    assert len(data) >= min_bytes, f"{path} has only {len(data)} bytes"


@pytest.fixture(scope="session")
def train_tiny():
    """``train_tiny(run_dir, *overrides)``: a tiny training run, in seconds."""
    return _train_tiny


@pytest.fixture
def command():
    """``command(module.main, "key=value", ...)`` -> exit status."""
    return _command


@pytest.fixture
def assert_png():
    """``assert_png(path)``: a valid PNG of non-trivial size."""
    return _assert_png


@pytest.fixture(scope="session")
def results_dir(tiny_runs, tmp_path_factory) -> Path:
    """Every command run once on the tiny agents, each into ``<results>/<command>``
    (the layout the notebooks read); TRP and thermal clamping share ``clamping/``."""
    import shutil

    from neural_homeostat.experiments import (clamping, evaluate, perturbation,
                                              sweep_report, trace)
    out = tmp_path_factory.mktemp("results")
    sweep = tmp_path_factory.mktemp("sweep")
    for i, (name, run) in enumerate(sorted(tiny_runs.items())):
        shutil.copytree(run, sweep / f"{i}_env={name}")
    trp, thermal = tiny_runs["trp"], tiny_runs["thermal"]
    calls = [
        (evaluate.main, [f"run={trp}", "episodes=3", "max_steps=40"], "evaluate"),
        (sweep_report.main, [f"sweep={sweep}"], "sweep_report"),
        (trace.main, [f"run={trp}", "steps=120"], "trace"),
        (clamping.main, [f"run={trp},{trp}", "grid=3", "trials=2", "max_steps=6",
                         "batch=8"], "clamping"),
        (clamping.main, [f"run={thermal}", "runs=2", "steps=60"], "clamping"),
        (perturbation.main, [f"run={thermal}", "runs=2", "steps=60", "at_step=20"],
         "perturbation"),
    ]
    for main, argv, folder in calls:
        assert _command(main, *argv, f"out={out / folder}", "progress=false") == 0, argv
    return out
