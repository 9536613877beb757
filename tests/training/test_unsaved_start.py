"""A new run's start leaves its first checkpoint or nothing: stopped or failing
between writing ``config.yaml`` and its iteration-0 checkpoint (Ctrl-C, SIGTERM, a
full disk), it removes what it wrote, so the same directory takes a new run."""

from __future__ import annotations

import errno
import os
import shutil
import socket
import subprocess
import sys
import textwrap
from pathlib import Path

import pandas as pd
import pytest
from _fixtures import run_train_in_process

from neural_homeostat.training import loop, train
from neural_homeostat.runs import checkpoint as ckpt

ROOT = Path(__file__).resolve().parents[2]


def full_disk(*args, **kwargs):
    raise OSError(errno.ENOSPC, "No space left on device", "metrics.csv")


def ctrl_c(*args, **kwargs):
    raise KeyboardInterrupt


# (what is patched, right after config.yaml is written, and what it raises)
STOPS = [("open_loggers", ctrl_c, KeyboardInterrupt),
         ("open_loggers", full_disk, OSError),
         ("save", ctrl_c, KeyboardInterrupt),
         ("save", full_disk, OSError)]
STOP_IDS = [f"{what} {stop.__name__}" for what, stop, _ in STOPS]


@pytest.mark.parametrize("what, stop, error", STOPS, ids=STOP_IDS)
def test_a_start_stopped_before_its_first_checkpoint_leaves_no_directory(
        compose_config, tmp_path, monkeypatch, what, stop, error):
    run = tmp_path / "run"
    real_begin = loop.begin

    def begin(cfg, run_dir, state, learner):
        progress = real_begin(cfg, run_dir, state, learner)
        assert (run_dir / "config.yaml").is_file()
        monkeypatch.setattr(loop, what, stop)
        return progress
    monkeypatch.setattr(loop, "begin", begin)
    with pytest.raises(error):
        train(compose_config(), run)
    assert not run.exists()


@pytest.mark.parametrize("what, stop, error", STOPS, ids=STOP_IDS)
def test_a_start_stopped_in_hydras_directory_leaves_hydras_files_for_a_new_run(
        compose_config, tmp_path, monkeypatch, what, stop, error):
    run = tmp_path / "run"
    (run / ".hydra").mkdir(parents=True)
    (run / ".hydra" / "config.yaml").write_text("{}\n")
    (run / "train.log").write_text("")
    with monkeypatch.context() as patch:
        real_begin = loop.begin

        def begin(cfg, run_dir, state, learner):
            progress = real_begin(cfg, run_dir, state, learner)
            patch.setattr(loop, what, stop)
            return progress
        patch.setattr(loop, "begin", begin)
        with pytest.raises(error):
            train(compose_config(), run)
    assert sorted(p.name for p in run.iterdir()) == [".hydra", "train.log"]
    assert train(compose_config(), run)["iteration"] == 2


def test_a_start_stopped_after_its_first_checkpoint_keeps_it_for_resume(
        compose_config, tmp_path, monkeypatch):
    run = tmp_path / "run"
    real_make_collector = loop.factories.make_collector

    def make_collector(*args, **kwargs):  # after the iteration-0 checkpoint
        raise KeyboardInterrupt
    monkeypatch.setattr(loop.factories, "make_collector", make_collector)
    with pytest.raises(KeyboardInterrupt):
        train(compose_config(), run)
    assert ckpt.load(run / "checkpoints" / ckpt.LAST)["iteration"] == 0
    monkeypatch.setattr(loop.factories, "make_collector", real_make_collector)
    assert train(compose_config(f"resume={run}"))["iteration"] == 2


def _env() -> dict[str, str]:
    return {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
            "HYDRA_FULL_ERROR": "0"}


def _train_py(run: Path, stop: str) -> subprocess.CompletedProcess:
    """train.py, as a script, with ``stop`` ("ctrl_c" or "full_disk") raised when the
    run's logger is made, right after ``config.yaml``."""
    script = textwrap.dedent(f"""
        import errno, runpy, sys
        from neural_homeostat.training import loop
        def ctrl_c(*args, **kwargs):
            raise KeyboardInterrupt
        def full_disk(*args, **kwargs):
            raise OSError(errno.ENOSPC, "No space left on device", "metrics.csv")
        loop.open_loggers = {stop}
        sys.argv = ["train.py", "experiment=tiny", "hydra.run.dir={run}"]
        runpy.run_path({str(ROOT / 'train.py')!r}, run_name="__main__")
        """)
    return subprocess.run([sys.executable, "-c", script], cwd=ROOT, env=_env(),
                          capture_output=True, text=True, timeout=240)


@pytest.mark.parametrize("stop, status, line", [
    ("ctrl_c", 130, "interrupted"),
    ("full_disk", 1, "error: [Errno 28] No space left on device: 'metrics.csv'"),
])
def test_train_py_stopped_before_the_first_checkpoint_leaves_nothing_and_one_line(
        tmp_path, stop, status, line):
    done = _train_py(tmp_path / "run", stop)
    assert done.returncode == status, done.stderr[-2000:]
    assert done.stderr.strip().splitlines()[-1] == line
    assert "Traceback" not in done.stderr
    assert not (tmp_path / "run").exists()


# ------------------------------------------------- kill -9: nothing runs to clean up
def _killed_after_config_yaml(run: Path) -> None:
    """train.py killed with SIGKILL right after writing ``config.yaml``."""
    script = textwrap.dedent(f"""
        import os, runpy, signal, sys
        from neural_homeostat.training import loop
        def killed(*args, **kwargs):
            os.kill(os.getpid(), signal.SIGKILL)
        loop.open_loggers = killed
        sys.argv = ["train.py", "experiment=tiny", "hydra.run.dir={run}"]
        runpy.run_path({str(ROOT / 'train.py')!r}, run_name="__main__")
        """)
    done = subprocess.run([sys.executable, "-c", script], cwd=ROOT, env=_env(),
                          capture_output=True, text=True, timeout=240)
    assert done.returncode == -9, done.stderr[-2000:]
    assert (run / "config.yaml").is_file() and not (run / "checkpoints").exists()


def test_resume_starts_a_run_killed_before_its_first_checkpoint_from_iteration_0(
        tmp_path):
    run = tmp_path / "run"
    _killed_after_config_yaml(run)
    done = run_train_in_process(f"resume={run}")
    assert done.returncode == 0, done.stderr[-2000:]
    assert "stopped before its first checkpoint: starting it again from iteration 0" \
        in done.stdout + done.stderr
    assert ckpt.load(run / "checkpoints" / ckpt.LAST)["iteration"] == 2
    assert list(pd.read_csv(run / "metrics.csv")["iteration"]) == [1, 2]
    assert (run / "summary.json").is_file() and not (run / ".lock").exists()


def test_a_new_run_into_a_run_killed_before_its_first_checkpoint_names_resume(tmp_path):
    run = tmp_path / "run"
    _killed_after_config_yaml(run)
    done = run_train_in_process("experiment=tiny", f"hydra.run.dir={run}")
    assert done.returncode == 2
    assert done.stderr.strip().splitlines()[-1].endswith(
        f"(a run stopped before its first checkpoint); start it again with "
        f"resume={run}, or choose another directory")


def test_resume_refuses_a_run_whose_checkpoints_are_gone_but_whose_rows_are_not(
        tiny_run):
    run = tiny_run  # a copy of the session's `train.py experiment=tiny` run
    shutil.rmtree(run / "checkpoints")
    (run / "summary.json").unlink()
    metrics = (run / "metrics.csv").read_text()
    done = run_train_in_process(f"resume={run}")
    assert done.returncode == 2
    assert done.stderr.strip().splitlines()[-1].startswith("error: no checkpoint at")
    assert (run / "metrics.csv").read_text() == metrics


def test_a_start_killed_in_its_start_up_leaves_a_directory_a_new_run_takes(tmp_path):
    """kill -9 before ``config.yaml``: Hydra's files and a stale lock are all there is
    (what such a kill leaves, see the crash test); the same command again runs."""
    run = tmp_path / "run"
    (run / ".hydra").mkdir(parents=True)
    (run / ".hydra" / "overrides.yaml").write_text("- experiment=tiny\n")
    (run / "train.log").write_text("")
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True).stdout.strip()
    (run / ".lock").write_text(f"{dead} {socket.gethostname()}\n")
    done = run_train_in_process("experiment=tiny", f"hydra.run.dir={run}")
    assert done.returncode == 0, done.stderr[-2000:]
    assert list(pd.read_csv(run / "metrics.csv")["iteration"]) == [1, 2]
    assert not (run / ".lock").exists()
