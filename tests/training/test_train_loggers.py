"""TensorBoard and W&B (offline) get every scalar of a tiny run, as metrics.csv has it."""

from __future__ import annotations

import math
import os
import struct
from pathlib import Path

import pandas as pd
import pytest

from neural_homeostat.training import ConfigError, TrainingInterrupted, train
from neural_homeostat.training.loggers import make_loggers


def logged_scalars(run_dir: Path) -> dict[str, dict[int, float]]:
    """The ``prefix/name`` columns of metrics.csv: tag -> {iteration: value} (no NaN)."""
    metrics = pd.read_csv(run_dir / "metrics.csv")
    out: dict[str, dict[int, float]] = {}
    for column in metrics.columns:
        if "/" not in column:
            continue
        values = {int(k): float(v) for k, v in zip(metrics["iteration"], metrics[column])
                  if not math.isnan(v)}
        if values:
            out[column] = values
    return out


def test_tensorboard_events_hold_every_scalar_of_the_run(compose_config, tmp_path):
    event_accumulator = pytest.importorskip(
        "tensorboard.backend.event_processing.event_accumulator")
    train(compose_config("logger.tensorboard=true"), tmp_path)
    events = event_accumulator.EventAccumulator(str(tmp_path / "tensorboard"),
                                                size_guidance={"scalars": 0})
    events.Reload()
    expected = logged_scalars(tmp_path)
    assert {"train/lr", "loss/total", "eval/length_mean"} <= set(expected)
    assert set(events.Tags()["scalars"]) == set(expected)
    for tag, values in expected.items():
        got = {e.step: e.value for e in events.Scalars(tag)}
        assert got == pytest.approx(values, rel=1e-6), tag


def test_tensorboard_gets_the_config_as_hparams(compose_config, tmp_path):
    event_accumulator = pytest.importorskip(
        "tensorboard.backend.event_processing.event_accumulator")
    from tensorboard.plugins.hparams import plugin_data_pb2

    train(compose_config("logger.tensorboard=true", "agent.lr=0.0005"), tmp_path)
    (hparams_dir,) = [p for p in (tmp_path / "tensorboard").iterdir() if p.is_dir()]
    events = event_accumulator.EventAccumulator(str(hparams_dir))
    events.Reload()
    start = plugin_data_pb2.HParamsPluginData.FromString(
        events.PluginTagToContent("hparams")["_hparams_/session_start_info"])
    hparams = start.session_start_info.hparams
    assert hparams["agent.lr"].number_value == pytest.approx(0.0005)
    assert hparams["agent.hidden"].string_value == "[256, 64]"  # a list, as text
    assert hparams["env.name"].string_value == "trp"


# ----------------------------------------------------------------------- W&B
def wandb_records(path: Path) -> list[bytes]:
    """The records of a W&B run file (``run-<id>.wandb``): a 7-byte header (``:W&B``,
    a 2-byte magic, a version byte), then 32 KiB blocks of chunks, each a 7-byte
    header (CRC-32C, little-endian length, type: 1 full, 2 first, 3 middle, 4 last)
    and its bytes; a block's tail shorter than a header is padding."""
    data = path.read_bytes()
    assert data[:4] == b":W&B", data[:8]
    block, pos, records, part = 32768, 7, [], b""
    while pos + 7 <= len(data):
        if block - pos % block < 7:
            pos += block - pos % block
            continue
        _, length, kind = struct.unpack("<IHB", data[pos:pos + 7])
        chunk, pos = data[pos + 7:pos + 7 + length], pos + 7 + length
        part = chunk if kind in (1, 2) else part + chunk
        if kind in (1, 4):
            records.append(part)
    return records


def wandb_history(path: Path, wait_s: float = 30.0) -> dict[str, dict[int, float]]:
    """History of a W&B run file: metric -> {its ``prefix/step``: value}.

    Waits up to ``wait_s`` for the file's exit record: wandb's own writer process can
    still be writing the file's last block when the run's ``finish()`` has returned.
    """
    import json
    import time

    from wandb.proto import wandb_internal_pb2

    deadline = time.monotonic() + wait_s
    while True:
        records = []
        for raw in wandb_records(path):
            record = wandb_internal_pb2.Record()
            record.ParseFromString(raw)
            records.append(record)
        kinds = [r.WhichOneof("record_type") for r in records]
        if "exit" in kinds or time.monotonic() > deadline:
            break
        time.sleep(0.2)
    assert "exit" in kinds, f"{path} has no exit record after {wait_s} s"
    out: dict[str, dict[int, float]] = {}
    for record, kind in zip(records, kinds):
        if kind != "history":
            continue
        row = {"/".join(item.nested_key) or item.key: json.loads(item.value_json)
               for item in record.history.item}
        for key, value in row.items():
            prefix, _, name = key.rpartition("/")
            if name == "step" or key.startswith("_") or not prefix:
                continue
            out.setdefault(key, {})[int(row[f"{prefix}/step"])] = float(value)
    return out


@pytest.fixture
def wandb_home(tmp_path, monkeypatch):
    """W&B with no account and no mode chosen, its settings and caches in tmp_path."""
    pytest.importorskip("wandb")
    home = tmp_path / "home"
    home.mkdir()
    for var in ("WANDB_API_KEY", "WANDB_MODE", "WANDB_BASE_URL"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setenv("HOME", str(home))
    monkeypatch.setenv("NETRC", str(home / "netrc"))
    for var in ("WANDB_DIR", "WANDB_CACHE_DIR", "WANDB_CONFIG_DIR", "WANDB_DATA_DIR"):
        monkeypatch.setenv(var, str(home / "wandb"))
    monkeypatch.setenv("WANDB_SILENT", "true")
    return home


def wandb_files(run_dir: Path) -> list[Path]:
    return sorted((run_dir / "wandb").glob("offline-run-*/run-*.wandb"))


def test_an_offline_wandb_run_holds_every_scalar_of_the_run(compose_config, tmp_path,
                                                            wandb_home):
    run_dir = tmp_path / "run"
    train(compose_config("logger.wandb=true", "logger.wandb_offline=true"), run_dir)
    files = wandb_files(run_dir)
    assert len(files) == 1, files
    history = wandb_history(files[0])
    expected = logged_scalars(run_dir)
    assert {"train/lr", "loss/total", "eval/length_mean"} <= set(expected)
    assert set(history) == set(expected)
    for key, values in expected.items():
        assert history[key] == pytest.approx(values, rel=1e-9), key
    assert "WANDB_MODE" not in os.environ  # offline for this run only


def test_a_resumed_run_continues_its_wandb_run(compose_config, tmp_path, wandb_home,
                                               monkeypatch, interrupt_at):
    run_dir = tmp_path / "run"
    overrides = ("logger.wandb=true", "logger.wandb_offline=true")
    with monkeypatch.context() as patch:
        interrupt_at(1, patch)
        with pytest.raises(TrainingInterrupted):
            train(compose_config(*overrides), run_dir)
    train(compose_config(f"resume={run_dir}", *overrides))
    files = wandb_files(run_dir)
    assert len(files) == 2 and len({f.name for f in files}) == 1, files  # one run id
    steps = [wandb_history(f)["train/lr"] for f in files]
    assert sorted(steps, key=min) == [{1: pytest.approx(steps[0][1])},
                                      {2: pytest.approx(steps[1][2])}]


def test_wandb_online_without_an_account_fails_with_a_config_error(tmp_path,
                                                                   wandb_home):
    with pytest.raises(ConfigError, match="logger.wandb_offline=true"):
        make_loggers(tmp_path, "run", tensorboard=False, wandb=True,
                     wandb_project="p", wandb_offline=False)


def test_the_tensorboard_writer_is_opened_with_the_purge_step(tmp_path):
    """``tensorboard_logger`` overrides TorchRL's ``_create_experiment`` hook to pass
    ``purge_step``, which the writer records as a session start at that step (what
    TensorBoard purges from): this fails if TorchRL stops making its writer through
    that hook."""
    pytest.importorskip("tensorboard")
    from tensorboard.backend.event_processing.event_file_loader import EventFileLoader
    from tensorboard.compat.proto.event_pb2 import SessionLog

    from neural_homeostat.training.loggers import tensorboard_logger

    logger = tensorboard_logger(tmp_path, purge_step=3)
    logger.log_scalar("train/lr", 0.5, step=3)
    logger.experiment.close()
    (events,) = (tmp_path / "tensorboard").glob("events.out.tfevents.*")
    starts = [e.step for e in EventFileLoader(str(events)).Load()
              if e.HasField("session_log") and e.session_log.status == SessionLog.START]
    assert starts == [3]
