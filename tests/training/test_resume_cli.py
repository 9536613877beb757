"""``train.py`` and run directories on the command line: a new run never writes into
another run's directory, one writer at a time, and ``resume=`` (the in-process cases
are in ``tests/training/test_run_dir.py``)."""

from __future__ import annotations

import hashlib
import json
import os
import re
import shlex
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from _fixtures import run_train_in_process

from neural_homeostat.runs import checkpoint as ckpt
from neural_homeostat.diagnostics import crashtest

ROOT = Path(__file__).resolve().parents[2]


def _env() -> dict[str, str]:
    return {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
            "HYDRA_FULL_ERROR": "0"}


def run_train(*args: str, timeout: float = 240) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(ROOT / "train.py"), *args], cwd=ROOT,
                          env=_env(), capture_output=True, text=True, timeout=timeout)


def error_lines(done: subprocess.CompletedProcess) -> list[str]:
    return done.stderr.strip().splitlines()


def snapshot(root: Path) -> dict[str, tuple]:
    """Every file under ``root`` with its digest and modification time, and every
    folder: what a command that changes nothing leaves as it was."""
    out: dict[str, tuple] = {}
    for path in sorted(root.rglob("*")):
        key = str(path.relative_to(root))
        if path.is_file():
            out[key] = (hashlib.sha256(path.read_bytes()).hexdigest(),
                        path.stat().st_mtime_ns)
        else:
            out[key] = ("folder",)
    return out


@pytest.fixture
def finished_run(tiny_run) -> Path:
    """A copy of the session's finished tiny run (``tests/conftest.py``)."""
    return tiny_run


# --------------------------------------------------- never into another run's files
def test_a_new_run_into_a_finished_runs_directory_fails_and_changes_nothing(
        finished_run):
    before = snapshot(finished_run)
    done = run_train_in_process("experiment=tiny", f"hydra.run.dir={finished_run}")
    assert done.returncode == 2
    assert error_lines(done) == [
        f"error: hydra.run.dir={finished_run} already holds .hydra, checkpoints, "
        f"config.yaml, metrics.csv and 3 more (a run); continue it with "
        f"resume={finished_run}, or choose another directory"]
    assert snapshot(finished_run) == before  # Hydra's .hydra/ and train.log too


def test_a_new_run_into_a_directory_with_other_files_fails_and_keeps_them(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    done = run_train_in_process("experiment=tiny", f"hydra.run.dir={tmp_path}")
    assert done.returncode == 2
    assert error_lines(done) == [
        f"error: hydra.run.dir={tmp_path} already holds notes.txt; a new run needs a "
        f"new or empty directory (remove it, or choose another)"]
    assert [p.name for p in tmp_path.iterdir()] == ["notes.txt"]


def test_a_sweep_into_a_used_sweep_directory_fails_and_changes_nothing(tmp_path):
    sweep = tmp_path / "sweep"
    (sweep / "0_reward=shaped").mkdir(parents=True)
    (sweep / "multirun.yaml").write_text("an earlier sweep\n")
    before = snapshot(sweep)
    done = run_train_in_process("-m", "experiment=tiny", "reward=shaped,homeo",
                                f"hydra.sweep.dir={sweep}")
    assert done.returncode == 2
    lines = error_lines(done)
    assert len(lines) == 1 and lines[0].startswith(f"error: hydra.sweep.dir={sweep} "
                                                   f"already holds 0_reward=shaped")
    assert snapshot(sweep) == before


def test_a_resume_whose_hydra_run_dir_is_the_run_itself_fails_and_changes_nothing(
        finished_run):
    before = snapshot(finished_run)
    done = run_train_in_process(f"resume={finished_run}", f"hydra.run.dir={finished_run}")
    assert done.returncode == 2
    lines = error_lines(done)
    assert len(lines) == 1 and "a resumed run keeps Hydra's files in <run>/resumed/" in lines[0]
    assert snapshot(finished_run) == before


# ------------------------------------------------------------- one writer at a time
def test_a_second_writer_fails_at_once_naming_the_first_and_leaves_its_files(tmp_path):
    run = tmp_path / "run"
    first = subprocess.Popen([sys.executable, str(ROOT / "train.py"), "experiment=tiny",
                              "iterations=100000", f"hydra.run.dir={run}"], cwd=ROOT,
                             env=_env(), stdout=subprocess.DEVNULL,
                             stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 180
        while not (run / "checkpoints" / ckpt.LAST).is_file():
            assert first.poll() is None, first.stderr.read()[-2000:]
            assert time.monotonic() < deadline, "the first run never checkpointed"
            time.sleep(0.2)
        hydra_files = snapshot(run / ".hydra")
        holder = f"PID {first.pid} on {socket.gethostname()}"
        resumed = run_train_in_process(f"resume={run}")  # (the holder is another process)
        new = run_train_in_process("experiment=tiny", f"hydra.run.dir={run}")
        assert first.poll() is None  # it ran on throughout
    finally:
        first.send_signal(signal.SIGINT)
        _, first_err = first.communicate(timeout=120)
    assert error_lines(resumed) == [
        f"error: {run} is in use by {holder}, which holds {run / '.lock'}"]
    assert error_lines(new) == [
        f"error: hydra.run.dir={run} is in use by {holder}, which holds {run / '.lock'}"]
    assert resumed.returncode == new.returncode == 2
    # the first run's files: its own Hydra files, whole rows to its checkpoint, no lock
    assert first.returncode == 130, first_err[-2000:]
    assert snapshot(run / ".hydra") == hydra_files and not (run / "resumed").exists()
    iteration = ckpt.load(run / "checkpoints" / ckpt.LAST)["iteration"]
    rows = (run / "metrics.csv").read_text().splitlines()[1:]
    assert [int(r.split(",")[0]) for r in rows] == list(range(1, iteration + 1))
    assert not (run / ".lock").exists()


def test_a_resume_a_launcher_runs_in_another_process_takes_the_lock_there(
        tmp_path, monkeypatch, interrupt_at):
    # train.py must not hold the run's lock itself: joblib's worker takes it.
    from neural_homeostat.training import TrainingInterrupted, train
    from neural_homeostat.diagnostics.timing import compose_config

    interrupt_at(1)
    with pytest.raises(TrainingInterrupted):
        train(compose_config("experiment=tiny"), tmp_path / "run")
    monkeypatch.undo()
    done = run_train("-m", "hydra/launcher=joblib", "hydra.launcher.n_jobs=2",
                     f"resume={tmp_path / 'run'}", f"hydra.sweep.dir={tmp_path / 'sweep'}")
    assert done.returncode == 0, done.stderr[-2000:]
    rows = (tmp_path / "run" / "metrics.csv").read_text().splitlines()[1:]
    assert [r.split(",")[0] for r in rows] == ["1", "2"]
    assert not (tmp_path / "run" / ".lock").exists()


# ------------------------------------------------------------------------- resume
@pytest.mark.parametrize("name", ["0_experiment=tiny,reward=shaped", "my run"],
                         ids=["a sweep job's directory", "a space"])
def test_the_command_a_ctrl_c_prints_resumes_the_run_when_pasted_into_bash(
        tmp_path, interrupt_at, name):
    from neural_homeostat.training import TrainingInterrupted, train
    from neural_homeostat.diagnostics.timing import compose_config

    run = tmp_path / "multirun" / "2026-12-17" / "16-00-36" / name
    interrupt_at(1)
    with pytest.raises(TrainingInterrupted) as stopped:
        train(compose_config("experiment=tiny"), run)
    command = re.search(r"`(python train\.py .*)`", str(stopped.value)).group(1)
    done = subprocess.run(["bash", "-c", shlex.quote(sys.executable) + command[6:]],
                          cwd=ROOT, env=_env(), capture_output=True, text=True,
                          timeout=240)
    assert done.returncode == 0, done.stderr[-2000:]
    rows = (run / "metrics.csv").read_text().splitlines()[1:]
    assert [r.split(",")[0] for r in rows] == ["1", "2"]
    assert (run / "summary.json").is_file()


def test_a_resume_that_asks_for_another_task_is_one_error_line_and_changes_nothing(
        finished_run):
    before = snapshot(finished_run)
    done = run_train_in_process(f"resume={finished_run}", "env=thermal")
    assert done.returncode == 2
    assert error_lines(done) == [
        "error: the run to resume is a trp run; env=thermal asks for another task (a "
        "resumed run keeps its own: leave env= out, or start a new run without resume=)"]
    assert snapshot(finished_run) == before  # not even a resumed/<time> folder


@pytest.mark.parametrize("given,ignored", [
    ((), None),
    (("agent.epochs=3", "seed=0", "env=trp"), "agent.epochs=3"),
], ids=["nothing given", "one key differs"])
def test_a_resume_names_only_the_keys_given_that_it_ignores(finished_run, given,
                                                           ignored):
    done = run_train_in_process(f"resume={finished_run}", *given)
    assert done.returncode == 0, done.stderr[-2000:]
    warned = [line.split(" - ", 1)[1] for line in (done.stdout + done.stderr).splitlines()
              if "ignoring" in line]
    expected = ([] if ignored is None
                else [f"resume: the run's own config is used; ignoring {ignored}"])
    assert warned == expected


def test_a_completed_run_killed_before_its_summary_writes_it_on_resume(finished_run,
                                                                       tmp_path):
    run = tmp_path / "run"
    shutil.copytree(finished_run, run)
    (run / "summary.json").unlink()
    metrics = (run / "metrics.csv").read_text()
    done = run_train_in_process(f"resume={run}")
    assert done.returncode == 0, done.stderr[-2000:]
    assert (json.loads((run / "summary.json").read_text())
            == json.loads((finished_run / "summary.json").read_text()))
    assert (run / "metrics.csv").read_text() == metrics


# ------------------------------------------------------------------------- kill -9
@pytest.mark.slow
def test_a_run_killed_three_times_and_resumed_ends_as_an_uninterrupted_one(tmp_path):
    overrides = ["experiment=tiny", "iterations=3", "env.nutrient_decay=0.03"]
    reference = crashtest.make_reference(overrides, tmp_path, 3, timeout=300)
    plan = [crashtest.Kill(after_line=r"iteration 1/3 ", extra_s=0.2),  # in iteration 2
            crashtest.Kill(after_line=r"resuming ", extra_s=0.5),
            crashtest.Kill(after_line=r"iteration 3/3 ")]  # after the last checkpoint
    record = crashtest.crash_and_resume(tmp_path / "run", overrides,
                                        lambda n: plan[n] if n < len(plan) else None,
                                        3, timeout=300)
    assert record.kills >= 2, [a.phase for a in record.attempts]
    assert any(a.took_over_lock for a in record.attempts)  # a kill left its lock
    assert crashtest.differences(record.run_dir, reference.run_dir) == []
