"""The throughput benchmark reports every stage and consistent ratios."""

import json

import pytest

from neural_homeostat.diagnostics import bench


def test_bench_writes_every_stage_and_the_ratios(tmp_path, capsys):
    out = tmp_path / "bench.json"
    bench.main(["env=trp", "seconds=0.3", "num_envs=2", "collector_frames=200",
                "torchrl_frames=100", "skip_iteration=true", f"out={out}"])
    res = json.loads(out.read_text())
    for key in ("raw_steps_per_s", "raw_all_cores_steps_per_s", "composer_steps_per_s",
                "torchrl_env_steps_per_s", "collector_steps_per_s",
                "collector_torchrl_steps_per_s"):
        assert res[key] > 0
    assert res["ratio_env_over_raw"] == pytest.approx(
        res["torchrl_env_steps_per_s"] / res["raw_steps_per_s"])
    assert res["ratio_collector_over_raw_cores"] == pytest.approx(
        res["collector_steps_per_s"] / (res["raw_steps_per_s"] * res["cores"]))
    assert res["ratio_collector_over_ceiling"] == pytest.approx(
        res["collector_steps_per_s"] / res["raw_all_cores_steps_per_s"])
    table = capsys.readouterr().out
    assert "1 raw mj_step (R), 1 core" in table and "C/(R x cores)" in table
    assert "4b the same with torchrl's Collector" in table and "C/ceiling" in table


def test_the_paper_update_counts_gae_once_and_the_epoch_thirty_times():
    cfg = bench.BenchConfig(env="trp", num_envs=2, paper_frames=400,
                            paper_minibatch_size=200)
    paper = bench.bench_paper_update(cfg)
    assert paper["epochs"] == 30 and paper["gae_s"] > 0 and paper["epoch_s"] > 0
    assert paper["update_s"] == pytest.approx(paper["gae_s"] + 30 * paper["epoch_s"])
    res = {"env": "trp", "cores": 2, "processor": "x", "num_envs": 2, "workers": 0,
           "raw_steps_per_s": 100.0, "raw_all_cores_steps_per_s": 150.0,
           "composer_steps_per_s": 50.0, "torchrl_env_steps_per_s": 80.0,
           "collector_steps_per_s": 120.0, "ratio_env_over_raw": 0.8,
           "ratio_collector_over_raw_cores": 0.6, "ratio_collector_over_ceiling": 0.8,
           "paper_update": dict(paper, collect_s=10.0, update_fraction=0.25)}
    assert "update 25% of the iteration" in bench.format_table(res)


def test_the_paper_numbers_come_from_the_paper_overlay_unless_given():
    from neural_homeostat.diagnostics.timing import compose_config
    paper = compose_config("experiment=paper")
    cfg = bench.with_paper_values(bench.BenchConfig(num_envs=3))
    assert cfg.num_envs == 3  # given: kept
    assert cfg.epochs == paper.agent.epochs
    assert cfg.paper_frames == paper.collector.frames_per_batch
    assert cfg.paper_minibatch_size == paper.agent.minibatch_size
    assert bench.with_paper_values(bench.BenchConfig()).num_envs == paper.collector.num_envs


def test_one_iteration_is_split_into_collection_and_update():
    from neural_homeostat.diagnostics.timing import time_one_iteration
    res = time_one_iteration("trp", frames=64, minibatch_size=32, epochs=1,
                             num_envs=2, workers=0)
    assert res["collect_s"] > 0 and res["update_s"] > 0
    assert res["frames"] == 64


def test_bench_refuses_an_unknown_option():
    from neural_homeostat.cli import UsageError
    with pytest.raises(UsageError, match="frobnicate"):
        bench.main(["frobnicate=1"])


def test_the_gpu_table_has_a_row_per_number_of_environments():
    from neural_homeostat.diagnostics.bench import format_warp_table
    res = {"env": "trp", "device": "cuda", "gpu": "NVIDIA H100", "rows": [
        {"num_envs": 1024, "raw_steps_per_s": 1.5e5, "env_steps_per_s": 1.2e5,
         "collector_steps_per_s": 1.0e5, "iteration_frames": 299008,
         "iteration_collect_s": 2.9, "iteration_update_s": 1.1},
        {"num_envs": 4096, "raw_steps_per_s": 4.0e5, "env_steps_per_s": 3.0e5,
         "collector_steps_per_s": 2.5e5}]}
    lines = format_warp_table(res).splitlines()
    assert "NVIDIA H100" in lines[0]
    assert lines[2].split()[:4] == ["1024", "150000", "120000", "100000"]
    assert "2.9 s + 1.1 s (299008 frames)" in lines[2]
    assert lines[3].split()[:4] == ["4096", "400000", "300000", "250000"] and "-" in lines[3]


def test_an_unknown_bench_backend_is_one_error_line(capsys):
    from neural_homeostat.diagnostics import bench
    from neural_homeostat.cli import run_main
    assert run_main(bench.main, ["backend=tpu", "out=null"]) == 2
    assert capsys.readouterr().err.strip() == "error: backend must be cpu or warp, got 'tpu'"
