"""The evaluate command: every test episode's statistics, repeatable for a seed."""

from __future__ import annotations

import pandas as pd

from neural_homeostat.experiments import evaluate
from neural_homeostat.experiments.analysis import results


def test_evaluate_writes_the_statistics_of_every_test_episode(results_dir, tiny_runs):
    data = results.load_eval(results_dir / "evaluate")
    metrics = data["eval"]["metrics"]
    for key in ("length_mean", "length_median", "length_min", "length_max",
                "return_mean", "intero_norm_mean", "eaten_blue_mean", "eaten_red_mean"):
        assert f"eval/{key}" in metrics
    assert len(data["episodes"]) == 3 and len(data["eval"]["episodes"]) == 3
    assert (data["episodes"]["length"] <= 40).all()
    assert metrics["eval/length_max"] == data["episodes"]["length"].max()
    assert list(data["stats"].index) == ["length", "return", "intero_norm", "eaten_blue",
                                         "eaten_red"]
    assert list(data["stats"].columns) == ["mean", "median", "min", "max"]
    assert data["eval"]["agent"] == str(tiny_runs["trp"] / "checkpoints" / "last.pt")


def test_evaluate_repeats_itself_for_a_seed(tiny_runs, tmp_path, command):
    for name in ("a", "b"):
        assert command(evaluate.main, f"run={tiny_runs['trp']}", "episodes=2",
                       "max_steps=15", "seed=5", f"out={tmp_path / name}",
                       "progress=false") == 0
    a, b = (results.load_eval(tmp_path / n)["episodes"] for n in "ab")
    pd.testing.assert_frame_equal(a, b)


def test_the_experiments_step_the_integrator_asked_for_and_rk4_by_default(
        tiny_runs, tmp_path, command, monkeypatch):
    import mujoco

    from neural_homeostat.experiments import trace
    from neural_homeostat.experiments.driving import agent as agent_module

    built = []
    real = agent_module.make_env

    def spy(*args, **kwargs):
        env = real(*args, **kwargs)
        built.append(int(env.base_env._slot_models[0].opt.integrator))
        return env
    monkeypatch.setattr(agent_module, "make_env", spy)
    common = (f"run={tiny_runs['trp']}", "progress=false")
    assert command(evaluate.main, *common, "episodes=2", "max_steps=5",
                   f"out={tmp_path / 'rk4'}") == 0
    assert command(evaluate.main, *common, "episodes=2", "max_steps=5",
                   "integrator=euler", f"out={tmp_path / 'euler'}") == 0
    assert command(trace.main, *common, "steps=5", "integrator=implicitfast",
                   f"out={tmp_path / 'trace'}") == 0
    assert built == [int(mujoco.mjtIntegrator.mjINT_RK4),
                     int(mujoco.mjtIntegrator.mjINT_EULER),
                     int(mujoco.mjtIntegrator.mjINT_IMPLICITFAST)]
    assert results.load_eval(tmp_path / "euler")["eval"]["integrator"] == "euler"
