"""What a long campaign does to the hyperparameter search, and what the search makes of
it: a call killed mid-trial, two calls on one study, a journal a kill cut short.

The kills are real (SIGKILL of the search process, forked here, and of its trial's
process); the trials' ``train.py`` is a stand-in that writes what a real run leaves
(``config.yaml``, ``checkpoints/last.pt``, ``metrics.csv``, ``summary.json``, the run
directory's ``.lock``) in milliseconds, so the faults take seconds. That a real
``train.py`` killed with SIGKILL and resumed ends as an unbroken run is
``tests/training/test_resume_cli.py``'s (and ``neural_homeostat.diagnostics.crashtest``'s);
that the search resumes a trial a call left unfinished with real runs is
``tests/experiments/test_search.py``'s."""

from __future__ import annotations

import json
import multiprocessing
import os
import shutil
import signal
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

optuna = pytest.importorskip("optuna")

from neural_homeostat.cli import run_main  # noqa: E402
from neural_homeostat.experiments import search  # noqa: E402
from neural_homeostat.runs.lock import HOST, live_holder  # noqa: E402

FORK = multiprocessing.get_context("fork")

FAKE_TRAIN = r'''
"""A stand-in for train.py: the files and the lock a real run leaves, at once.
FAKE_TRAIN=hang: a new run checkpoints, then waits to be killed (20 min at most; a
SIGTERM ends it with 143, as train.py's checkpoint-and-exit does);
FAKE_TRAIN=kill: a new run checkpoints, then kills itself with SIGKILL."""
import fcntl, json, os, signal, socket, sys, time
from pathlib import Path

args = dict(a.split("=", 1) for a in sys.argv[1:])
resume = "resume" in args
run = Path(args["resume"] if resume else args["hydra.run.dir"])
with open(run.parent / "calls.txt", "a") as f:
    f.write(" ".join(sys.argv[1:]) + "\n")
run.mkdir(parents=True, exist_ok=True)
lock = os.open(run / ".lock", os.O_RDWR | os.O_CREAT)
try:
    fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
except BlockingIOError:
    print(f"error: {run} is in use", file=sys.stderr)
    sys.exit(2)
os.ftruncate(lock, 0)
os.write(lock, f"{os.getpid()} {socket.gethostname()}\n".encode())
if not resume:
    (run / "config.yaml").write_text(json.dumps(args) + "\n")
    (run / "checkpoints").mkdir(exist_ok=True)
    (run / "checkpoints" / "last.pt").write_text("iteration 1\n")
    mode = os.environ.get("FAKE_TRAIN")
    if mode == "hang":
        signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
        (run.parent / "hanging.tmp").write_text(str(os.getpid()))
        os.rename(run.parent / "hanging.tmp", run.parent / "hanging")
        for _ in range(24000):
            time.sleep(0.05)
        sys.exit(3)
    if mode == "kill":
        os.kill(os.getpid(), signal.SIGKILL)
config = json.loads((run / "config.yaml").read_text())
length = 10 + 1000 * float(config["agent.lr"])
(run / "metrics.csv").write_text("iteration,train/time_collect_s,train/time_update_s\n"
                                 "1,0.5,0.5\n")
(run / "summary.json").write_text(json.dumps({"frames": 1024,
                                              "eval": {"eval/length_mean": length}}))
os.remove(run / ".lock")
'''


@pytest.fixture(scope="module")
def fake(tmp_path_factory) -> Path:
    """The stand-in ``train.py``, beside the ``conf/experiment/tiny.yaml`` the search
    reads its number of environments from."""
    folder = tmp_path_factory.mktemp("fake")
    (folder / "train.py").write_text(FAKE_TRAIN)
    (folder / "conf" / "experiment").mkdir(parents=True)
    (folder / "conf" / "experiment" / "tiny.yaml").write_text("collector:\n  num_envs: 1\n")
    (folder / "conf" / "experiment" / "tiny_other.yaml").write_text(
        "collector:\n  num_envs: 1\nagent:\n  epochs: 2\n")
    return folder / "train.py"


def args(root: Path, fake: Path, *more: str) -> list[str]:
    return [f"study={root / 'study'}", f"runs={root / 'runs'}", "base=tiny",
            "frames=1024", "jobs=1", "startup_trials=2", f"train_script={fake}", *more]


def status(argv: list[str]) -> int:
    """The search's exit status, as the shell would see it."""
    try:
        return run_main(search.main, argv)
    except SystemExit as stop:
        return int(stop.code)


def lines(capsys, prefix: str) -> list[str]:
    return [line for line in capsys.readouterr().err.splitlines() if line.startswith(prefix)]


def one_error(capsys) -> str:
    """The one ``error:`` line on stderr (there must be exactly one)."""
    errors = lines(capsys, "error:")
    assert len(errors) == 1, errors
    return errors[0]


def calls(root: Path) -> list[str]:
    return (root / "runs" / "calls.txt").read_text().splitlines()


def trials(root: Path) -> pd.DataFrame:
    return pd.read_csv(root / "study" / search.TRIALS)


def stored_params(root: Path) -> dict:
    """Trial 0's levers as the study's journal holds them."""
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    storage = JournalStorage(JournalFileBackend(str(root / "study" / search.JOURNAL)))
    return optuna.load_study(study_name="study", storage=storage).trials[0].params


def wait_for(check, what: str, timeout: float = 300):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        got = check()
        if got:
            return got
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def _search_in_child(argv: list[str]) -> None:
    os.environ["FAKE_TRAIN"] = "hang"
    sys.stdout = sys.stderr = open(os.devnull, "w")
    search.main(argv)


def hanging_search(root: Path, fake: Path):
    """A search call (a forked process) whose trial 0 has checkpointed and goes on
    training; the call's process and its trial's PID."""
    child = FORK.Process(target=_search_in_child, args=(args(root, fake, "trials=1"),))
    child.start()
    marker = root / "runs" / "hanging"
    pid = int(wait_for(lambda: marker.is_file() and marker.read_text(), "trial 0"))
    return child, pid


def kill(pid: int) -> None:
    try:
        os.kill(pid, signal.SIGKILL)
    except ProcessLookupError:
        pass


# ------------------------------------------------------------ killed mid-trial
def test_a_call_killed_mid_trial_waits_for_the_train_py_it_left_then_resumes_the_trial(
        tmp_path, fake, capsys):
    child, orphan = hanging_search(tmp_path, fake)
    run_dir = tmp_path / "runs" / "trial_0000_seed1000"
    try:
        os.kill(child.pid, signal.SIGKILL)  # the search call, mid-trial
        child.join(60)
        # its train.py trains on: the next call waits for it, and fails no trial
        assert status(args(tmp_path, fake, "trials=1")) == 2
        error = one_error(capsys)
        assert error.startswith(f"error: trial 0's run {run_dir} is still being "
                                    f"written by PID {orphan} on {HOST}")
        assert "the trial resumes from its checkpoint" in error
    finally:
        kill(orphan)  # the trial's train.py, mid-trial
    wait_for(lambda: live_holder(run_dir) is None, "the kill to release the run")
    assert status(args(tmp_path, fake, "trials=1")) == 0
    table = trials(tmp_path)
    assert list(table["number"]) == [0] and list(table["state"]) == ["COMPLETE"]
    first, *rest = calls(tmp_path)
    assert rest == [f"resume={run_dir}"]  # the same run, continued
    assert f"agent.lr={stored_params(tmp_path)['agent.lr']}" in first.split()


def test_a_call_stopped_by_sigterm_passes_it_to_its_train_py_and_the_next_call_resumes(
        tmp_path, fake):
    # SIGTERM is what Slurm sends at scancel and at a job's time limit: it goes to the
    # search process only, not to its trials' train.py (as a terminal's Ctrl-C would)
    child, trainer = hanging_search(tmp_path, fake)
    try:
        os.kill(child.pid, signal.SIGTERM)
        child.join(60)
        assert child.exitcode == 143  # "requeue me", as train.py's own
        # the trial's train.py was stopped too, not left training orphaned
        assert wait_for(lambda: not alive(trainer), "the trial's train.py to stop", 30)
    finally:
        kill(trainer)
        kill(child.pid)
    assert list(trials(tmp_path)["state"]) == ["RUNNING"]  # unfinished, not failed
    run_dir = tmp_path / "runs" / "trial_0000_seed1000"
    assert status(args(tmp_path, fake, "trials=1")) == 0
    assert list(trials(tmp_path)["state"]) == ["COMPLETE"]
    assert calls(tmp_path)[1:] == [f"resume={run_dir}"]  # the same run, continued


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return not Path(f"/proc/{pid}/stat").read_text().split(") ")[-1].startswith("Z")


def test_a_trial_whose_train_py_is_killed_stays_unfinished_and_the_next_call_resumes_it(
        tmp_path, fake, capsys, monkeypatch):
    run_dir = tmp_path / "runs" / "trial_0000_seed1000"
    monkeypatch.setenv("FAKE_TRAIN", "kill")
    assert status(args(tmp_path, fake, "trials=1")) == 2
    error = one_error(capsys)
    assert error.startswith(f"error: trial 0 seed 1000 was killed by SIGKILL; its "
                                f"run {run_dir} keeps its last checkpoint")
    assert "the same command resumes it" in error
    assert list(trials(tmp_path)["state"]) == ["RUNNING"]  # not FAIL
    monkeypatch.delenv("FAKE_TRAIN")
    assert status(args(tmp_path, fake, "trials=1")) == 0
    assert list(trials(tmp_path)["state"]) == ["COMPLETE"]
    assert calls(tmp_path)[1:] == [f"resume={run_dir}"]


def test_a_trial_killed_before_its_first_checkpoint_is_started_again_with_resume(
        tmp_path, fake):
    cfg = search.parse_args(search.SearchConfig, args(tmp_path, fake))
    run_dir = tmp_path / "runs" / "trial_0000_seed1000"
    run_dir.mkdir(parents=True)
    (run_dir / "config.yaml").write_text("seed: 1000\n")  # all a kill there leaves
    cmd = search.Search(cfg).command({}, run_dir, 1000)
    assert cmd[1:] == [str(fake), f"resume={run_dir}"]  # a new run would be refused


# --------------------------------------------------------- two calls, one study
def test_a_second_call_on_a_study_refuses_in_one_line_naming_the_first(
        tmp_path, fake, capsys):
    child, orphan = hanging_search(tmp_path, fake)
    journal = tmp_path / "study" / search.JOURNAL
    try:
        before = journal.read_bytes()
        assert status(args(tmp_path, fake, "trials=2")) == 2
        error = one_error(capsys)
        assert error.startswith(f"error: study={tmp_path / 'study'}: ")
        assert f"PID {child.pid} on {HOST}" in error
        assert "one search call at a time per study" in error
        assert journal.read_bytes() == before  # nothing asked, nothing written
    finally:
        kill(child.pid)
        kill(orphan)
        child.join(60)


@pytest.mark.parametrize("other, says", [
    ("frames=2048", "was made with frames=1024, this call asks frames=2048"),
    ("reward=shaped", "was made with env/reward=trp/homeo, this call asks "
                      "env/reward=trp/shaped"),
    ("base=tiny_other", "was made with base=tiny, this call asks base=tiny_other"),
])
def test_a_call_with_another_set_up_than_its_studys_is_refused_before_it_writes(
        tmp_path, fake, capsys, other, says):
    assert status(args(tmp_path, fake, "trials=1")) == 0
    journal = tmp_path / "study" / search.JOURNAL
    before = journal.read_bytes()
    assert status(args(tmp_path, fake, "trials=2", other)) == 2
    assert says in one_error(capsys)
    assert journal.read_bytes() == before
    assert status(args(tmp_path, fake, "trials=2")) == 0  # its own set-up carries on
    assert len(trials(tmp_path)) == 2


def test_a_study_whose_base_overlay_changed_is_refused(tmp_path, capsys):
    folder = tmp_path / "fake"
    (folder / "conf" / "experiment").mkdir(parents=True)
    (folder / "train.py").write_text(FAKE_TRAIN)
    overlay = folder / "conf" / "experiment" / "tiny.yaml"
    overlay.write_text("collector:\n  num_envs: 1\n")
    script = folder / "train.py"
    assert status(args(tmp_path, script, "trials=1")) == 0
    overlay.write_text("collector:\n  num_envs: 1\nagent:\n  epochs: 10\n")
    assert status(args(tmp_path, script, "trials=2")) == 2
    assert "conf/experiment/tiny.yaml is not what it was" in one_error(capsys)
    assert len(trials(tmp_path)) == 1


def test_a_call_holds_its_studys_lock_while_it_runs_and_leaves_none(tmp_path, fake,
                                                                     monkeypatch):
    held, real = [], search.Search.run

    def run(self):
        held.append(live_holder(self.folder))
        return real(self)
    monkeypatch.setattr(search.Search, "run", run)
    assert status(args(tmp_path, fake, "trials=1")) == 0
    assert [(h.pid, h.host) for h in held] == [(os.getpid(), HOST)]
    assert live_holder(tmp_path / "study") is None
    assert not (tmp_path / "study" / ".lock").exists()


# ------------------------------------------------------------ a damaged journal
@pytest.fixture(scope="module")
def one_trial(tmp_path_factory, fake) -> Path:
    """A study with one finished trial (and its run); copy it with :func:`copy_of`."""
    root = tmp_path_factory.mktemp("one_trial")
    assert status(args(root, fake, "trials=1")) == 0
    return root


def copy_of(one_trial: Path, root: Path) -> Path:
    for name in ("study", "runs"):
        shutil.copytree(one_trial / name, root / name)
    return root / "study" / search.JOURNAL


def test_a_journal_whose_last_record_a_kill_cut_short_goes_on_without_it(
        one_trial, tmp_path, fake, capsys):
    journal = copy_of(one_trial, tmp_path)
    last = journal.read_bytes().splitlines()[-1]
    with open(journal, "ab") as f:
        f.write(last[:len(last) // 2])  # a record half-written when the call was killed
    assert status(args(tmp_path, fake, "trials=2")) == 0
    err = capsys.readouterr().err.splitlines()
    warnings = [line for line in err if line.startswith("warning:")]
    assert len(warnings) == 1 and not [line for line in err if line.startswith("error")]
    assert warnings[0].startswith(f"warning: {journal}: dropped its last record, which a "
                                  f"kill cut short")
    table = trials(tmp_path)
    assert list(table["number"]) == [0, 1] and set(table["state"]) == {"COMPLETE"}
    assert table["objective"][0] == trials(one_trial)["objective"][0]
    assert all(isinstance(json.loads(line), dict)
               for line in journal.read_bytes().splitlines())


def test_a_journal_with_a_damaged_line_is_refused_in_one_line_and_changes_nothing(
        one_trial, tmp_path, fake, capsys):
    journal = copy_of(one_trial, tmp_path)
    first, rest = journal.read_bytes().split(b"\n", 1)
    journal.write_bytes(first + b"\n\x00\x00\x00garbage\n" + rest)
    before = {p: p.read_bytes() for p in (journal, journal.with_name(search.TRIALS))}
    assert status(args(tmp_path, fake, "trials=2")) == 2
    error = one_error(capsys)
    assert error.startswith(f"error: {journal} is damaged: line 2 of ")
    assert "git checkout" in error and "cut it before line 2" in error
    assert {p: p.read_bytes() for p in before} == before
    assert len(calls(tmp_path)) == 1  # no trial started


def test_a_journal_that_lost_its_trials_is_refused_and_trials_csv_is_kept(
        one_trial, tmp_path, fake, capsys):
    journal = copy_of(one_trial, tmp_path)
    journal.write_bytes(b"")  # emptied, or replaced by an older copy
    table = journal.with_name(search.TRIALS)
    before = table.read_bytes()
    assert status(args(tmp_path, fake, "trials=2")) == 2
    error = one_error(capsys)
    assert error.startswith(f"error: {table} lists trial 0 that {journal} does not "
                                f"hold")
    assert table.read_bytes() == before and journal.read_bytes() == b""


def test_an_optuna_lock_a_killed_call_left_is_removed_with_a_warning(
        one_trial, tmp_path, fake, capsys):
    journal = copy_of(one_trial, tmp_path)
    optuna_lock = journal.with_name(search.JOURNAL + ".lock")
    optuna_lock.symlink_to(journal)  # as Optuna's JournalFileSymlinkLock makes it
    assert status(args(tmp_path, fake, "trials=1")) == 0  # (Optuna would wait 30 s)
    warnings = lines(capsys, "warning:")
    assert warnings == [f"warning: removed {optuna_lock}, left by a search call killed "
                        f"while it wrote the journal"]
    assert not os.path.lexists(optuna_lock)
