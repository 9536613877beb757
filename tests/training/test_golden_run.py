"""A fixed-seed training run repeats the stored one: exactly on a machine of the same
kind, within a measured tolerance on any other.

``tests/training/golden/tiny_trp_shaped_seed0_metrics.<KIND>.csv`` is the ``metrics.csv`` of

    python train.py experiment=tiny seed=0 progress=false hydra.run.dir=<dir>

recorded on a machine of that kind: the CPU's vendor and the capability its torch
reports (``torch.backends.cpu.get_cpu_capability()``),
:func:`neural_homeostat.training.runtime.machine_kind`:

- ``intel-AVX512``: an Intel Xeon (AVX-512), at commit 76b9fca;
- ``amd-AVX2``: an AMD EPYC (Zen 2, AVX2), at commit 5f017e3, whose code gives the
  intel-AVX512 file exactly on the Intel machines;
- ``amd-AVX512``: an AMD EPYC (Zen 4, family 25 model 17, AVX-512), 2026-12-19, at the
  commit that added it (its ``update/`` columns too); the code of cac8537 gives its
  other columns exactly. Its torch picks the AVX512 kernels as the Intel machines'
  does, yet its floats differ from the intel-AVX512 file from the 5th digit
  (``train/reward_mean`` of iteration 1 by 2.5e-5 relative): the capability alone does
  not name the kind.

Torch picks its vectorised kernels by that capability, and they round differently:
on one AMD machine the same run under ``ATEN_CPU_CAPABILITY=default`` differs from its
own AVX2 run by as much as AVX2 does from AVX-512 (measured 2026-12-17). So the exact
comparison is made against the file of the machine's own kind: every column but
the wall-clock ones, as the floats' repr. A change of physics, meals, body, respawn,
reward, done flags, seeding, GAE or the PPO update shows there. A kind with no
file skips that test and says how to record one.

The cross-machine test compares against every stored file, with a tolerance: the
columns that came out the same on both machines must be equal, and a few more of the
first iteration (the collection with the initial policy and the first update) must lie
within ``10 x`` the relative difference measured between the AVX2 and AVX512 files,
rounded up. The later columns are left out: they are computed from the first update's
parameters and drift apart further (``loss/explained_variance`` of iteration 2 differs
by 40 % between the two files). The tolerance is for x86 machines with AVX2 or
better: torch's scalar kernels (``ATEN_CPU_CAPABILITY=default``) fall outside it
(``loss/grad_norm`` then differs by 5e-3). Measured against the AVX2 file, that tolerance catches
a change of 0.1 % of the shaped reward's ``beta1`` (``train/reward_mean`` then differs by
5.9e-4, the tolerance is 2e-4), a different seed, and every change of a count; it does
not catch every change of 0.1 % of a parameter (``env.nutrient_decay`` + 0.07 % moves
``train/reward_mean`` by 8e-5). That finer net is the exact test's.

Columns added after a file was recorded (:data:`ADDED_SINCE`) are not in it: the run
must log every column of the file, and may log those besides.

Regenerate a file only for a change of behaviour that is meant.
"""

from __future__ import annotations

import csv
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from neural_homeostat.training.runtime import machine_kind

ROOT = Path(__file__).resolve().parents[2]
GOLDEN_DIR = Path(__file__).resolve().parent / "golden"
GOLDEN_STEM = "tiny_trp_shaped_seed0_metrics"
TIMING = ("train/fps", "train/time_collect_s", "train/time_update_s")
COMMAND = ("experiment=tiny", "seed=0", "progress=false")

CROSS_MACHINE_RTOL = {
    "train/reward_mean": 2e-4,        # measured AVX2 vs AVX512: 1.8e-5
    "loss/policy_entropy": 5e-6,      # 3.8e-7
    "loss/entropy": 5e-6,             # 4.2e-7
    "loss/grad_norm": 1e-3,           # 7.0e-5
    "loss/critic": 1e-2,              # 7.7e-4
    "loss/total": 1e-2,               # 6.8e-4
    "eval/return_mean": 2e-2,         # 1.2e-3
}
"""Relative tolerance of iteration 1's float columns across machines, with the
difference measured between the two stored files (2026-12-17)."""

EXACT_ACROSS_MACHINES = (
    "iteration", "frames", "train/episodes", "train/deaths", "train/deaths_cumulative",
    "train/physics_errors", "train/physics_errors_cumulative", "train/intero_norm_mean",
    "train/lr", "eval/length_mean", "eval/length_median", "eval/length_min",
    "eval/length_max", "eval/intero_norm_mean", "eval/eaten_blue_mean",
    "eval/eaten_red_mean", "eval/deaths", "eval/physics_errors", "eval/capped",
)
"""Columns that came out the same on both machines, in both iterations."""


ADDED_SINCE = ("update/kl", "update/clip_fraction", "update/explained_variance",
               "update/concentration", "update/action_std", "update/steps",
               "update/epochs", "update/lr_end", "update/lr_peak")
"""Columns logged since the stored files were recorded (the update's health, issue 29):
measured after the update, so they change none of the stored columns."""


def golden_file(kind: str) -> Path:
    return GOLDEN_DIR / f"{GOLDEN_STEM}.{kind}.csv"


def stored_kinds() -> list[str]:
    return sorted(p.suffixes[-2].lstrip(".") for p in GOLDEN_DIR.glob(f"{GOLDEN_STEM}.*.csv"))


def comparable(columns: list[str], golden_columns: list[str]) -> bool:
    """The run logs every column of the file, in its order, and besides those only
    columns added since files were first recorded (:data:`ADDED_SINCE`)."""
    extra = [c for c in columns if c not in golden_columns]
    return (set(extra) <= set(ADDED_SINCE)
            and [c for c in columns if c in golden_columns] == golden_columns)


def run_train(*args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
           "HYDRA_FULL_ERROR": "0"}
    return subprocess.run([sys.executable, str(ROOT / "train.py"), *args], cwd=ROOT,
                          env=env, capture_output=True, text=True, timeout=300)


def read_rows(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        rows = [{k: v for k, v in row.items() if k not in TIMING} for row in reader]
        return list(reader.fieldnames or ()), rows


def cross_machine_differences(got: list[dict[str, str]],
                              want: list[dict[str, str]]) -> dict[str, tuple]:
    """The columns where ``got`` and ``want`` differ by more than a machine may:
    ``{"<iteration>:<column>": (got, want)}``, empty when they agree."""
    differ: dict[str, tuple] = {}
    for g, w in zip(got, want):
        for key in EXACT_ACROSS_MACHINES:
            if g[key] != w[key]:
                differ[f"{w['iteration']}:{key}"] = (g[key], w[key])
    g, w = got[0], want[0]
    for key, rtol in CROSS_MACHINE_RTOL.items():
        if not math.isclose(float(g[key]), float(w[key]), rel_tol=rtol, abs_tol=0.0):
            differ[f"1:{key}"] = (g[key], w[key])
    return differ


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory) -> tuple[list[str], list[dict[str, str]]]:
    out = tmp_path_factory.mktemp("golden")
    done = run_train(*COMMAND, f"hydra.run.dir={out}")
    assert done.returncode == 0, done.stderr[-2000:]
    return read_rows(out / "metrics.csv")


def test_a_golden_is_stored_for_every_kind_of_machine_this_project_has_run_on():
    assert {"intel-AVX512", "amd-AVX2", "amd-AVX512"} <= set(stored_kinds())


def test_the_machine_kind_names_the_vendor_and_the_capability():
    vendor, capability = machine_kind().split("-", 1)
    assert vendor in ("intel", "amd", "other")
    assert capability == torch.backends.cpu.get_cpu_capability()


def test_the_tiny_seed0_run_repeats_this_kind_of_machines_golden_metrics_exactly(tiny_run):
    kind = machine_kind()
    path = golden_file(kind)
    if not path.exists():
        pytest.skip(f"no golden recorded for this kind of machine ({kind}); record one "
                    f"with `python train.py {' '.join(COMMAND)} hydra.run.dir=<dir>` "
                    f"and copy <dir>/metrics.csv to {path.relative_to(ROOT)}")
    golden_columns, golden = read_rows(path)
    columns, rows = tiny_run
    assert comparable(columns, golden_columns)
    assert len(rows) == len(golden) == 2
    for got, want in zip(rows, golden):
        differ = {k: (got[k], want[k]) for k in want if got[k] != want[k]}
        assert not differ, f"iteration {want['iteration']}: {differ}"


@pytest.mark.parametrize("kind", stored_kinds())
def test_the_tiny_seed0_run_agrees_with_every_stored_golden_within_the_measured_tolerance(
        tiny_run, kind):
    golden_columns, golden = read_rows(golden_file(kind))
    columns, rows = tiny_run
    assert comparable(columns, golden_columns)
    assert len(rows) == len(golden) == 2
    assert not cross_machine_differences(rows, golden)


def test_the_cross_machine_tolerance_catches_a_change_of_a_tenth_of_a_percent_in_beta1(
        tmp_path):
    done = run_train(*COMMAND, "reward.beta1=100.1", f"hydra.run.dir={tmp_path}")
    assert done.returncode == 0, done.stderr[-2000:]
    _, rows = read_rows(tmp_path / "metrics.csv")
    for kind in stored_kinds():
        _, golden = read_rows(golden_file(kind))
        assert "1:train/reward_mean" in cross_machine_differences(rows, golden)
