"""A run records in its checkpoint the kind of machine it started on (the CPU's vendor
and torch's CPU capability, ``machine_kind()``); resumed on a machine of another kind
(a run copied between machines) it goes on and says once, in train.log and on stderr,
that its floats no longer repeat the first machine's. The recorded kind is faked here:
the checkpoint is written again with another kind, or with none (an older run)."""

from __future__ import annotations

import logging
import shutil
from pathlib import Path

import pytest

from neural_homeostat.runs import checkpoint as ckpt
from neural_homeostat.runs.layout import last_checkpoint
from neural_homeostat.training import TrainingInterrupted, loop, train
from neural_homeostat.training.runtime import cpu_vendor, machine_kind
from neural_homeostat.training.schedule import Stream

HERE = machine_kind()
OTHER = "amd-AVX2" if HERE != "amd-AVX2" else "intel-AVX512"


@pytest.fixture(scope="module")
def stopped(tmp_path_factory, compose_config) -> Path:
    """A 2-iteration tiny run stopped by Ctrl-C in its second iteration (the
    checkpoint of iteration 1 on disk); read it only."""
    run = tmp_path_factory.mktemp("machine") / "run"
    real = loop.derive_seed

    def seed(root, stream, k=0):
        if stream == Stream.TRAIN_TORCH and k == 1:
            raise KeyboardInterrupt
        return real(root, stream, k)
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(loop, "derive_seed", seed)
        with pytest.raises(TrainingInterrupted):
            train(compose_config("iterations=2"), run)
    return run


def recorded_as(stopped: Path, to: Path, machines: list[str] | None) -> Path:
    """A copy of the stopped run at ``to`` whose checkpoint records ``machines`` (None:
    no record, as a checkpoint of an older version)."""
    shutil.copytree(stopped, to)
    path = last_checkpoint(to)
    state = ckpt.load(path)
    state.pop("format")
    if machines is None:
        del state["machines"]
    else:
        state["machines"] = machines
    ckpt.save(path, state)
    return to


@pytest.fixture
def train_log(tmp_path):
    """A file handler on the root logger, as Hydra's ``train.log`` is; reads its text."""
    path = tmp_path / "train.log"
    handler = logging.FileHandler(path)
    root = logging.getLogger()
    root.addHandler(handler)
    yield lambda: path.read_text()
    root.removeHandler(handler)
    handler.close()


def said(text: str, words: str) -> list[str]:
    return [line for line in text.splitlines() if words in line]


def test_the_machine_kind_is_the_vendor_and_torchs_capability():
    import torch

    assert HERE == f"{cpu_vendor()}-{torch.backends.cpu.get_cpu_capability()}"
    assert cpu_vendor() in ("intel", "amd", "other")


def test_a_run_records_the_kind_of_machine_it_started_on(stopped):
    assert ckpt.load(last_checkpoint(stopped))["machines"] == [HERE]


def test_a_run_resumed_on_another_kind_of_machine_goes_on_and_says_so_once(
        stopped, tmp_path, compose_config, capsys, train_log):
    run = recorded_as(stopped, tmp_path / "run", [OTHER])
    out = train(compose_config(f"resume={run}"), None)
    assert out["iteration"] == 2
    lines = said(capsys.readouterr().err, "started on a machine of kind")
    assert len(lines) == 1
    assert lines[0].startswith(f"warning: this run was started on a machine of kind "
                               f"{OTHER} and continues on one of kind {HERE}")
    assert "floats will no longer repeat" in lines[0]
    assert len(said(train_log(), f"kind {OTHER} and continues on one of kind {HERE}")) == 1
    assert ckpt.load(last_checkpoint(run))["machines"] == [OTHER, HERE]


def test_a_run_resumed_on_its_own_kind_of_machine_says_nothing_of_it(
        stopped, tmp_path, compose_config, capsys, train_log):
    run = recorded_as(stopped, tmp_path / "run", [HERE])
    assert train(compose_config(f"resume={run}"), None)["iteration"] == 2
    err, log = capsys.readouterr().err, train_log()
    for words in ("started on a machine of kind", "records no machine kind"):
        assert not said(err, words) and not said(log, words)
    assert ckpt.load(last_checkpoint(run))["machines"] == [HERE]


def test_a_run_from_before_the_record_resumes_with_a_note_that_its_kind_is_unknown(
        stopped, tmp_path, compose_config, capsys, train_log):
    run = recorded_as(stopped, tmp_path / "run", None)
    assert train(compose_config(f"resume={run}"), None)["iteration"] == 2
    lines = said(capsys.readouterr().err, "records no machine kind")
    assert len(lines) == 1 and lines[0].startswith("note: ")
    assert "is unknown" in lines[0] and HERE in lines[0]
    assert len(said(train_log(), "records no machine kind")) == 1
    assert ckpt.load(last_checkpoint(run))["machines"] == [HERE]
