"""``train.py`` on the command line: a multirun sweep, and errors as one line."""

from __future__ import annotations

import json
import os
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
import yaml
from _fixtures import run_train_in_process

ROOT = Path(__file__).resolve().parents[1]


def run_train(*args: str, timeout: float = 240) -> subprocess.CompletedProcess:
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
           "HYDRA_FULL_ERROR": "0"}
    return subprocess.run([sys.executable, str(ROOT / "train.py"), *args], cwd=ROOT,
                          env=env, capture_output=True, text=True, timeout=timeout)


def test_a_four_reward_multirun_completes_with_the_basic_launcher(tmp_path):
    sweep = tmp_path / "sweep"
    done = run_train("-m", "experiment=tiny", "reward=shaped,biased,homeo,cartpole",
                     f"hydra.sweep.dir={sweep}")
    assert done.returncode == 0, done.stderr[-2000:]
    runs = sorted(p for p in sweep.iterdir() if p.is_dir() and p.name[0].isdigit())
    assert len(runs) == 4
    rewards = set()
    for run in runs:
        summary = json.loads((run / "summary.json").read_text())
        rewards.add(summary["reward"])
        assert len(pd.read_csv(run / "metrics.csv")) == 2
        assert (run / "checkpoints" / "last.pt").is_file()
        assert (run / "config.yaml").is_file() and (run / ".hydra").is_dir()
    assert rewards == {"shaped", "biased", "homeo", "cartpole"}


def start_train(*args: str) -> subprocess.Popen:
    """``train.py`` in the background, its stdout and stderr into one pipe."""
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
           "HYDRA_FULL_ERROR": "0"}
    return subprocess.Popen([sys.executable, str(ROOT / "train.py"), *args], cwd=ROOT,
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)


def wait_for_a_row(process: subprocess.Popen, pattern: Path, timeout: float = 180):
    """Waits until a ``metrics.csv`` matching ``pattern`` holds an iteration's row."""
    deadline = time.monotonic() + timeout
    while True:
        for path in pattern.parent.glob(pattern.name):
            if (path / "metrics.csv").is_file() and len(
                    (path / "metrics.csv").read_text().splitlines()) > 1:
                return path
        assert process.poll() is None, "train.py ended before its first row"
        assert time.monotonic() < deadline, "train.py wrote no row"
        time.sleep(0.2)


@pytest.mark.parametrize("reader_gone", [False, True],
                         ids=["stdout a pipe", "stdout a pipe whose reader is gone"])
def test_one_ctrl_c_stops_a_whole_sweep_and_says_what_to_resume_in_train_log(
        tmp_path, reader_gone):
    sweep = tmp_path / "sweep"
    process = start_train("-m", "experiment=tiny", "iterations=40", "reward=shaped,homeo",
                          f"hydra.sweep.dir={sweep}")
    try:
        first = wait_for_a_row(process, sweep / "0_*")
        if reader_gone:  # `... | tee log`, whose tee the same Ctrl-C stopped
            process.stdout.close()
        process.send_signal(signal.SIGINT)
        output = "" if reader_gone else process.communicate(timeout=120)[0]
        process.wait(timeout=120)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    assert process.returncode == 130, output[-2000:]
    assert not list(sweep.glob("1_*"))  # the next job never started
    log = (first / "train.log").read_text()
    for text in (log, *([] if reader_gone else [output])):
        assert "interrupted during iteration" in text
        assert "the sweep stopped in job 1 of 2; no further job starts" in text
        assert "python train.py experiment=tiny iterations=40 reward=homeo" in text


def test_a_ctrl_c_message_of_a_single_run_reaches_its_train_log(tmp_path):
    run = tmp_path / "run"
    process = start_train("experiment=tiny", "iterations=40", f"hydra.run.dir={run}")
    try:
        wait_for_a_row(process, run)
        process.send_signal(signal.SIGINT)
        output = process.communicate(timeout=120)[0]
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    assert process.returncode == 130, output[-2000:]
    log = (run / "train.log").read_text()
    assert "interrupted during iteration" in log
    assert f"continue with `python train.py resume={run}`" in log


def test_a_sweeps_plan_and_log_lines_say_which_job_of_how_many_they_belong_to(
        tmp_path):
    done = run_train("-m", "experiment=tiny", "iterations=1", "reward=shaped,homeo",
                     f"hydra.sweep.dir={tmp_path / 'sweep'}")
    assert done.returncode == 0, done.stderr[-2000:]
    lines = [line.split(" - ", 1)[-1] for line in done.stdout.splitlines()]
    assert any(line.startswith("plan: trp/homeo, job 2 of 2: 1 iterations") for line in lines)
    assert any(line.startswith("job 2 of 2: iteration 1/1  frames 256") for line in lines)


def test_the_summary_after_a_run_is_in_train_log_and_its_figures_command_works(
        tmp_path):
    run = tmp_path / "my run"
    done = run_train("experiment=tiny", f"hydra.run.dir={run}")
    assert done.returncode == 0, done.stderr[-2000:]
    log = (run / "train.log").read_text()
    assert "done: trp/shaped seed 0: 2 iterations, 512 frames" in log
    assert f"run directory: {run}" in log
    command = next(line.split(" - ", 1)[1].strip() for line in log.splitlines()
                   if "experiments.figures" in line)
    shown = subprocess.run(["bash", "-c", shlex.quote(sys.executable) + command[6:]],
                           cwd=tmp_path, capture_output=True, text=True, timeout=240)
    assert shown.returncode == 0, shown.stderr[-2000:]
    assert (run / "figures" / "trp_iterations.png").is_file()


def test_a_misspelt_key_fails_at_start_up_naming_it(tmp_path):
    done = run_train_in_process("experiment=tiny", "agent.epoch=3", f"hydra.run.dir={tmp_path}")
    assert done.returncode != 0
    assert "agent.epoch" in done.stderr
    assert not (tmp_path / "metrics.csv").exists()


def test_device_cuda_without_a_gpu_is_one_error_line_naming_the_fix(tmp_path):
    import torch
    if torch.cuda.is_available():
        pytest.skip("this machine has a GPU")
    done = run_train_in_process("experiment=tiny", "device=cuda", f"hydra.run.dir={tmp_path / 'r'}")
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        "error: device=cuda but CUDA is not available here; use device=auto or device=cpu"]
    assert not (tmp_path / "r").exists()


def test_resuming_without_a_checkpoint_prints_one_error_line(tmp_path):
    done = run_train_in_process(f"resume={tmp_path}")
    assert done.returncode == 2
    assert done.stderr.strip().splitlines()[-1].startswith("error: no checkpoint at")
    assert "Traceback" not in done.stderr
    assert list(tmp_path.iterdir()) == []  # checked before Hydra makes any directory


def test_resuming_a_missing_directory_creates_nothing(tmp_path):
    done = run_train_in_process(f"resume={tmp_path / 'gone'}")
    assert done.returncode == 2 and "no checkpoint at" in done.stderr
    assert not (tmp_path / "gone").exists()


BAD_COMMAND_LINES = [
    (("foo=1",), "foo"),
    (("agent.critic_loss=l2",), "agent.critic_loss"),
    (("env.n_blue=abc",), "env.n_blue"),
    (("reward=nope",), "reward/nope"),
    (("experiment=nope",), "experiment/nope"),
    (("env=mars",), "env/mars"),
    (("-m", "reward=shaped,nope"), "reward/nope"),
    (("badarg",), "badarg"),
    (("iterations=0",), "iterations"),
    (("experiment=tiny", "+foo=1"), "foo"),
    (("experiment=tiny", "+agent.bar=2"), "agent.bar"),
    (("experiment=tiny", "+env.baz=3"), "env.baz"),
    (("experiment=tiny", "agent.activation=bogus"), "agent.activation"),
    (("experiment=tiny", "agent.loss_critic_type=l3"), "agent.loss_critic_type"),
    (("experiment=tiny", "agent.gamma=1.5"), "agent.gamma"),
    (("experiment=tiny", "agent.minibatch_size=7"), "agent.minibatch_size"),
    (("experiment=tiny", "env.climate=rainy"), "climate"),
    (("experiment=tiny", "env.physics.integrator=leapfrog"),
     "env.physics.integrator must be one of rk4, euler, implicitfast, implicit"),
    (("experiment=tiny", "seed=abc"), "seed"),
    (("experiment=tiny", "env.nutrient_gain=nan"), "env.nutrient_gain must be >= 0"),
    (("experiment=tiny", "env.nutrient_decay=inf"), "env.nutrient_decay must be >= 0"),
    (("experiment=tiny", "env.reset_qpos_noise=nan"), "env.reset_qpos_noise must be"),
    (("experiment=tiny", "env.nutrient_init=5"), "env.nutrient_init (5.0) must be below"),
    (("experiment=tiny", "agent.lr=inf"), "agent.lr must be finite"),
    (("experiment=tiny", "seed=-1"), "seed must lie in [0, 2**32), got -1"),
    (("experiment=tiny", f"seed={2**70}"), f"seed must lie in [0, 2**32), got {2**70}"),
    (("experiment=tiny", "env.backend=warp", "collector.backend=torchrl"),
     "collector.backend=fast"),
]



@pytest.fixture
def finished_tiny_run(tiny_run):
    """A copy of the session's finished tiny run (``tests/conftest.py``)."""
    return tiny_run


@pytest.mark.parametrize("form", ["run", "checkpoints", "checkpoints/last.pt"])
def test_resume_accepts_the_run_its_checkpoints_folder_or_its_checkpoint(
        finished_tiny_run, form):
    target = finished_tiny_run if form == "run" else finished_tiny_run / form
    done = run_train_in_process(f"resume={target}")
    assert done.returncode == 0, done.stderr[-2000:]
    assert "has completed all 2 iterations" in done.stderr + done.stdout
    assert not (finished_tiny_run / "checkpoints" / "resumed").exists()
    assert not (finished_tiny_run / "checkpoints" / "last.pt" / "resumed").exists()


def test_resume_of_another_checkpoint_file_says_which_one_it_continues_from(
        finished_tiny_run):
    done = run_train_in_process(
        f"resume={finished_tiny_run / 'checkpoints' / 'iter_00002.pt'}")
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        "error: resume=" + str(finished_tiny_run / "checkpoints" / "iter_00002.pt")
        + ": a run continues from its checkpoints/last.pt; give the run directory"]


@pytest.mark.parametrize("args,named", BAD_COMMAND_LINES,
                         ids=[" ".join(a) for a, _ in BAD_COMMAND_LINES])
def test_a_bad_command_line_is_one_error_line_and_exit_2_writing_nothing(tmp_path, args,
                                                                         named):
    if "env.backend=warp" in args:
        pytest.importorskip("mujoco_warp", reason="the warp backend's checks need it")
    run_dir = tmp_path / "run"
    done = run_train_in_process(*args, f"hydra.run.dir={run_dir}",
                                f"hydra.sweep.dir={tmp_path / 'sweep'}")
    assert done.returncode == 2, done.stderr[-2000:]
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), done.stderr
    assert named in lines[0]
    assert not run_dir.exists() and not (tmp_path / "sweep").exists()


# the same, as the shell sees it: a real process, its stderr and its exit status
SHELL_BAD_COMMAND_LINES = [BAD_COMMAND_LINES[i] for i in (0, 6, 14)]


@pytest.mark.parametrize("args,named", SHELL_BAD_COMMAND_LINES,
                         ids=[" ".join(a) for a, _ in SHELL_BAD_COMMAND_LINES])
def test_a_bad_command_line_given_to_python_train_py_exits_2_with_one_stderr_line(
        tmp_path, args, named):
    run_dir = tmp_path / "run"
    done = run_train(*args, f"hydra.run.dir={run_dir}",
                     f"hydra.sweep.dir={tmp_path / 'sweep'}", timeout=120)
    assert done.returncode == 2, done.stderr[-2000:]
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), done.stderr
    assert named in lines[0]
    assert not run_dir.exists() and not (tmp_path / "sweep").exists()


def test_a_tiny_run_trains_the_three_resource_task(tmp_path):
    done = run_train_in_process("env=trp3", "experiment=tiny", f"hydra.run.dir={tmp_path}")
    assert done.returncode == 0, done.stderr[-2000:]
    metrics = pd.read_csv(tmp_path / "metrics.csv")
    assert len(metrics) == 2
    assert {f"eval/eaten_{k}_mean" for k in ("blue", "red", "green")} <= set(metrics)
    assert json.loads((tmp_path / "summary.json").read_text())["task"] == "trp3"


def test_cfg_job_prints_every_value_from_the_dataclasses():
    done = run_train_in_process("--cfg", "job", "env=thermal", "reward=homeo",
                     "env.nutrient_decay=0.0003")
    assert done.returncode == 0, done.stderr[-2000:]
    cfg = yaml.safe_load(done.stdout)
    assert cfg["env"]["nutrient_decay"] == 0.0003
    assert (cfg["env"]["eat_radius"], cfg["env"]["sun_sunny"]) == (1.0, 600.0)
    assert (cfg["reward"]["name"], cfg["reward"]["beta1"]) == ("homeo", 0.1)
    assert (cfg["reward"]["beta2"], cfg["agent"]["lr"]) == (0.005, 3e-4)
    assert cfg["collector"]["backend"] == "fast" and cfg["iterations"] == 500
