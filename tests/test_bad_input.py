"""Every command meets bad input with one ``error: ...`` line and exit status 2, before
it writes anything (train.py's own cases are in ``test_train_cli.py``)."""

from __future__ import annotations

import importlib
import os

import pytest

from neural_homeostat.cli import run_main

MISSING_RUN = "/nonexistent/run"
UNWRITABLE = "/proc/nh_out"  # nothing can be created under /proc, not even by root

# (command module, arguments, text the one error line must contain)
CASES = [
    ("rollout", ["task=mars"], "mars"),
    ("rollout", ["steps=-3"], "steps"),
    ("rollout", ["steps=abc"], "steps"),
    ("rollout", ["policy=telepathy"], "telepathy"),
    ("rollout", ["policy=checkpoint"], "checkpoint"),
    ("rollout", ["policy=checkpoint", f"checkpoint={MISSING_RUN}"], MISSING_RUN),
    ("rollout", ["options.n_blue=abc"], "n_blue"),
    ("rollout", ["options.bogus=1"], "bogus"),
    ("rollout", ["video=clip.avi"], "video"),
    ("rollout", [f"out={UNWRITABLE}/trace.npz"], "out="),
    ("rollout", [f"video={UNWRITABLE}/clip.mp4"], "video="),
    ("rollout", ["out=."], "folder"),
    ("rollout", ["nonsense"], "key=value"),
    ("rollout", ["colour=blue"], "colour"),
    ("rollout", ["options.time_limit=0"], "time_limit must be > 0"),
    ("rollout", ["options.integrator=leapfrog"], "integrator must be one of rk4"),
    ("rollout", ["options.nutrient_init=5"], "nutrient_init (5) must be below"),
    ("diagnostics.bench", ["env=mars"], "mars"),
    ("diagnostics.bench", ["seconds=fast"], "seconds"),
    ("diagnostics.bench", [f"out={UNWRITABLE}/bench.json"], "out="),
    ("diagnostics.bench", ["speed=1"], "speed"),
    ("diagnostics.integrators", ["integrators=rk4,verlet"], "verlet"),
    ("diagnostics.integrators", ["tasks=mars"], "mars"),
    ("diagnostics.integrators", [f"out={UNWRITABLE}/x"], "out="),
    ("experiments.evaluate", [f"run={MISSING_RUN}"], MISSING_RUN),
    ("experiments.evaluate", ["episodes=many"], "episodes"),
    ("experiments.evaluate", [f"run={MISSING_RUN}", f"out={UNWRITABLE}"], "out="),
    ("experiments.evaluate", ["bogus=1"], "bogus"),
    ("experiments.trace", [f"run={MISSING_RUN}"], MISSING_RUN),
    ("experiments.trace", [f"run={MISSING_RUN}", f"out={UNWRITABLE}"], "out="),
    ("experiments.clamping", [f"run={MISSING_RUN}"], MISSING_RUN),
    ("experiments.clamping", [f"run={MISSING_RUN}", f"out={UNWRITABLE}"], "out="),
    ("experiments.perturbation", [f"run={MISSING_RUN}"], MISSING_RUN),
    ("experiments.perturbation", [f"run={MISSING_RUN}", f"out={UNWRITABLE}"], "out="),
    ("experiments.sweep_report", [f"sweep={MISSING_RUN}"], MISSING_RUN),
    ("experiments.sweep_report", [f"sweep={MISSING_RUN}", f"out={UNWRITABLE}"], "out="),
    ("experiments.random_policy", ["task=mars"], "mars"),
    ("experiments.random_policy", ["task=trp,mars"], "mars"),
    ("experiments.random_policy", ["episodes=abc"], "episodes"),
    ("experiments.random_policy", ["episodes=0"], "episodes"),
    ("experiments.random_policy", ["max_steps=-5"], "max_steps"),
    ("experiments.random_policy", ["seed=1.5"], "seed"),
    ("experiments.random_policy", ["climate=rainy"], "rainy"),
    ("experiments.random_policy", ["reward=joy"], "joy"),
    ("experiments.random_policy", ["episode=3"], "episode"),
    ("experiments.random_policy", ["nonsense"], "nonsense"),
    ("experiments.random_policy", [f"out={UNWRITABLE}/random.csv"], "out="),
    ("experiments.random_policy", ["out=random.txt"], "out="),
    ("experiments.figures", [f"results={MISSING_RUN}"], MISSING_RUN),
    # choices are checked before the run is loaded or the output folder made
    ("experiments.clamping", [f"run={MISSING_RUN}", "exploration=bogus"], "bogus"),
    ("experiments.trace", [f"run={MISSING_RUN}", "exploration=bogus"], "bogus"),
    ("experiments.perturbation", [f"run={MISSING_RUN}", "exploration=bogus"], "bogus"),
    ("experiments.evaluate", [f"run={MISSING_RUN}", "exploration=bogus"], "bogus"),
    ("experiments.clamping", [f"run={MISSING_RUN}", "integrator=verlet"], "verlet"),
    ("experiments.choice", [f"run={MISSING_RUN}", "integrator=verlet"], "verlet"),
    ("experiments.trace", [f"run={MISSING_RUN}", "integrator=verlet"], "verlet"),
    ("experiments.perturbation", [f"run={MISSING_RUN}", "integrator=verlet"], "verlet"),
    ("experiments.evaluate", [f"run={MISSING_RUN}", "integrator=verlet"], "verlet"),
    ("experiments.search", [], "missing mandatory value: runs"),
    # after the search has taken its study's lock (and made the study folder for it)
    ("experiments.search", ["runs=trial_runs"], "train_script"),
]


def _snapshot(root) -> set:
    return {os.path.join(d, f) for d, dirs, files in os.walk(root) for f in dirs + files}


@pytest.mark.parametrize("module,argv,named", CASES,
                         ids=[f"{m} {' '.join(a)}" for m, a, _ in CASES])
def test_bad_input_is_one_error_line_and_exit_2_and_writes_nothing(
        module, argv, named, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("NEURAL_HOMEOSTAT_DEBUG", raising=False)
    main = importlib.import_module(f"neural_homeostat.{module}").main
    status = run_main(main, argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2
    assert len(err) == 1 and err[0].startswith("error: "), err
    assert named in err[0]
    assert _snapshot(tmp_path) == set()
