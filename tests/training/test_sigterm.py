"""SIGTERM, what Slurm (and ``kill``) sends first, stops a run as Ctrl-C does: the row
and checkpoint being written are finished, the lock released, the run says where to
resume, and ``train.py`` exits with 143 (128 + 15) where a Ctrl-C exits with 130."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pandas as pd
import pytest

from neural_homeostat.training import TrainingInterrupted, loop, train
from neural_homeostat.runs import checkpoint as ckpt
from neural_homeostat.training import runtime

ROOT = Path(__file__).resolve().parents[2]


def signal_at(monkeypatch, iteration: int, signum: int) -> None:
    """``signum`` sent to this process at the start of ``iteration`` (0-based)."""
    real = loop.linear_lr

    def lr(k, *args):
        if k == iteration:
            os.kill(os.getpid(), signum)
        return real(k, *args)
    monkeypatch.setattr(loop, "linear_lr", lr)


def test_sigterm_checkpoints_the_last_completed_iteration_and_says_where_to_resume(
        compose_config, tmp_path, monkeypatch):
    signal_at(monkeypatch, 1, signal.SIGTERM)
    with pytest.raises(runtime.TrainingTerminated, match=rf"^terminated \(SIGTERM\): .*"
                                                 rf"the checkpoint of iteration 1 .*"
                                                 rf"resume={tmp_path}") as err:
        train(compose_config("iterations=3"), tmp_path)
    assert err.value.exit_status == 143
    assert ckpt.load(tmp_path / "checkpoints" / "last.pt")["iteration"] == 1
    assert list(pd.read_csv(tmp_path / "metrics.csv")["iteration"]) == [1]
    assert not (tmp_path / ".lock").exists()


def test_a_sigterm_while_a_row_is_saved_waits_for_its_checkpoint(compose_config,
                                                                 tmp_path, monkeypatch):
    real = loop.save

    def save(run_dir, progress, *args, **kwargs):
        if progress.iteration == 1:  # after iteration 1's row, before its checkpoint
            os.kill(os.getpid(), signal.SIGTERM)
        return real(run_dir, progress, *args, **kwargs)
    monkeypatch.setattr(loop, "save", save)
    with pytest.raises(runtime.TrainingTerminated,
                       match="the checkpoint of iteration 1 "):
        train(compose_config("iterations=3"), tmp_path)
    assert ckpt.load(tmp_path / "checkpoints" / "last.pt")["iteration"] == 1
    assert list(pd.read_csv(tmp_path / "metrics.csv")["iteration"]) == [1]


def test_ctrl_c_still_stops_with_130_and_is_not_taken_for_a_sigterm(compose_config,
                                                                    tmp_path,
                                                                    monkeypatch):
    signal_at(monkeypatch, 1, signal.SIGINT)
    with pytest.raises(TrainingInterrupted, match="^interrupted during") as err:
        train(compose_config("iterations=3"), tmp_path)
    assert type(err.value) is TrainingInterrupted and err.value.exit_status == 130


def test_a_held_sigterm_raises_terminated_when_the_block_ends():
    with runtime.watch_ctrl_c() as watch:
        with pytest.raises(runtime.Terminated):
            with watch.held():
                os.kill(os.getpid(), signal.SIGTERM)
                time.sleep(0.05)
                done = True
        assert done and watch.signum == signal.SIGTERM
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL


# --------------------------------------------------------------- train.py itself
def _env() -> dict[str, str]:
    return {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
            "HYDRA_FULL_ERROR": "0"}


def test_sigterm_stops_train_py_with_143_saving_and_releasing_the_lock(tmp_path):
    run = tmp_path / "run"
    job = subprocess.Popen([sys.executable, str(ROOT / "train.py"), "experiment=tiny",
                            "iterations=100000", f"hydra.run.dir={run}"], cwd=ROOT,
                           env=_env(), stdout=subprocess.DEVNULL,
                           stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 180
        while not (run / "metrics.csv").is_file() or len(
                (run / "metrics.csv").read_text().splitlines()) < 2:
            assert job.poll() is None, job.stderr.read()[-2000:]
            assert time.monotonic() < deadline, "the run never logged an iteration"
            time.sleep(0.2)
    finally:
        job.send_signal(signal.SIGTERM)
        _, err = job.communicate(timeout=120)
    assert job.returncode == 143, err[-2000:]
    last = err.strip().splitlines()[-1]
    iteration = ckpt.load(run / "checkpoints" / ckpt.LAST)["iteration"]
    assert last.startswith("terminated (SIGTERM): interrupted during iteration "
                           f"{iteration + 1}; the checkpoint of iteration {iteration} ")
    assert f"resume={run}" in last
    rows = (run / "metrics.csv").read_text().splitlines()[1:]
    assert [int(r.split(",")[0]) for r in rows] == list(range(1, iteration + 1))
    assert not (run / ".lock").exists()


def test_sigterm_before_the_first_iteration_exits_143_and_leaves_no_directory(tmp_path):
    # train.py run as a script, with SIGTERM sent while the run builds its learner
    script = textwrap.dedent(f"""
        import os, runpy, signal, sys
        from neural_homeostat.training import factories
        real = factories.make_learner
        def make_learner(*args, **kwargs):
            os.kill(os.getpid(), signal.SIGTERM)
            return real(*args, **kwargs)
        factories.make_learner = make_learner
        sys.argv = ["train.py", "experiment=tiny", "hydra.run.dir={tmp_path / 'run'}"]
        runpy.run_path({str(ROOT / 'train.py')!r}, run_name="__main__")
        """)
    done = subprocess.run([sys.executable, "-c", script], cwd=ROOT, env=_env(),
                          capture_output=True, text=True, timeout=240)
    assert done.returncode == 143, done.stderr[-2000:]
    assert done.stderr.strip().splitlines()[-1] == "terminated (SIGTERM)"
    assert "Traceback" not in done.stderr
    assert not (tmp_path / "run").exists()
