"""File-system failures of a run directory are one sentence naming the path and the
cause, exit 2, and leave nothing new behind."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest
from _fixtures import run_train_in_process


def run_train(*args: str) -> subprocess.CompletedProcess:
    """``train.py experiment=tiny ARGS``, run in this process (``tests/_fixtures.py``)."""
    return run_train_in_process("experiment=tiny", *args)


def one_error_line(done: subprocess.CompletedProcess, *says: str) -> str:
    assert done.returncode == 2, done.stderr[-2000:]
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), done.stderr[-2000:]
    assert all(s in lines[0] for s in says), lines[0]
    return lines[0]


def tree(path: Path) -> list[str]:
    return sorted(str(p.relative_to(path)) for p in path.rglob("*"))


def test_a_run_directory_under_a_regular_file_is_one_sentence(tmp_path):
    (tmp_path / "afile").write_text("x")
    before = tree(tmp_path)
    one_error_line(run_train(f"hydra.run.dir={tmp_path / 'afile' / 'run'}"),
                   str(tmp_path / "afile" / "run"), "is a file, not a folder")
    assert tree(tmp_path) == before


def test_a_run_directory_name_too_long_is_one_sentence_and_leaves_no_parent(tmp_path):
    target = tmp_path / "parent" / ("x" * 300)
    one_error_line(run_train(f"hydra.run.dir={target}"),
                   "longer than the file system allows")
    assert tree(tmp_path) == []


def test_resuming_a_run_whose_lock_is_a_folder_is_one_sentence(tmp_path, tiny_run):
    run = tiny_run  # a copy of the session's finished tiny run, under tmp_path
    (run / ".lock").mkdir()
    before = tree(tmp_path)
    one_error_line(run_train(f"resume={run}"), str(run / ".lock"),
                   "it is a folder, not a file")
    assert tree(tmp_path) == before


@pytest.mark.skipif(os.geteuid() != 0 or not shutil.which("mount"),
                    reason="mounting a read-only tmpfs needs root")
def test_a_run_directory_on_a_read_only_file_system_is_one_sentence(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "ro,size=1m", "tmpfs", str(ro)],
                      capture_output=True).returncode != 0:
        pytest.skip("this machine does not let a test mount a tmpfs")
    try:
        one_error_line(run_train(f"hydra.run.dir={ro / 'run'}"), str(ro / "run"),
                       "read-only")
    finally:
        subprocess.run(["umount", str(ro)], capture_output=True)
