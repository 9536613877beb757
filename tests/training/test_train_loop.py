"""Tiny real training runs (experiment=tiny): files, schedule, death counts, resume."""

from __future__ import annotations

import json
import math
import os
import signal
import time

import pandas as pd
import pytest
import torch

from neural_homeostat.homeostasis.rewards import PAPER_REWARDS
from neural_homeostat.training import (CheckpointError, ConfigError, TrainingInterrupted,
                                       train)
from neural_homeostat.runs import checkpoint as ckpt
from neural_homeostat.training import loop
from neural_homeostat.training.metrics import columns

TIMING = ("train/fps", "train/time_collect_s", "train/time_update_s")


def learned(run_dir) -> pd.DataFrame:
    """metrics.csv without the wall-clock columns."""
    return pd.read_csv(run_dir / "metrics.csv").drop(columns=list(TIMING))


def parameters(run_dir) -> dict[str, torch.Tensor]:
    state = ckpt.load(run_dir / "checkpoints" / ckpt.LAST)
    return {f"{net}.{k}": v for net in ("actor", "critic") for k, v in state[net].items()}


@pytest.mark.parametrize("reward", sorted(PAPER_REWARDS))
def test_a_two_iteration_run_writes_metrics_checkpoints_and_a_summary(
        compose_config, tmp_path, reward):
    cfg = compose_config(f"reward={reward}")
    summary = train(cfg, tmp_path)
    metrics = pd.read_csv(tmp_path / "metrics.csv")
    assert tuple(metrics.columns) == columns(("blue", "red"))
    assert list(metrics["iteration"]) == [1, 2]
    assert list(metrics["frames"]) == [256, 512]
    assert metrics["loss/total"].notna().all()
    assert metrics["eval/length_mean"].notna().all()
    state = ckpt.load(tmp_path / "checkpoints" / "last.pt")
    assert state["iteration"] == 2 and state["frames"] == 512
    assert (tmp_path / "checkpoints" / "iter_00002.pt").is_file()
    assert json.loads((tmp_path / "summary.json").read_text()) == summary
    assert summary["reward"] == reward and len(summary["episodes"]) == 2
    assert (tmp_path / "config.yaml").is_file()
    assert (tmp_path / "torchrl" / "scalars" / "train" / "lr.csv").is_file()


@pytest.mark.parametrize("overrides, kinds", [
    (("env=thermal",), ("green",)),
    (("env.backend=composer", "collector.backend=torchrl", "env.nutrient_decay=0.03"),
     ("blue", "red")),
])
def test_the_thermal_task_and_the_composer_backend_train_too(compose_config, tmp_path,
                                                             overrides, kinds):
    summary = train(compose_config(*overrides), tmp_path)
    assert tuple(pd.read_csv(tmp_path / "metrics.csv").columns) == columns(kinds)
    assert set(summary["episodes"][0]["eaten"]) == set(kinds)


def test_the_learning_rate_reaches_lr_final_at_the_last_iteration(compose_config,
                                                                   tmp_path):
    train(compose_config("iterations=3", "eval.interval=10"), tmp_path)
    lr = pd.read_csv(tmp_path / "metrics.csv")["train/lr"]
    assert lr.iloc[0] == 3e-4 and lr.iloc[-1] == 1e-5


def test_evaluations_happen_every_interval_and_after_the_last_iteration(compose_config,
                                                                        tmp_path):
    train(compose_config("iterations=3", "eval.interval=2"), tmp_path)
    evaluated = pd.read_csv(tmp_path / "metrics.csv")["eval/length_mean"].notna()
    assert list(evaluated) == [False, True, True]


def test_deaths_are_counted_and_accumulate(compose_config, tmp_path):
    # Nutrients fall by 0.03 a step, so every episode dies within 40 steps.
    train(compose_config("env.nutrient_decay=0.03", "reward=cartpole"), tmp_path)
    m = pd.read_csv(tmp_path / "metrics.csv")
    assert (m["train/deaths"] > 0).all()
    assert list(m["train/deaths_cumulative"]) == list(m["train/deaths"].cumsum())
    assert m["train/episode_length_mean"].between(25, 45).all()
    assert (m["train/physics_errors_cumulative"] == 0).all()
    assert (m["eval/deaths"] == 2).all()


def test_the_same_config_and_seed_give_the_same_metrics(compose_config, tmp_path):
    cfg = compose_config("env.nutrient_decay=0.03")
    train(cfg, tmp_path / "a")
    train(cfg, tmp_path / "b")
    pd.testing.assert_frame_equal(learned(tmp_path / "a"), learned(tmp_path / "b"))


def test_another_seed_gives_other_metrics(compose_config, tmp_path):
    train(compose_config("seed=0"), tmp_path / "a")
    train(compose_config("seed=1"), tmp_path / "b")
    assert not learned(tmp_path / "a").equals(learned(tmp_path / "b"))


def test_ctrl_c_checkpoints_the_last_completed_iteration(compose_config, tmp_path,
                                                         interrupt_at):
    interrupt_at(1)
    with pytest.raises(TrainingInterrupted, match="resume="):
        train(compose_config("iterations=3"), tmp_path)
    assert ckpt.load(tmp_path / "checkpoints" / "last.pt")["iteration"] == 1
    assert list(pd.read_csv(tmp_path / "metrics.csv")["iteration"]) == [1]


def test_a_ctrl_c_that_a_library_turns_into_another_error_still_stops_cleanly(
        compose_config, tmp_path, monkeypatch):
    real = loop.ppo_update

    def update(*args, **kwargs):
        try:
            os.kill(os.getpid(), signal.SIGINT)  # a real Ctrl-C, in the update
            time.sleep(1.0)
        except KeyboardInterrupt:
            # What TorchRL's loss does with it inside one of its context managers.
            raise RuntimeError("Converting a tensordict to boolean value is not "
                               "permitted")
        return real(*args, **kwargs)
    monkeypatch.setattr(loop, "ppo_update", update)
    with pytest.raises(TrainingInterrupted, match="checkpoint of iteration 0"):
        train(compose_config(), tmp_path)
    assert ckpt.load(tmp_path / "checkpoints" / "last.pt")["iteration"] == 0


def test_a_ctrl_c_while_a_row_is_saved_waits_for_its_checkpoint(compose_config, tmp_path,
                                                                 monkeypatch):
    real = loop.save

    def save(run_dir, progress, *args, **kwargs):
        if progress.iteration == 1:  # after iteration 1's row, before its checkpoint
            os.kill(os.getpid(), signal.SIGINT)
        return real(run_dir, progress, *args, **kwargs)
    monkeypatch.setattr(loop, "save", save)
    with pytest.raises(TrainingInterrupted, match="the checkpoint of iteration 1 "):
        train(compose_config("iterations=3"), tmp_path)
    assert ckpt.load(tmp_path / "checkpoints" / "last.pt")["iteration"] == 1
    assert list(pd.read_csv(tmp_path / "metrics.csv")["iteration"]) == [1]


def test_a_ctrl_c_in_an_evaluation_names_the_checkpoint_on_disk(compose_config,
                                                                tmp_path, monkeypatch):
    def test_runs(done, *args, **kwargs):
        raise KeyboardInterrupt  # iteration 2's update is done, its checkpoint is not
    monkeypatch.setattr(loop, "test_runs", test_runs)
    with pytest.raises(TrainingInterrupted,
                       match="during iteration 2; the checkpoint of iteration 1 "):
        train(compose_config("iterations=3", "eval.interval=2"), tmp_path)
    assert ckpt.load(tmp_path / "checkpoints" / "last.pt")["iteration"] == 1


def test_held_ctrl_c_raises_when_the_outermost_block_ends():
    from neural_homeostat.training.runtime import watch_ctrl_c
    with watch_ctrl_c() as ctrl_c:
        done = []
        with pytest.raises(KeyboardInterrupt):
            with ctrl_c.held():
                with ctrl_c.held():
                    os.kill(os.getpid(), signal.SIGINT)
                    time.sleep(0.05)
                    done.append("inner")
                done.append("outer")
        assert done == ["inner", "outer"] and ctrl_c.is_set()
        with pytest.raises(KeyboardInterrupt):  # outside a held block: at once
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(1.0)
        with pytest.raises(ValueError):  # an error inside the block is its own
            with ctrl_c.held():
                raise ValueError("boom")


def test_another_error_is_not_taken_for_a_ctrl_c(compose_config, tmp_path, monkeypatch):
    def update(*args, **kwargs):
        raise RuntimeError("boom")
    monkeypatch.setattr(loop, "ppo_update", update)
    with pytest.raises(RuntimeError, match="boom"):
        train(compose_config(), tmp_path)


@pytest.mark.parametrize("reset_each_iteration", ["true", "false"])
def test_a_resumed_run_repeats_an_uninterrupted_one_exactly(straight_and_resumed,
                                                            reset_each_iteration):
    # Fast hunger: episodes end (and restart) inside iterations and across the resume.
    straight, resumed = straight_and_resumed(
        "iterations=3", f"collector.reset_each_iteration={reset_each_iteration}",
        "env.nutrient_decay=0.03")
    a, b = parameters(straight), parameters(resumed)
    assert all(torch.equal(a[k], b[k]) for k in a)
    pd.testing.assert_frame_equal(learned(straight), learned(resumed))


def test_resuming_continues_the_iteration_count(compose_config, tmp_path, monkeypatch,
                                                interrupt_at):
    interrupt_at(1)
    with pytest.raises(TrainingInterrupted):
        train(compose_config("iterations=3"), tmp_path)
    monkeypatch.undo()
    summary = train(compose_config(f"resume={tmp_path}"))
    m = pd.read_csv(tmp_path / "metrics.csv")
    assert list(m["iteration"]) == [1, 2, 3] and list(m["frames"]) == [256, 512, 768]
    assert summary["iteration"] == 3
    assert ckpt.load(tmp_path / "checkpoints" / "last.pt")["iteration"] == 3


def test_a_resumed_run_uses_its_own_config(compose_config, tmp_path, monkeypatch,
                                           interrupt_at):
    interrupt_at(1)
    with pytest.raises(TrainingInterrupted):
        train(compose_config("iterations=3", "seed=5"), tmp_path)
    monkeypatch.undo()
    summary = train(compose_config(f"resume={tmp_path}", "seed=9", "iterations=2"))
    assert summary["seed"] == 5 and summary["iteration"] == 3


def rewrite_interrupted_checkpoint(compose_config, run_dir, monkeypatch, interrupt_at,
                                   edit) -> None:
    """Interrupts a 2-iteration run after one iteration, then applies ``edit`` to its
    checkpoint (the whole payload) and saves it back, with the ``config.yaml`` such a
    run would have written beside it."""
    from omegaconf import OmegaConf

    interrupt_at(1)
    with pytest.raises(TrainingInterrupted):
        train(compose_config("iterations=2"), run_dir)
    monkeypatch.undo()
    path = run_dir / "checkpoints" / "last.pt"
    state = ckpt.load(path)
    edit(state)
    ckpt.save(path, {k: v for k, v in state.items() if k != "format"})
    (run_dir / "config.yaml").write_text(OmegaConf.to_yaml(OmegaConf.create(state["config"])))


def test_a_checkpoint_from_before_a_new_key_resumes_with_its_default(
        compose_config, tmp_path, monkeypatch, interrupt_at):
    # As if written before `threads` existed.
    rewrite_interrupted_checkpoint(compose_config, tmp_path, monkeypatch, interrupt_at,
                                   lambda state: state["config"].pop("threads"))
    assert train(compose_config(f"resume={tmp_path}"))["iteration"] == 2


def test_a_checkpoint_whose_config_no_longer_fits_is_a_clear_error(
        compose_config, tmp_path, monkeypatch, interrupt_at):
    # A key this version does not know.
    rewrite_interrupted_checkpoint(
        compose_config, tmp_path, monkeypatch, interrupt_at,
        lambda state: state["config"]["agent"].__setitem__("gae_mode", "old"))
    with pytest.raises(CheckpointError, match="does not fit this version"):
        train(compose_config(f"resume={tmp_path}"))


def test_resuming_a_run_without_a_checkpoint_is_a_clear_error(compose_config, tmp_path):
    with pytest.raises(CheckpointError, match="no checkpoint at"):
        train(compose_config(f"resume={tmp_path}"))


def test_resuming_from_a_corrupt_checkpoint_is_a_clear_error(compose_config, tmp_path):
    (tmp_path / "checkpoints").mkdir()
    (tmp_path / "checkpoints" / "last.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="corrupt"):
        train(compose_config(f"resume={tmp_path}"))


@pytest.mark.skipif(torch.cuda.is_available(), reason="CUDA is available here")
def test_device_cuda_without_cuda_is_a_clear_error(compose_config, tmp_path):
    with pytest.raises(ConfigError, match="CUDA is not available"):
        train(compose_config("device=cuda"), tmp_path)


def test_tensorboard_without_its_package_is_a_clear_error(compose_config, tmp_path,
                                                          monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_tensorboard(name, *args, **kwargs):  # as if it were not installed
        if name == "tensorboard" or name.startswith("tensorboard."):
            raise ImportError(name)
        return real_import(name, *args, **kwargs)
    monkeypatch.setattr(builtins, "__import__", no_tensorboard)
    with pytest.raises(ConfigError, match="pip install tensorboard"):
        train(compose_config("logger.tensorboard=true"), tmp_path)


def test_workers_collect_with_a_multi_process_collector(compose_config, tmp_path):
    summary = train(compose_config("collector.workers=2", "collector.backend=torchrl",
                                   "iterations=1"), tmp_path)
    m = pd.read_csv(tmp_path / "metrics.csv")
    assert list(m["frames"]) == [256] and not math.isnan(m["loss/total"].iloc[0])
    assert summary["iteration"] == 1


def _drop_env_state(state):  # as in a checkpoint from before env states were saved
    assert state["collector"]["env"]["physics"].shape[0] == 2  # the tiny run's 2 envs
    del state["collector"]


def _cut_env_state(state):  # one slot's physics where the run has two
    env = state["collector"]["env"]
    env["physics"] = env["physics"][:1]


@pytest.mark.parametrize("edit, error", [(_drop_env_state, None),
                                         (_cut_env_state, "environment state")])
def test_a_checkpoint_without_a_usable_env_state(compose_config, tmp_path, monkeypatch,
                                                 interrupt_at, edit, error):
    rewrite_interrupted_checkpoint(compose_config, tmp_path, monkeypatch, interrupt_at,
                                   edit)
    if error is None:
        assert train(compose_config(f"resume={tmp_path}"))["iteration"] == 2
    else:
        with pytest.raises(ckpt.CheckpointError, match=error):
            train(compose_config(f"resume={tmp_path}"))


def test_torchrls_collector_over_the_batched_env_checkpoints_and_resumes(
        compose_config, tmp_path, monkeypatch, interrupt_at):
    interrupt_at(1)
    with pytest.raises(TrainingInterrupted):
        train(compose_config("iterations=2", "collector.backend=torchrl"), tmp_path)
    monkeypatch.undo()
    assert "collector" not in ckpt.load(tmp_path / "checkpoints" / "last.pt")
    assert train(compose_config(f"resume={tmp_path}"))["iteration"] == 2
