"""What a user sees of a run: the plan before it, the bar or the log line during it,
the summary after it (``neural_homeostat.training.progress_report``)."""

from __future__ import annotations

import io
import logging
import math
import shlex
import sys

import pytest

from neural_homeostat.training import train
from neural_homeostat.training.run_state import Progress, report_line

ITERATION_LOG = "neural_homeostat"


class FakeTerminal(io.StringIO):
    """A stderr that says it is a terminal, so that the progress bar shows."""

    def isatty(self) -> bool:
        return True


def a_row(collect_s: float = 1.0, update_s: float = 0.5) -> dict:
    return {"train/fps": 1000.0, "train/time_collect_s": collect_s,
            "train/time_update_s": update_s, "eval/length_mean": math.nan}


def test_the_log_line_shows_a_dash_for_the_episode_length_until_an_episode_ends():
    line = report_line(a_row(), Progress(iteration=1, frames=256), 2)
    assert "ep_len -  deaths 0" in line


def test_the_log_lines_of_a_run_say_its_training_episode_length_is_a_dash_not_nan(
        compose_config, tmp_path, caplog):
    with caplog.at_level(logging.INFO, logger=ITERATION_LOG):
        train(compose_config(), tmp_path)  # 2 x 256 frames: no episode ends
    lines = [r.getMessage() for r in caplog.records if "iteration 1/2" in r.getMessage()]
    assert len(lines) == 1 and "ep_len -" in lines[0] and "nan" not in lines[0]


def test_the_bar_names_each_phase_and_shows_a_dash_until_an_episode_ends(
        compose_config, tmp_path, monkeypatch):
    terminal = FakeTerminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    train(compose_config("progress=true"), tmp_path)
    shown = terminal.getvalue()
    for phase in ("trp/shaped collect", "trp/shaped update", "trp/shaped eval"):
        assert phase in shown
    assert "ep_len -" in shown and "nan" not in shown and "ETA" in shown


def test_the_eta_counts_the_test_runs_still_to_come(compose_config):
    from neural_homeostat.training.progress_report import ProgressReport

    report = ProgressReport(compose_config("iterations=10", "eval.interval=5"),
                            "trp/shaped", 0)
    report.eval_s.append(10.0)  # one test run took 10 s
    report.iteration_done(a_row(1.0, 0.5), Progress(iteration=1), "line")
    # 9 iterations of 1.5 s, and test runs after iterations 5 and 10 of 10 s each
    assert report.eta(1) == (pytest.approx(9 * 1.5 + 2 * 10.0), True)
    report.close()


def test_before_the_first_test_run_the_eta_estimates_it_from_the_frames_per_second(
        compose_config):
    from neural_homeostat.training.progress_report import ProgressReport

    cfg = compose_config("iterations=10", "eval.interval=5", "eval.episodes=2",
                         "eval.max_steps=500")
    report = ProgressReport(cfg, "trp/shaped", 0)
    report.iteration_done(a_row(1.0, 0.5), Progress(iteration=1), "line")
    seconds, measured = report.eta(1)
    assert not measured and seconds == pytest.approx(9 * 1.5 + 2 * (2 * 500 / 1000.0))
    assert report.eta_text(1).startswith("~")
    report.close()


def test_a_run_logs_before_it_starts_what_it_will_do_and_cost(compose_config, tmp_path,
                                                              caplog):
    with caplog.at_level(logging.INFO, logger=ITERATION_LOG):
        train(compose_config("iterations=3", "eval.interval=2"), tmp_path)
    plans = [r.getMessage() for r in caplog.records if r.getMessage().startswith("plan:")]
    assert plans == ["plan: trp/shaped: 3 iterations x 256 frames (2 environments) = "
                     "768 frames; 2 test runs of 2 episodes (at most 50 steps) after "
                     "iterations 2, 3"]


@pytest.mark.parametrize("experiment, cuda, warned", [
    (None, False, True), (None, True, False), ("cpu", False, False)],
    ids=["paper on cpu", "paper with cuda", "experiment=cpu on cpu"])
def test_the_papers_scale_without_cuda_says_it_takes_more_than_a_day_and_what_to_run(
        compose_config, experiment, cuda, warned):
    from neural_homeostat.training.progress_report import plan_lines

    cfg = compose_config(experiment=experiment)
    lines = [line for level, line in plan_lines(cfg, "trp/shaped", 0, cuda)
             if level == logging.WARNING]
    assert bool(lines) == warned
    if warned:
        assert "more than a day per run" in lines[0]
        assert "experiment=cpu" in lines[0] and "experiment=quick" in lines[0]


def test_after_a_run_a_summary_gives_its_numbers_and_how_to_look_at_it(
        compose_config, tmp_path, caplog):
    run = tmp_path / "0_reward=shaped"
    with caplog.at_level(logging.INFO, logger=ITERATION_LOG):
        out = train(compose_config(), run)
    text = caplog.text
    assert (f"done: trp/shaped seed 0: 2 iterations, 512 frames, " in text
            and "wall time" in text)
    assert (f"final test length {out['eval']['eval/length_mean']:,.0f} ± 0 (std), min 50, "
            "max 50 over 2 episodes" in text)
    assert "training: 0 deaths, 0 physics errors" in text
    assert f"run directory: {run}" in text
    q = shlex.quote
    assert (f"python -m neural_homeostat.experiments.figures {q(f'results={run}')} "
            f"{q(f'out={run}/figures')} {q(f'table={run}/figures')}") in text
    assert (f"python -m neural_homeostat.rollout task=trp reward=shaped policy=checkpoint "
            f"{q(f'checkpoint={run}')}") in text
    assert "tensorboard" not in text  # not asked for


def test_the_summary_names_the_tensorboard_command_when_tensorboard_is_on(
        compose_config, tmp_path):
    from neural_homeostat.training.progress_report import summary_lines

    out = {"task": "trp", "reward": "shaped", "seed": 0, "iteration": 2, "frames": 512,
           "eval": {}, "episodes": [], "train": {}}
    lines = summary_lines(out, tmp_path, compose_config("logger.tensorboard=true"), 1.0)
    assert f"  tensorboard --logdir {tmp_path / 'tensorboard'}" in lines


def test_resuming_a_finished_run_prints_its_summary_again(compose_config, tmp_path,
                                                          caplog):
    train(compose_config(), tmp_path)
    with caplog.at_level(logging.INFO, logger=ITERATION_LOG):
        train(compose_config(f"resume={tmp_path}"), tmp_path)
    assert "has completed all 2 iterations" in caplog.text
    assert "done: trp/shaped seed 0: 2 iterations, 512 frames" in caplog.text
