"""``python -m neural_homeostat.runs.snapshot RUN DEST`` taken while the run is still
writing: the copy is one consistent state of the run (whole rows of ``metrics.csv`` up
to the checkpoint's iteration, a checkpoint that loads, the config), never a torn
file; a run it cannot copy so is refused in one ``error:`` line and nothing is written.

The run is written here as the training loop writes it (a row of ``metrics.csv``, then
``checkpoints/last.pt`` replaced by a rename), by a thread that runs beside the
snapshots and stops halfway through each row."""

from __future__ import annotations

import threading
import time
from pathlib import Path

from neural_homeostat.runs import checkpoint as ckpt
from neural_homeostat.runs import snapshot
from neural_homeostat.runs.layout import CONFIG_FILE, METRICS_FILE, SUMMARY_FILE, last_checkpoint

CONFIG = "seed: 0\niterations: 1000\n"
HEADER = "iteration,frames,train/reward_mean\n"


def row(k: int) -> str:
    return f"{k},{256 * k},{0.5 + k / 1000!r}\n"


def save_checkpoint(run: Path, k: int) -> None:
    ckpt.save(last_checkpoint(run), {
        "iteration": k, "frames": 256 * k, "actor": {}, "critic": {}, "optimizer": {},
        "counters": {}, "rng": {}, "seeds": {"seed": 0}, "config": {"seed": 0}})


def a_run(run: Path, rows: int, checkpoint: int | None, torn: str = "") -> Path:
    run.mkdir(parents=True)
    (run / CONFIG_FILE).write_text(CONFIG)
    (run / METRICS_FILE).write_text(HEADER + "".join(row(k) for k in range(1, rows + 1))
                                    + torn)
    if checkpoint is not None:
        save_checkpoint(run, checkpoint)
    return run


def assert_consistent(dest: Path) -> int:
    """The snapshot in ``dest`` is one state of a run: whole lines, the rows of the
    checkpoint's iterations exactly, the config; the checkpoint's iteration."""
    k = int(ckpt.load(last_checkpoint(dest))["iteration"])
    text = (dest / METRICS_FILE).read_text()
    assert text.endswith("\n")
    assert text == HEADER + "".join(row(i) for i in range(1, k + 1))
    assert (dest / CONFIG_FILE).read_text() == CONFIG
    assert not (dest / SUMMARY_FILE).exists()
    return k


def test_a_snapshot_of_a_run_caught_between_a_row_and_its_checkpoint_is_the_checkpoints_state(
        tmp_path):
    # rows 1-3 logged, a 4th half-written, the checkpoint of iteration 2 on disk
    run = a_run(tmp_path / "run", rows=3, checkpoint=2, torn="4,1024,0.5")
    copied = snapshot.snapshot(run, tmp_path / "snap")
    assert copied == [CONFIG_FILE, METRICS_FILE, "checkpoints/last.pt"]
    assert assert_consistent(tmp_path / "snap") == 2


def test_every_snapshot_taken_while_the_run_writes_is_consistent(tmp_path):
    run = a_run(tmp_path / "run", rows=1, checkpoint=1)
    stop, written = threading.Event(), [1]

    def write() -> None:  # as the loop: the row (cut in two here), then its checkpoint
        with open(run / METRICS_FILE, "a") as f:
            k = 1
            while not stop.is_set():
                k += 1
                line = row(k)
                f.write(line[:5])
                f.flush()
                time.sleep(0.002)
                f.write(line[5:])
                f.flush()
                save_checkpoint(run, k)
                written.append(k)
    writer = threading.Thread(target=write)
    writer.start()
    seen = []
    try:
        for _ in range(25):
            snapshot.snapshot(run, tmp_path / "snap")  # replaces the previous one
            seen.append(assert_consistent(tmp_path / "snap"))
    finally:
        stop.set()
        writer.join()
    assert len(written) > 5 and len(set(seen)) > 1  # the run moved on meanwhile
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run", "snap"]  # no temporaries


def test_a_finished_run_is_copied_with_its_summary_and_without_its_checkpoint(tmp_path):
    run = a_run(tmp_path / "run", rows=3, checkpoint=3)
    (run / SUMMARY_FILE).write_text('{"iteration": 3}')
    assert snapshot.snapshot(run, tmp_path / "snap") == [CONFIG_FILE, METRICS_FILE,
                                                         SUMMARY_FILE]
    assert (tmp_path / "snap" / METRICS_FILE).read_text() == (run / METRICS_FILE).read_text()
    assert not last_checkpoint(tmp_path / "snap").exists()


def refused(tmp_path, capsys, run: Path, dest: Path) -> str:
    before = sorted(p.name for p in tmp_path.iterdir())
    assert snapshot.main([str(run), str(dest)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ")
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing written
    return err[0]


def test_a_run_with_no_checkpoint_yet_is_refused_in_one_line(tmp_path, capsys):
    run = a_run(tmp_path / "run", rows=0, checkpoint=None)
    assert "nothing to continue from" in refused(tmp_path, capsys, run, tmp_path / "snap")


def test_a_run_whose_checkpoint_does_not_load_is_refused_in_one_line(tmp_path, capsys):
    run = a_run(tmp_path / "run", rows=2, checkpoint=2)
    path = last_checkpoint(run)
    path.write_bytes(path.read_bytes()[:1000])  # what a copy cut short would leave
    assert "corrupt or unreadable" in refused(tmp_path, capsys, run, tmp_path / "snap")


def test_a_folder_of_other_files_is_not_replaced_by_a_snapshot(tmp_path, capsys):
    run = a_run(tmp_path / "run", rows=2, checkpoint=2)
    (tmp_path / "notes").mkdir()
    (tmp_path / "notes" / "todo.txt").write_text("keep me")
    assert "holds files but no run" in refused(tmp_path, capsys, run, tmp_path / "notes")
    assert (tmp_path / "notes" / "todo.txt").read_text() == "keep me"
