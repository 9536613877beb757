"""Checkpoints round-trip, and a missing or damaged one is a clear error."""

from __future__ import annotations

import os
import random
from pathlib import Path

import numpy as np
import pytest
import torch

from neural_homeostat.runs import checkpoint as ckpt


def payload() -> dict:
    net = torch.nn.Linear(3, 2)
    opt = torch.optim.Adam(net.parameters(), eps=1e-5)
    return {"iteration": 4, "frames": 1024, "actor": net.state_dict(),
            "critic": net.state_dict(), "optimizer": opt.state_dict(),
            "counters": {"deaths": 3, "physics_errors": 1, "episodes": 4},
            "rng": ckpt.rng_state(), "seeds": {"seed": 0}, "config": {"seed": 0}}


def test_a_checkpoint_round_trips(tmp_path):
    saved = payload()
    path = ckpt.save(tmp_path / "checkpoints" / ckpt.LAST, saved)
    loaded = ckpt.load(path)
    assert loaded["iteration"] == 4 and loaded["counters"] == saved["counters"]
    for key, value in saved["actor"].items():
        assert torch.equal(loaded["actor"][key], value)


def test_saving_leaves_no_temporary_file(tmp_path):
    ckpt.save(tmp_path / ckpt.LAST, payload())
    assert [p.name for p in tmp_path.iterdir()] == [ckpt.LAST]


def test_the_generator_states_round_trip(tmp_path):
    ckpt.save(tmp_path / ckpt.LAST, payload())
    expected = (torch.rand(3), np.random.rand(3), random.random())
    ckpt.set_rng_state(ckpt.load(tmp_path / ckpt.LAST)["rng"])
    again = (torch.rand(3), np.random.rand(3), random.random())
    assert torch.equal(expected[0], again[0])
    assert np.array_equal(expected[1], again[1]) and expected[2] == again[2]


def test_a_missing_checkpoint_is_a_clear_error(tmp_path):
    with pytest.raises(ckpt.CheckpointError, match="no checkpoint at .*last.pt"):
        ckpt.load(tmp_path / ckpt.LAST)


def test_a_truncated_checkpoint_is_a_clear_error(tmp_path):
    path = ckpt.save(tmp_path / ckpt.LAST, payload())
    path.write_bytes(path.read_bytes()[:200])
    with pytest.raises(ckpt.CheckpointError, match="corrupt or unreadable"):
        ckpt.load(path)


def test_a_file_that_is_not_a_checkpoint_is_a_clear_error(tmp_path):
    path = tmp_path / ckpt.LAST
    torch.save({"weights": torch.zeros(2)}, path)
    with pytest.raises(ckpt.CheckpointError, match="not a neural_homeostat checkpoint"):
        ckpt.load(path)


def test_a_checkpoint_damaged_on_disk_is_reported_corrupt_not_loaded(tmp_path):
    # torch.load itself would load a flipped byte in tensor data without noticing
    path = ckpt.save(tmp_path / ckpt.LAST, payload())
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(ckpt.CheckpointError, match="corrupt"):
        ckpt.load(path)


def test_a_checkpoint_of_the_first_format_without_a_checksum_still_loads(tmp_path):
    path = tmp_path / ckpt.LAST
    torch.save({"format": 1, **payload()}, path)
    assert ckpt.load(path)["iteration"] == payload()["iteration"]


def test_two_writers_never_share_a_temporary_file(tmp_path, monkeypatch):
    seen = []
    real_open = open

    def spy(file, *args, **kwargs):
        seen.append(Path(file).name)
        return real_open(file, *args, **kwargs)

    monkeypatch.setattr("builtins.open", spy)
    ckpt.save(tmp_path / ckpt.LAST, payload())
    ckpt.save(tmp_path / ckpt.LAST, payload())
    temps = [name for name in seen if name.endswith(".tmp")]
    assert len(temps) == 2 and temps[0] != temps[1]
    assert str(os.getpid()) in temps[0]


def test_a_copy_to_an_iteration_snapshot_cut_short_leaves_no_snapshot_and_no_temporary(
        compose_config, tmp_path, monkeypatch):
    import shutil

    from neural_homeostat.training import TrainingInterrupted, train

    def cut_short(src, dst, *args, **kwargs):
        with open(src, "rb") as f, open(dst, "wb") as g:
            g.write(f.read(100))  # a kill (here: Ctrl-C) mid-copy
        raise KeyboardInterrupt

    monkeypatch.setattr(shutil, "copyfile", cut_short)
    with pytest.raises((TrainingInterrupted, KeyboardInterrupt)):
        train(compose_config("iterations=2"), tmp_path)
    folder = tmp_path / "checkpoints"
    assert not list(folder.glob("iter_*.pt"))
    assert not list(folder.glob(".*.tmp"))
