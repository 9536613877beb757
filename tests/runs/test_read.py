"""Reading runs back: a damaged file is a reason to skip the run, never a crash."""

from __future__ import annotations

from neural_homeostat.runs.read import find_run_dirs, read_run


def test_a_truncated_config_yaml_is_a_reason_not_a_crash(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.yaml").write_text("env:\n  name: trp\n  n_bl")  # cut by a kill
    (run / "metrics.csv").write_text("iteration,frames\n1,256\n")
    assert find_run_dirs(tmp_path) == [run]
    reason = read_run(run)
    assert isinstance(reason, str) and reason.startswith("config.yaml cannot be read")
    assert "resuming the run writes it again" in reason
