"""The cluster path for real: a sweep submitted to Slurm through submitit.

Runs only where a Slurm cluster answers ``sinfo`` (``scripts/slurm_local.sh`` starts a
one-node one on this machine; ``.ci/run`` does); skips with the reason otherwise.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess

import pandas as pd
import pytest

from test_train_cli import ROOT, run_train

# A job of the local cluster: no GPU, one core, a little memory (slurm.yaml asks for a
# GPU node with 12 cores and 32 GB).
LOCAL_JOB = ("hydra.launcher.gpus_per_node=0", "hydra.launcher.cpus_per_task=1",
             "hydra.launcher.mem_gb=2", "hydra.launcher.timeout_min=10")


def cluster_missing() -> str | None:
    """Why no Slurm cluster can take jobs here, or None when one answers ``sinfo``."""
    if shutil.which("sinfo") is None or shutil.which("sbatch") is None:
        return "no Slurm client on PATH (bash scripts/slurm_local.sh starts a cluster)"
    try:
        done = subprocess.run(["sinfo", "-h", "-o", "%T"], capture_output=True,
                              text=True, timeout=15)
    except subprocess.TimeoutExpired:
        return "sinfo did not answer within 15 s"
    states = done.stdout.split()
    if done.returncode != 0 or not {"idle", "mixed"} & set(states):
        why = done.stderr.strip().splitlines()[-1:] or states
        return f"no Slurm node can take a job (sinfo: {' '.join(why) or 'no nodes'})"
    return None


MISSING = cluster_missing()
pytestmark = [pytest.mark.slurm, pytest.mark.skipif(MISSING is not None,
                                                     reason=str(MISSING))]


def test_a_two_run_sweep_runs_as_slurm_jobs_and_writes_its_runs(tmp_path):
    sweep = tmp_path / "sweep"
    done = run_train(
        "-m", "hydra/launcher=slurm", "experiment=tiny", "reward=shaped,homeo",
        f"hydra.sweep.dir={sweep}", *LOCAL_JOB, timeout=540)
    assert done.returncode == 0, done.stderr[-3000:]
    # One Slurm job array, a task per run: <array job id>_<task index>.
    jobs = sorted(p for p in (sweep / ".submitit").iterdir()
                  if re.fullmatch(r"\d+_\d+", p.name))
    assert [j.name.split("_")[1] for j in jobs] == ["0", "1"], jobs
    for job in jobs:
        logs = "".join(p.read_text() for p in job.glob("*_log.*"))
        assert "iteration 2/2" in logs, logs[-2000:]
    runs = sorted(p for p in sweep.iterdir() if p.is_dir() and p.name[0].isdigit())
    assert len(runs) == 2
    rewards = set()
    for run in runs:
        summary = json.loads((run / "summary.json").read_text())
        rewards.add(summary["reward"])
        assert summary["iteration"] == 2 and summary["frames"] == 512
        metrics = pd.read_csv(run / "metrics.csv")
        assert list(metrics["iteration"]) == [1, 2]
        assert metrics["loss/total"].notna().all()
        assert (run / "checkpoints" / "last.pt").is_file()
    assert rewards == {"shaped", "homeo"}


def interrupted_run(run_dir, monkeypatch, interrupt_at) -> None:
    """A tiny run stopped in its second iteration (as a preempted job would be), with
    the checkpoint of its first."""
    from hydra import compose, initialize_config_dir

    from neural_homeostat.training import TrainingInterrupted, register_configs, train

    register_configs()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = compose("config", overrides=["experiment=tiny"])
    with monkeypatch.context() as patch:
        interrupt_at(1, patch)
        with pytest.raises(TrainingInterrupted):
            train(cfg, run_dir)


def test_a_stopped_run_continues_as_a_slurm_job_with_resume(tmp_path, monkeypatch,
                                                            interrupt_at):
    run = tmp_path / "run"
    interrupted_run(run, monkeypatch, interrupt_at)
    assert list(pd.read_csv(run / "metrics.csv")["iteration"]) == [1]
    done = run_train("-m", "hydra/launcher=slurm", f"resume={run}",
                     f"hydra.sweep.dir={tmp_path / 'sweep'}", *LOCAL_JOB, timeout=540)
    assert done.returncode == 0, done.stderr[-3000:]
    assert list((tmp_path / "sweep" / ".submitit").glob("*/*_log.out"))  # a Slurm job
    summary = json.loads((run / "summary.json").read_text())
    assert summary["iteration"] == 2 and summary["frames"] == 512
    assert list(pd.read_csv(run / "metrics.csv")["iteration"]) == [1, 2]
