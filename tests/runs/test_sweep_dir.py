"""Hydra's default sweep directory is unique per launch (``claim_sweep_dir``)."""

from __future__ import annotations

import pickle
from pathlib import Path

import pytest
import yaml
from omegaconf import OmegaConf

from neural_homeostat.runs import directory as run_dir
from neural_homeostat.training.config import register_configs

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def fresh_claims(monkeypatch):
    """Each use of ``run_dir._CLAIMED`` as if in a process of its own."""
    monkeypatch.setattr(run_dir, "_CLAIMED", {})
    return lambda: monkeypatch.setattr(run_dir, "_CLAIMED", {})


def test_two_launches_in_the_same_second_get_two_directories(tmp_path, fresh_claims):
    stamp = str(tmp_path / "multirun" / "2026-01-01" / "12-00-00")
    first = run_dir.claim_sweep_dir(stamp)
    fresh_claims()  # a second launch, another process, the same second
    second = run_dir.claim_sweep_dir(stamp)
    fresh_claims()
    third = run_dir.claim_sweep_dir(stamp)
    assert (first, second, third) == (stamp, stamp + "_1", stamp + "_2")
    assert all(Path(p).is_dir() for p in (first, second, third))


def test_one_launch_gets_one_answer(tmp_path, fresh_claims):
    stamp = str(tmp_path / "12-00-00")
    assert run_dir.claim_sweep_dir(stamp) == run_dir.claim_sweep_dir(stamp) == stamp
    assert sorted(p.name for p in tmp_path.iterdir()) == ["12-00-00"]


def test_a_job_in_another_process_sees_the_launchers_directory(tmp_path, fresh_claims):
    """What Hydra does for joblib's and Slurm's workers: the launcher resolves the name,
    copies its resolver cache into the job's config and pickles it."""
    register_configs()
    stamp = str(tmp_path / "12-00-00")
    node = {"dir": f"${{nh_sweep_dir:{stamp}}}"}
    master = OmegaConf.create(node)
    assert master.dir == stamp
    job = OmegaConf.create(node)
    OmegaConf.copy_cache(from_config=master, to_config=job)
    fresh_claims()  # the worker process: nothing claimed there
    assert pickle.loads(pickle.dumps(job)).dir == stamp
    assert sorted(p.name for p in tmp_path.iterdir()) == ["12-00-00"]


def test_the_default_sweep_directory_is_claimed():
    hydra = yaml.safe_load((ROOT / "conf" / "config.yaml").read_text())["hydra"]
    assert hydra["sweep"]["dir"].startswith("${nh_sweep_dir:multirun/${now:")


def test_a_sweep_directory_the_file_system_refuses_is_one_sentence(tmp_path,
                                                                   fresh_claims):
    (tmp_path / "file").write_text("")
    with pytest.raises(run_dir.RunDirError, match="a file of that name is in the way"):
        run_dir.claim_sweep_dir(str(tmp_path / "file" / "12-00-00"))
    with pytest.raises(run_dir.RunDirError, match="a part of the path is a file"):
        run_dir.claim_sweep_dir(str(tmp_path / "file" / "2026" / "12-00-00"))


def test_a_sweep_refusing_its_config_leaves_no_default_folder(tmp_path):
    """``-m`` with a bad value: one error line, and neither ``multirun/`` nor a dated
    folder with only ``multirun.yaml`` in it is left in the working directory."""
    import os
    import subprocess
    import sys

    done = subprocess.run(
        [sys.executable, str(ROOT / "train.py"), "-m", "experiment=tiny",
         "env.nutrient_gain=nan"], cwd=tmp_path, capture_output=True, text=True,
        env={**os.environ, "HYDRA_FULL_ERROR": "0"}, timeout=120)
    assert done.returncode == 2, done.stderr[-2000:]
    assert done.stderr.strip().splitlines() == [
        "error: env.nutrient_gain must be >= 0 and finite, got nan"]
    assert list(tmp_path.iterdir()) == []
