"""Test-wide set-up: headless rendering before anything imports dm_control; configs
composed from ``conf/`` with Hydra's compose API; a Ctrl-C at a chosen iteration."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

from pathlib import Path  # noqa: E402

import pytest  # noqa: E402
from hydra import compose, initialize_config_dir  # noqa: E402
from omegaconf import DictConfig  # noqa: E402

CONF = Path(__file__).resolve().parents[1] / "conf"


def _compose(*overrides: str, experiment: str | None = "tiny") -> DictConfig:
    from neural_homeostat.training import register_configs

    register_configs()
    chosen = [] if experiment is None else [f"experiment={experiment}"]
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return compose("config", overrides=[*chosen, *overrides])


@pytest.fixture
def conf_dir() -> Path:
    """The repository's ``conf/``."""
    return CONF


@pytest.fixture(scope="session")
def compose_config():
    """``compose_config(*overrides, experiment="tiny")``: the config train.py would get
    (``experiment=None`` leaves the default experiment)."""
    return _compose


@pytest.fixture
def interrupt_at(monkeypatch):
    """``interrupt_at(iteration, patch=monkeypatch)``: Ctrl-C at the start of
    ``iteration`` (0-based) of the next training run, as a user would press it."""
    from neural_homeostat.training import loop
    from neural_homeostat.training.schedule import Stream

    def arm(iteration: int, patch=monkeypatch) -> None:
        real = loop.derive_seed

        def seed(root, stream, k=0):
            # Every iteration seeds its update's stream first thing, whatever its
            # learning-rate schedule.
            if stream == Stream.TRAIN_TORCH and k == iteration:
                raise KeyboardInterrupt
            return real(root, stream, k)
        patch.setattr(loop, "derive_seed", seed)
    return arm


@pytest.fixture
def straight_and_resumed(compose_config, tmp_path, monkeypatch, interrupt_at):
    """``straight_and_resumed(*overrides, at=2)``: trains the run of ``overrides``
    straight through into ``tmp_path/straight``, and again into ``tmp_path/resumed``
    stopped by Ctrl-C at the start of iteration ``at`` and resumed from its checkpoint
    (``resume=``); returns both run directories."""
    from neural_homeostat.training import TrainingInterrupted, train

    def run(*overrides: str, at: int = 2) -> tuple[Path, Path]:
        straight, resumed = tmp_path / "straight", tmp_path / "resumed"
        train(compose_config(*overrides), straight)
        interrupt_at(at)
        with pytest.raises(TrainingInterrupted):
            train(compose_config(*overrides), resumed)
        monkeypatch.undo()
        train(compose_config(f"resume={resumed}"), None)
        return straight, resumed
    return run


@pytest.fixture(scope="session")
def shared_tiny_run(tmp_path_factory) -> Path:
    """``python train.py experiment=tiny``'s finished run, trained once per session
    (see ``tests/_fixtures.py``); read it only: ``tiny_run`` gives a copy to write in."""
    from _fixtures import shared_tiny_run as trained

    return trained(tmp_path_factory.getbasetemp())


@pytest.fixture
def tiny_run(shared_tiny_run, tmp_path) -> Path:
    """A copy, at ``<tmp_path>/tiny/run``, of the finished tiny run: a test may resume
    it, lock it or change its files."""
    from _fixtures import copy_run

    return copy_run(shared_tiny_run, tmp_path / "tiny" / "run")


# Tests that share something outside their tmp_path run on one xdist worker, one at a
# time (`--dist loadgroup`, setup.cfg): the Slurm cluster, MuJoCo Warp's kernel cache.
_XDIST_GROUPS = (("test_slurm_launcher.py", "slurm"), ("test_warp_", "warp"))


@pytest.hookimpl(tryfirst=True)  # before xdist reads the marks
def pytest_collection_modifyitems(items):
    for item in items:
        for prefix, group in _XDIST_GROUPS:
            if item.path.name.startswith(prefix):
                item.add_marker(pytest.mark.xdist_group(group))
