"""Run directories: the lock, no new run into another run's files, resume's own
config, and the files a kill must not damage (in-process; train.py's own cases are in
``tests/training/test_resume_cli.py``)."""

from __future__ import annotations

import json
import logging
import multiprocessing
import os
import signal
import time

import pytest

from neural_homeostat.training import (ConfigError, RunDirError, TrainingInterrupted,
                                       train)
from neural_homeostat.training import config as config_module
from neural_homeostat.runs import directory, files, lock
from neural_homeostat.runs.metrics import MetricsCSV
from neural_homeostat.training.run_state import container, resumed_config

FORK = multiprocessing.get_context("fork")  # a second process that needs no imports


def _try_lock(path, queue) -> None:
    try:
        lock.RunLock(path).acquire()
        queue.put("acquired")
    except files.RunDirError as err:
        queue.put(f"error: {err}")


def lock_from_another_process(path) -> str:
    queue = FORK.Queue()
    child = FORK.Process(target=_try_lock, args=(path, queue))
    child.start()
    child.join(30)
    return queue.get(timeout=5)


def _hold_lock_until_killed(path, queue) -> None:
    lock.RunLock(path).acquire()
    queue.put(os.getpid())
    signal.pause()


def lock_left_by_a_killed_process(path) -> int:
    """A process takes the lock of ``path`` and is killed with SIGKILL; its PID."""
    queue = FORK.Queue()
    child = FORK.Process(target=_hold_lock_until_killed, args=(path, queue))
    child.start()
    pid = queue.get(timeout=30)
    os.kill(pid, signal.SIGKILL)
    child.join(30)
    return pid


# --------------------------------------------------------------------------- lock
def test_a_second_process_cannot_take_a_held_lock_and_is_told_the_holders_pid(tmp_path):
    with lock.locked(tmp_path):
        answer = lock_from_another_process(tmp_path)
    assert answer.startswith("error: ") and f"PID {os.getpid()} on {lock.HOST}" in answer


def _race_for_lock(path, barrier, queue) -> None:
    read = lock._read_holder

    def slow_read(fd):  # a slow disk: every racer has read before any writes
        holder = read(fd)
        time.sleep(0.5)
        return holder
    lock._read_holder = slow_read
    barrier.wait()
    try:
        held = lock.RunLock(path)
        held.acquire()
        queue.put("acquired")
        time.sleep(1.0)  # hold it while the others try
        held.release()
    except files.RunDirError:
        queue.put("refused")


def test_of_eight_processes_that_race_for_one_lock_exactly_one_gets_it(tmp_path):
    barrier, queue = FORK.Barrier(8), FORK.Queue()
    racers = [FORK.Process(target=_race_for_lock, args=(tmp_path, barrier, queue))
              for _ in range(8)]
    for racer in racers:
        racer.start()
    answers = sorted(queue.get(timeout=60) for _ in racers)
    for racer in racers:
        racer.join(30)
    assert answers == ["acquired"] + ["refused"] * 7


def test_a_released_lock_can_be_taken_by_another_process(tmp_path):
    with lock.locked(tmp_path):
        pass
    assert lock_from_another_process(tmp_path) == "acquired"


def test_the_lock_file_names_the_holder_and_is_removed_on_release(tmp_path):
    with lock.locked(tmp_path):
        assert (tmp_path / ".lock").read_text() == f"{os.getpid()} {lock.HOST}\n"
    assert not (tmp_path / ".lock").exists()


@pytest.mark.parametrize("error", [ValueError, KeyboardInterrupt])
def test_the_lock_is_released_when_the_block_raises(tmp_path, error):
    with pytest.raises(error):
        with lock.locked(tmp_path):
            raise error()
    assert not (tmp_path / ".lock").exists()
    assert lock_from_another_process(tmp_path) == "acquired"


def test_the_lock_is_reentrant_within_one_process(tmp_path):
    with lock.locked(tmp_path) as outer:
        with lock.locked(tmp_path) as inner:
            assert inner is outer
        assert (tmp_path / ".lock").exists()  # the inner block did not release it
    assert not (tmp_path / ".lock").exists()


def test_a_lock_left_by_a_killed_process_is_taken_over_with_a_warning(tmp_path, caplog):
    pid = lock_left_by_a_killed_process(tmp_path)
    assert (tmp_path / ".lock").read_text().split()[0] == str(pid)
    with caplog.at_level(logging.WARNING, logger=lock.__name__):
        with lock.locked(tmp_path):
            assert (tmp_path / ".lock").read_text().split()[0] == str(os.getpid())
    assert f"taking over the lock of PID {pid}" in caplog.text


def test_a_lock_file_naming_another_host_is_not_taken_over(tmp_path):
    (tmp_path / ".lock").write_text("4242 some-other-host\n")
    with pytest.raises(RunDirError, match="PID 4242 on some-other-host.*remove that file"):
        lock.RunLock(tmp_path).acquire()
    assert (tmp_path / ".lock").read_text() == "4242 some-other-host\n"


def test_a_lock_file_naming_a_live_process_of_this_host_is_not_taken_over(tmp_path):
    (tmp_path / ".lock").write_text(f"{os.getppid()} {lock.HOST}\n")
    with pytest.raises(RunDirError, match=f"PID {os.getppid()}"):
        lock.RunLock(tmp_path).acquire()


def test_a_lock_on_a_missing_directory_makes_it_and_removes_it_if_left_empty(tmp_path):
    run = tmp_path / "new" / "run"
    with lock.locked(run):
        assert run.is_dir()
    assert not (tmp_path / "new").exists()
    with lock.locked(run):
        (run / "metrics.csv").write_text("kept\n")
    assert (run / "metrics.csv").is_file() and not (run / ".lock").exists()


# ------------------------------------------------------------- another run's files
def test_a_new_run_only_writes_where_nothing_but_hydras_files_are(tmp_path):
    (tmp_path / ".hydra").mkdir()
    (tmp_path / "train.log").write_text("")
    directory.check_new_run(tmp_path)
    (tmp_path / "config.yaml").write_text("seed: 3\n")
    with pytest.raises(RunDirError, match="already holds config.yaml"):
        directory.check_new_run(tmp_path)


def test_a_new_run_into_another_runs_directory_fails_and_changes_nothing(
        compose_config, tmp_path):
    (tmp_path / "checkpoints").mkdir()
    (tmp_path / "checkpoints" / "last.pt").write_bytes(b"another run's")
    (tmp_path / "metrics.csv").write_text("iteration\n1\n")
    before = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    with pytest.raises(RunDirError, match=f"resume={tmp_path}"):
        train(compose_config(), tmp_path)
    assert {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()} == before


def test_a_failed_start_leaves_no_directory_behind(compose_config, tmp_path):
    with pytest.raises(ConfigError):
        train(compose_config("checkpoint.interval=-1"), tmp_path / "new" / "run")
    assert not (tmp_path / "new").exists()


@pytest.mark.parametrize("resume", [None, "runs/x"])
def test_hydras_default_directory_gets_a_suffix_when_it_exists(tmp_path, resume):
    directory._UNUSED.clear()
    taken = tmp_path / "runs" / "2026-01-01" / "10-00-00_trp_shaped"
    if resume:
        resume, taken = str(tmp_path / "runs" / "x"), tmp_path / "runs" / "x" / "resumed" / "t"
    taken.mkdir(parents=True)
    fresh = str(tmp_path / "runs" / "2026-01-01" / "10-00-00_trp_shaped")
    got = config_module._run_dir(resume, fresh, "t")
    assert got == f"{taken}_1"
    (tmp_path / "runs" / "other").mkdir()
    assert config_module._run_dir(resume, fresh, "t") == got  # the same for the process


# ---------------------------------------------------------------- resume's config
@pytest.fixture
def stored(compose_config):
    """The config of a stored tiny trp run (as its checkpoint holds it)."""
    return container(compose_config("seed=5"))


def test_a_resume_with_no_overrides_warns_of_nothing(compose_config, stored, caplog):
    with caplog.at_level(logging.WARNING):
        resumed_config(compose_config("resume=/r", experiment=None), stored, ["resume=/r"])
    assert "ignoring" not in caplog.text


def test_a_resume_warns_only_of_the_keys_given_that_differ(compose_config, stored,
                                                           caplog):
    given = ["resume=/r", "agent.epochs=3", "seed=5", "reward=shaped", "progress=true"]
    with caplog.at_level(logging.WARNING):
        cfg = resumed_config(compose_config(*given), stored, given)
    assert cfg.agent.epochs == 1 and cfg.progress is True
    warned = [r.getMessage() for r in caplog.records if "ignoring" in r.getMessage()]
    assert warned == ["resume: the run's own config is used; ignoring agent.epochs=3"]


@pytest.mark.parametrize("override", ["env=thermal", "env=trp3"])
def test_a_resume_that_asks_for_another_task_is_an_error(compose_config, stored,
                                                         override):
    given = ["resume=/r", override]
    with pytest.raises(ConfigError, match=f"a trp run; {override} asks for another task"):
        resumed_config(compose_config(*given), stored, given)


def test_a_resume_that_names_its_own_task_is_no_error(compose_config, stored, caplog):
    given = ["resume=/r", "env=trp"]
    with caplog.at_level(logging.WARNING):
        assert resumed_config(compose_config(*given), stored, given).env.name == "trp"
    assert "ignoring" not in caplog.text


# ----------------------------------------------------------- what a kill leaves
def test_resuming_metrics_csv_drops_a_row_a_kill_cut_short(tmp_path):
    path = tmp_path / "metrics.csv"
    path.write_text("iteration,frames,loss\n1,256,0.5\n2,512,0.25\n3,76")
    csv_log = MetricsCSV(path, ("iteration", "frames", "loss"), resume_from=2)
    csv_log.write({"iteration": 3, "frames": 768, "loss": 0.125})
    csv_log.close()
    assert path.read_text().splitlines() == [
        "iteration,frames,loss", "1,256,0.5", "2,512,0.25", "3,768,0.125"]


def test_resuming_metrics_csv_rewrites_it_through_a_temporary_file(tmp_path, monkeypatch):
    path = tmp_path / "metrics.csv"
    path.write_text("iteration\n1\n2\n")
    monkeypatch.setattr(files.os, "replace", lambda *a: (_ for _ in ()).throw(OSError("kill")))
    with pytest.raises(OSError):
        MetricsCSV(path, ("iteration",), resume_from=1)
    assert path.read_text() == "iteration\n1\n2\n"  # a kill before the rename loses none


def test_the_temporary_files_of_a_killed_writer_are_removed_and_no_others(tmp_path):
    stale = tmp_path / ".last.pt.12345.0a1b2c3d.tmp"
    stale.write_bytes(b"half")
    kept = [tmp_path / ".hidden.tmp", tmp_path / "notes.tmp"]
    for p in kept:
        p.write_text("mine")
    assert files.remove_temporaries(tmp_path) == [stale]
    assert not stale.exists() and all(p.exists() for p in kept)


def test_a_run_killed_before_writing_its_summary_finishes_it_on_resume(compose_config,
                                                                       tmp_path):
    run = tmp_path / "run"
    want = train(compose_config(), run)
    (run / "summary.json").unlink()
    metrics = (run / "metrics.csv").read_text()
    got = train(compose_config(f"resume={run}"))
    assert got == want == json.loads((run / "summary.json").read_text())
    assert (run / "metrics.csv").read_text() == metrics


def test_a_resume_of_a_run_killed_mid_checkpoint_removes_the_temporary_file(
        compose_config, tmp_path, monkeypatch, interrupt_at):
    interrupt_at(1)
    with pytest.raises(TrainingInterrupted):
        train(compose_config(), tmp_path)
    monkeypatch.undo()
    stale = tmp_path / "checkpoints" / ".last.pt.999999.deadbeef.tmp"
    stale.write_bytes(b"half a checkpoint")
    assert train(compose_config(f"resume={tmp_path}"))["iteration"] == 2
    assert not stale.exists()
