"""Shared fixtures: configs composed from ``conf/`` with Hydra's compose API."""

from __future__ import annotations

from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import DictConfig

from neural_homeostat.training import register_configs

CONF = Path(__file__).resolve().parents[2] / "conf"


def _compose(*overrides: str, experiment: str | None = "tiny") -> DictConfig:
    register_configs()
    chosen = [] if experiment is None else [f"experiment={experiment}"]
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return compose("config", overrides=[*chosen, *overrides])


@pytest.fixture
def conf_dir() -> Path:
    """The repository's ``conf/``."""
    return CONF


@pytest.fixture
def compose_config():
    """``compose_config(*overrides, experiment="tiny")``: the config train.py would get
    (``experiment=None`` leaves the default experiment)."""
    return _compose
