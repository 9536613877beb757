"""What resume relies on is checked, repaired with a warning, or refused in one line;
and an iteration done again after a kill never reaches a logger twice."""

from __future__ import annotations

import logging
import shutil
from pathlib import Path

import pytest

from neural_homeostat.training import CheckpointError, TrainingInterrupted, loop, train
from neural_homeostat.runs.metrics import MetricsCSV
from neural_homeostat.training.loggers import RunLogger


class Killed(BaseException):
    """Stands in for ``kill -9`` at a chosen point (no handler of the loop takes it)."""


def torchrl_steps(run: Path, name: str = "train/lr") -> list[int]:
    """The steps TorchRL's CSV log of the run holds for ``name``, in file order."""
    lines = (run / "torchrl" / "scalars" / f"{name}.csv").read_text().splitlines()
    return [int(line.split(",")[0]) for line in lines]


def metrics_iterations(run: Path) -> list[int]:
    lines = (run / "metrics.csv").read_text().splitlines()[1:]
    return [int(line.split(",")[0]) for line in lines]


@pytest.fixture(scope="module")
def whole_run(tmp_path_factory, compose_config):
    """A tiny run of 3 iterations, uninterrupted: what each repaired run must match."""
    run = tmp_path_factory.mktemp("whole") / "run"
    train(compose_config("iterations=3", "checkpoint.interval=0"), run)
    return run


@pytest.fixture
def stopped_run(compose_config, tmp_path, monkeypatch, interrupt_at):
    """The same run stopped by Ctrl-C after iteration 2 (checkpoint at 2)."""
    run = tmp_path / "run"
    with monkeypatch.context() as patch:
        interrupt_at(2, patch)
        with pytest.raises(TrainingInterrupted):
            train(compose_config("iterations=3", "checkpoint.interval=0"), run)
    return run


def resume(compose_config, run: Path) -> None:
    train(compose_config(f"resume={run}"))


# ------------------------------------------------ re-done iterations, the loggers
def test_a_kill_before_the_checkpoint_sends_the_redone_iteration_once(
        compose_config, tmp_path, monkeypatch, whole_run):
    run = tmp_path / "run"
    real_save = loop.save

    def save(run_dir, progress, *args, **kwargs):
        if progress.iteration == 2:
            raise Killed  # the row of iteration 2 is in metrics.csv, its checkpoint not
        return real_save(run_dir, progress, *args, **kwargs)
    with monkeypatch.context() as patch:
        patch.setattr(loop, "save", save)
        with pytest.raises(Killed):
            train(compose_config("iterations=3", "checkpoint.interval=0"), run)
    assert metrics_iterations(run) == [1, 2]
    resume(compose_config, run)
    assert torchrl_steps(run) == [1, 2, 3]
    assert metrics_iterations(run) == [1, 2, 3]
    assert (run / "metrics.csv").read_text() == (whole_run / "metrics.csv").read_text() \
        or _same_but_times(run, whole_run)


def test_a_kill_between_the_checkpoint_and_the_loggers_sends_them_the_lost_row(
        compose_config, tmp_path, monkeypatch, caplog):
    run = tmp_path / "run"
    real_publish = RunLogger.publish

    def publish(self, row):
        if int(row["iteration"]) == 2:
            raise Killed  # checkpoint 2 is on disk, the loggers never got row 2
        return real_publish(self, row)
    with monkeypatch.context() as patch:
        patch.setattr(RunLogger, "publish", publish)
        with pytest.raises(Killed):
            train(compose_config("iterations=3", "checkpoint.interval=0",
                                 "logger.tensorboard=true"), run)
    assert torchrl_steps(run) == [1]
    with caplog.at_level(logging.INFO):
        resume(compose_config, run)
    assert "sending the loggers iteration 2" in caplog.text
    assert torchrl_steps(run) == [1, 2, 3]
    event_accumulator = pytest.importorskip(
        "tensorboard.backend.event_processing.event_accumulator")
    events = event_accumulator.EventAccumulator(str(run / "tensorboard"),
                                                size_guidance={"scalars": 0})
    events.Reload()
    assert [e.step for e in events.Scalars("train/lr")] == [1, 2, 3]


def test_a_resume_drops_steps_an_older_version_sent_before_its_checkpoint(
        compose_config, stopped_run):
    scalars = stopped_run / "torchrl" / "scalars" / "train" / "lr.csv"
    scalars.write_text(scalars.read_text() + "3,0.5\n")  # sent, then its checkpoint lost
    resume(compose_config, stopped_run)
    assert torchrl_steps(stopped_run) == [1, 2, 3]
    assert scalars.read_text().splitlines()[-1] != "3,0.5"


# ----------------------------------------------------------------- metrics.csv
def _same_but_times(a: Path, b: Path) -> bool:
    """metrics.csv of two runs agree in every column but the wall-clock ones."""
    import pandas as pd

    x, y = pd.read_csv(a / "metrics.csv"), pd.read_csv(b / "metrics.csv")
    timed = [c for c in x.columns if c.startswith(("train/time_", "train/fps"))]
    return x.drop(columns=timed).equals(y.drop(columns=timed))


def test_a_deleted_metrics_csv_is_rebuilt_from_torchrls_log(compose_config, stopped_run,
                                                           caplog, whole_run):
    before = (stopped_run / "metrics.csv").read_text()
    (stopped_run / "metrics.csv").unlink()
    with caplog.at_level(logging.WARNING):
        resume(compose_config, stopped_run)
    assert "rebuilt the rows of iterations 1-2 from TorchRL's log" in caplog.text
    after = (stopped_run / "metrics.csv").read_text().splitlines(keepends=True)
    assert "".join(after[:3]) == before  # the rows as they were, digit for digit
    assert _same_but_times(stopped_run, whole_run)


def test_a_deleted_metrics_csv_with_no_torchrl_log_is_refused(compose_config,
                                                              stopped_run):
    (stopped_run / "metrics.csv").unlink()
    shutil.rmtree(stopped_run / "torchrl")
    with pytest.raises(CheckpointError, match="metrics.csv is missing, and TorchRL's "
                                              "log of the run .* cannot give them back"):
        resume(compose_config, stopped_run)
    assert not (stopped_run / "metrics.csv").exists()


def _torchrl_log(folder: Path, loss: dict[int, float]) -> Path:
    scalars = folder / "scalars" / "train"
    scalars.mkdir(parents=True)
    (scalars / "lr.csv").write_text("".join(f"{k},0.001\n" for k in loss))
    (scalars / "loss.csv").write_text("".join(f"{k},{v!r}\n" for k, v in loss.items()))
    return folder


COLUMNS = ("iteration", "frames", "train/loss")
TORN = "iteration,frames,train/loss\n1,256,0.5\n2,512,0.25\n3,768,0.12"
"""metrics.csv whose last row lost the end of its last value (0.125) to a kill."""


def test_a_row_torn_in_its_last_field_is_rebuilt_not_kept_changed(tmp_path, caplog):
    path = tmp_path / "metrics.csv"
    path.write_text(TORN)
    torchrl = _torchrl_log(tmp_path / "torchrl", {1: 0.5, 2: 0.25, 3: 0.125})
    with caplog.at_level(logging.WARNING):
        MetricsCSV(path, COLUMNS, resume_from=3, torchrl_dir=torchrl,
                   frames_per_iteration=256).close()
    assert "dropped its last row, which a kill cut short" in caplog.text
    assert path.read_text().splitlines() == [
        "iteration,frames,train/loss", "1,256,0.5", "2,512,0.25", "3,768,0.125"]


def test_a_torn_row_torchrl_cannot_give_back_is_refused(tmp_path):
    path = tmp_path / "metrics.csv"
    path.write_text(TORN)
    with pytest.raises(CheckpointError, match="metrics.csv lacks iteration 3, and"):
        MetricsCSV(path, COLUMNS, resume_from=3, torchrl_dir=tmp_path / "none",
                   frames_per_iteration=256)
    assert path.read_text() == TORN  # refused: nothing changed


# ----------------------------------------------------------------- config.yaml
def test_a_truncated_config_yaml_is_written_again_from_the_checkpoint(
        compose_config, stopped_run, caplog):
    config = stopped_run / "config.yaml"
    whole = config.read_text()
    config.write_text(whole[: len(whole) // 2])
    with caplog.at_level(logging.WARNING):
        resume(compose_config, stopped_run)
    assert "config.yaml was missing or damaged: written again" in caplog.text
    assert config.read_text() == whole


def test_another_tasks_checkpoint_is_refused_in_one_sentence(compose_config, tmp_path,
                                                             stopped_run):
    other = tmp_path / "thermal"
    train(compose_config("env=thermal", "iterations=1"), other)
    shutil.copy(other / "checkpoints" / "last.pt", stopped_run / "checkpoints" / "last.pt")
    before = sorted(p.name for p in stopped_run.rglob("*"))
    with pytest.raises(CheckpointError, match=r"is the checkpoint of another run than "
                                              r".*config.yaml: env.name is 'thermal' "
                                              r"there and 'trp' in config.yaml"):
        resume(compose_config, stopped_run)
    assert sorted(p.name for p in stopped_run.rglob("*")) == before
    assert not (stopped_run / "summary.json").exists()


# ------------------------------------------------------- columns added since
def test_a_metrics_csv_without_the_columns_added_since_resumes_with_nan_in_them(
        tmp_path, caplog):
    path = tmp_path / "metrics.csv"
    path.write_text("iteration,frames\n1,256\n2,512\n")
    with caplog.at_level(logging.WARNING):
        MetricsCSV(path, ("iteration", "frames", "update/kl"), resume_from=2).close()
    assert "without the columns update/kl" in caplog.text
    assert path.read_text().splitlines() == [
        "iteration,frames,update/kl", "1,256,nan", "2,512,nan"]


def test_a_metrics_csv_with_a_column_this_run_does_not_log_is_refused(tmp_path):
    from neural_homeostat.runs.metrics import ColumnsError
    path = tmp_path / "metrics.csv"
    path.write_text("iteration,frames,old/gone\n1,256,0.5\n")
    with pytest.raises(ColumnsError, match="other columns"):
        MetricsCSV(path, ("iteration", "frames"), resume_from=1)
    assert path.read_text() == "iteration,frames,old/gone\n1,256,0.5\n"
