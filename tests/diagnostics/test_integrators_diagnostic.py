"""The integrators diagnostic: its quick mode measures every stage and writes them,
its agreement is the difference of means in standard errors, and bad input is
refused before any work."""

from __future__ import annotations

import json

import numpy as np
import pytest

from neural_homeostat.cli import UsageError
from neural_homeostat.diagnostics import integrators


def test_the_quick_mode_measures_every_stage_against_rk4_and_writes_them(tmp_path):
    out = tmp_path / "integrators"
    integrators.main(["--quick", f"out={out}"])
    res = json.loads((out / integrators.JSON_FILE).read_text())
    assert res["plan"]["integrators"] == ["rk4", "euler"]
    bench = res["bench"]["trp"]
    assert bench["rk4"]["ratio_to_rk4"] == pytest.approx(1.0)
    assert bench["euler"]["median"] > 0
    for stage in ("random", "transfer"):
        by = res[stage]["trp"]
        assert set(by) == {"_values", "rk4", "euler"}
        # RK4 against itself agrees exactly; Euler is another physics.
        assert all(r["z"] == 0 and r["agrees"] for r in by["rk4"]["quantities"].values())
        assert by["euler"]["steps"] > 0 and by["euler"]["physics_errors_per_1e6"] >= 0
    random = res["random"]["trp"]["_values"]
    assert random["euler"]["torso_height"] != random["rk4"]["torso_height"]
    assert res["transfer"]["trp"]["euler"]["capped"] == 2  # the shipped agent lives
    quantities = res["random"]["trp"]["euler"]["quantities"]
    assert {"length", "meals", "torso_height", "torso_speed"} <= set(quantities)
    for name in ("bench.csv", "random.csv", "transfer.csv"):
        assert (out / name).read_text().startswith("task,integrator")
    assert res["machine_start"]["cores"] >= 1 and res["machine_start"]["cpu"]


def test_agreement_is_the_difference_of_means_in_standard_errors():
    rng = np.random.default_rng(0)
    ref = {"length": rng.normal(100.0, 10.0, 400)}
    same = {"length": ref["length"] + 0.1}
    far = {"length": ref["length"] + 5.0}
    se = np.sqrt(2 * ref["length"].var(ddof=1) / 400)
    near = integrators.agreement(same, ref, ["length"], 2.0)["length"]
    assert near["agrees"] and near["z"] == pytest.approx(0.1 / se)
    assert near["se"] == pytest.approx(se)
    shifted = integrators.agreement(far, ref, ["length"], 2.0)["length"]
    assert not shifted["agrees"] and shifted["z"] == pytest.approx(5.0 / se)


def test_a_thermal_random_run_reports_the_mean_core_temperature(tmp_path):
    cfg = integrators.IntegratorsConfig(tasks="thermal", integrators="rk4,euler",
                                        random_episodes=2, random_max_steps=5,
                                        out=str(tmp_path))
    done: dict = {}
    assert list(integrators.run_random(cfg, "thermal", ["rk4", "euler"], done)) == [
        "rk4", "euler"]
    temperature = done["euler"]["quantities"]["temperature_c"]
    assert 30.0 < temperature["mean"] < 45.0 and 30.0 < temperature["rk4_mean"] < 45.0


@pytest.mark.parametrize("arg, message", [
    ("integrators=rk4,verlet", "verlet"), ("tasks=mars", "mars"),
    ("stages=bench,plot", "plot"), ("random_episodes=1", "random_episodes")])
def test_bad_lists_are_refused_before_any_work(arg, message):
    with pytest.raises(UsageError, match=message):
        integrators.plan(integrators.parse_args(integrators.IntegratorsConfig, [arg]))


def test_the_report_merges_the_parts_of_a_split_run_into_one_table(tmp_path):
    for part, stages in (("a", "bench"), ("b/random", "random")):
        integrators.main(["--quick", f"stages={stages}", f"out={tmp_path / part}"])
    # As if stopped before its comparison: the per-episode values alone.
    path = tmp_path / "b" / "random" / integrators.JSON_FILE
    part = json.loads(path.read_text())
    for name in ("rk4", "euler"):
        del part["random"]["trp"][name]["quantities"]
    path.write_text(json.dumps(part))
    integrators.main(["report=true", f"out={tmp_path}"])
    text = (tmp_path / "summary.md").read_text()
    assert "| trp | euler |" in text and "ratio to RK4" in text
    assert "Random policy" in text and "| torso_height |" in text
    assert "Shipped agents" not in text  # no part measured the transfer
