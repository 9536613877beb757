"""The throughput benchmark reports every stage and consistent ratios."""

import json

import pytest

from neural_homeostat import bench


def test_bench_writes_every_stage_and_the_ratios(tmp_path, capsys):
    out = tmp_path / "bench.json"
    bench.main(["env=trp", "seconds=0.3", "num_envs=2", "collector_frames=200",
                "skip_iteration=true", f"out={out}"])
    res = json.loads(out.read_text())
    for key in ("raw_steps_per_s", "composer_steps_per_s", "torchrl_env_steps_per_s",
                "collector_steps_per_s"):
        assert res[key] > 0
    assert res["ratio_env_over_raw"] == pytest.approx(
        res["torchrl_env_steps_per_s"] / res["raw_steps_per_s"])
    assert res["ratio_collector_over_raw_cores"] == pytest.approx(
        res["collector_steps_per_s"] / (res["raw_steps_per_s"] * res["cores"]))
    table = capsys.readouterr().out
    assert "1 raw mj_step (R), 1 core" in table and "C/(R x cores)" in table


def test_one_iteration_is_split_into_collection_and_update():
    from neural_homeostat.training.timing import time_one_iteration
    res = time_one_iteration("trp", frames=64, minibatch_size=32, epochs=1,
                             num_envs=2, workers=0)
    assert res["collect_s"] > 0 and res["update_s"] > 0
    assert res["frames"] == 64


def test_bench_refuses_an_unknown_option():
    from neural_homeostat.cli import UsageError
    with pytest.raises(UsageError, match="frobnicate"):
        bench.main(["frobnicate=1"])
