"""A Slurm job that was preempted or timed out and requeued runs its command line
again (``SLURM_RESTART_COUNT`` >= 1): it continues its own run directory from the
last checkpoint instead of refusing it or starting again from iteration 1."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
from _fixtures import run_train_in_process

from neural_homeostat.training import RunDirError, TrainingInterrupted, train
from neural_homeostat.runs import checkpoint as ckpt
from neural_homeostat.runs import lock

ROOT = Path(__file__).resolve().parents[2]


def as_slurm_job(monkeypatch, restarts: int, job: str = "4242") -> None:
    monkeypatch.setenv("SLURM_JOB_ID", job)
    monkeypatch.setenv("SLURM_RESTART_COUNT", str(restarts))


@pytest.fixture
def stopped_run(compose_config, tmp_path, monkeypatch, interrupt_at):
    """A 3-iteration run stopped in its second iteration, as the first attempt of a
    Slurm job: the checkpoint of iteration 1 is on disk."""
    run = tmp_path / "run"
    with monkeypatch.context() as patch:
        as_slurm_job(patch, 0)
        interrupt_at(1, patch)
        with pytest.raises(TrainingInterrupted):
            train(compose_config("iterations=3"), run)
    return run


def test_a_requeued_job_continues_its_own_run_from_its_checkpoint(
        compose_config, stopped_run, monkeypatch):
    as_slurm_job(monkeypatch, 1)
    out = train(compose_config("iterations=3"), stopped_run)
    assert out["iteration"] == 3
    assert list(pd.read_csv(stopped_run / "metrics.csv")["iteration"]) == [1, 2, 3]
    assert json.loads((stopped_run / "summary.json").read_text())["iteration"] == 3


def test_a_requeued_job_ends_as_the_uninterrupted_run(compose_config, stopped_run,
                                                      monkeypatch, tmp_path):
    as_slurm_job(monkeypatch, 1)
    train(compose_config("iterations=3"), stopped_run)
    monkeypatch.delenv("SLURM_RESTART_COUNT")
    train(compose_config("iterations=3"), tmp_path / "whole")
    left = pd.read_csv(stopped_run / "metrics.csv").filter(like="loss/")
    right = pd.read_csv(tmp_path / "whole" / "metrics.csv").filter(like="loss/")
    pd.testing.assert_frame_equal(left, right)


def test_a_job_that_was_not_requeued_still_refuses_a_used_directory(
        compose_config, stopped_run, monkeypatch):
    as_slurm_job(monkeypatch, 0)
    with pytest.raises(RunDirError, match="continue it with resume="):
        train(compose_config("iterations=3"), stopped_run)


def test_a_requeued_job_refuses_a_directory_holding_a_run_of_another_config(
        compose_config, stopped_run, monkeypatch):
    as_slurm_job(monkeypatch, 1)
    before = (stopped_run / "metrics.csv").read_text()
    with pytest.raises(RunDirError, match=r"holds a run of another config \(it differs "
                                          r"in seed\)"):
        train(compose_config("iterations=3", "seed=1"), stopped_run)
    assert (stopped_run / "metrics.csv").read_text() == before


def test_a_requeued_job_takes_over_the_lock_its_earlier_attempt_left_on_another_node(
        tmp_path, monkeypatch):
    (tmp_path / ".lock").write_text("12345 other-node slurm=4242\n")
    as_slurm_job(monkeypatch, 1)
    with lock.locked(tmp_path):
        assert (tmp_path / ".lock").read_text() == (
            f"{os.getpid()} {lock.HOST} slurm=4242\n")


def test_another_jobs_lock_on_another_node_is_not_taken_over(tmp_path, monkeypatch):
    (tmp_path / ".lock").write_text("12345 other-node slurm=999\n")
    as_slurm_job(monkeypatch, 1)
    with pytest.raises(RunDirError, match="locked by PID 12345 on other-node"):
        with lock.locked(tmp_path):
            pass


# --------------------------------------------------------------- train.py itself
def _env(**extra: str) -> dict[str, str]:
    return {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
            "HYDRA_FULL_ERROR": "0", **extra}


def test_a_requeued_sbatch_job_continues_its_named_run_directory(tmp_path):
    # What `sbatch --requeue` running `python train.py hydra.run.dir=runs/$SLURM_JOB_ID`
    # does: the first attempt gets SIGTERM, the second runs the same command line.
    run = tmp_path / "run"
    args = [sys.executable, str(ROOT / "train.py"), "experiment=tiny", "iterations=4",
            "checkpoint.interval=0", f"hydra.run.dir={run}"]
    first = subprocess.Popen(args, cwd=ROOT, env=_env(SLURM_JOB_ID="77"),
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                             text=True)
    try:
        deadline = time.monotonic() + 180
        while not (run / "metrics.csv").is_file() or len(
                (run / "metrics.csv").read_text().splitlines()) < 2:
            assert first.poll() is None, first.stderr.read()[-2000:]
            assert time.monotonic() < deadline, "the run never logged an iteration"
            time.sleep(0.05)
    finally:
        first.send_signal(signal.SIGTERM)
        _, err = first.communicate(timeout=120)
    if first.returncode == 0:
        pytest.skip("the first attempt finished before SIGTERM came")
    assert first.returncode == 143, err[-2000:]
    done_before = ckpt.load(run / "checkpoints" / ckpt.LAST)["iteration"]
    second = run_train_in_process(*args[2:],
                                  env={"SLURM_JOB_ID": "77", "SLURM_RESTART_COUNT": "1"})
    assert second.returncode == 0, second.stderr[-2000:]
    said = second.stdout + second.stderr
    assert f"resuming {run} at iteration {done_before} of 4" in said
    assert list(pd.read_csv(run / "metrics.csv")["iteration"]) == [1, 2, 3, 4]
    assert not (run / ".lock").exists()


def test_a_requeued_job_with_another_command_line_is_refused_before_hydra_writes(
        tiny_run):
    run = tiny_run  # (a copy of) `python train.py experiment=tiny hydra.run.dir=...`
    hydra_files = {p.name: p.read_bytes() for p in (run / ".hydra").iterdir()}
    other = run_train_in_process("experiment=tiny", "seed=1", f"hydra.run.dir={run}",
                                 env={"SLURM_JOB_ID": "77", "SLURM_RESTART_COUNT": "1"})
    assert other.returncode == 2
    assert other.stderr.strip().splitlines()[-1].startswith(
        f"error: hydra.run.dir={run} already holds")
    assert {p.name: p.read_bytes() for p in (run / ".hydra").iterdir()} == hydra_files


# ------------------------------------------------------------ the Slurm launcher
def _compose_sweep(*overrides: str):
    from hydra import compose, initialize_config_dir

    from neural_homeostat.training import register_configs
    register_configs()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        return compose("config", overrides=["hydra/launcher=slurm", *overrides],
                       return_hydra_config=True)


def test_the_slurm_launcher_requeues_a_timed_out_job_too():
    assert _compose_sweep().hydra.launcher.max_num_timeout >= 1


def test_a_requeued_job_resolves_the_sweep_directory_of_its_first_attempt():
    # submitit sends the launcher, and the config whose ${now:...} it resolved, to the
    # job with cloudpickle; a requeued job unpickles it again, later.
    import cloudpickle
    from hydra.core.utils import setup_globals
    from omegaconf import OmegaConf

    setup_globals()
    first = _compose_sweep()
    sweep_dir = str(first.hydra.sweep.dir)
    blob = cloudpickle.dumps(first)
    time.sleep(1.1)  # the clock's second moves on
    setup_globals()
    again = _compose_sweep()  # the job's own config (load_sweep_config), its cache copied
    OmegaConf.copy_cache(from_config=cloudpickle.loads(blob), to_config=again)
    assert str(again.hydra.sweep.dir) == sweep_dir
