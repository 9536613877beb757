"""Training curves of a sweep (rewards x seeds): the paper's Fig. 3 and Fig. 5, top.

    python train.py -m reward=shaped,biased,homeo,cartpole seed=0,1,2,3,4
    python -m neural_homeostat.experiments.sweep_report sweep=multirun/2025-01-01/12-00-00

``sweep`` is a Hydra multirun directory (or any folder holding run directories, or
one run). Every run directory below it is read (:mod:`.runs`): its ``config.yaml`` (or
``.hydra/config.yaml``) for the task, reward and seed, and its ``metrics.csv`` for
the curves. Runs still going and runs that crashed are used up to their last logged
iteration; a run without ``metrics.csv``, without rows or without a config is
skipped, and the report says which and why. Writes into ``out``:

- ``curves.csv``: per run and iteration, the frames collected so far, the average
  test-episode length (``eval/length_mean``), the average training-episode length and
  the cumulative number of deaths;
- ``runs.csv``: one row per run used (status, last iteration, final values);
  ``skipped.csv``: the runs left out and why;
- ``final.csv``: one row per reward: runs, final average length and cumulative
  deaths (mean and standard deviation over seeds);
- ``sweep.png``: average episode length against iteration (a thin line per seed, a
  thick mean per reward) and cumulative deaths against iteration (lower is better).
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path
from typing import Sequence

import pandas as pd

from neural_homeostat.cli import parse_args, run_main
from neural_homeostat.experiments import common
from neural_homeostat.experiments.analysis import plots, results
from neural_homeostat.runs.read import (DEATHS, LENGTH_COLUMNS, Run, curves,
                                               find_run_dirs, read_runs)

FIGURE_FILE = "sweep.png"


@dataclasses.dataclass
class SweepReportConfig:
    """Training curves and final figures of a sweep of runs (rewards x seeds)."""

    sweep: str = "???"
    """A multirun directory, a folder of run directories, or one run."""
    length: str = "eval"
    """Which average episode length to plot: eval (test runs, the paper's) or train."""
    out: str = "results/sweep_report"
    """Output folder."""
    progress: bool = True
    """Show a progress bar."""


def _last_valid(frame: pd.DataFrame, column: str) -> float:
    if column not in frame.columns:
        return float("nan")
    values = frame[column].dropna()
    return float(values.iloc[-1]) if len(values) else float("nan")


def build_report(runs: Sequence[Run]) -> dict[str, pd.DataFrame]:
    """``curves``, ``runs`` and ``final`` tables from the runs that could be read."""
    curves_df = curves(runs)
    group_of = dict(zip(curves_df["run"], curves_df["group"]))
    rows = []
    for r in runs:
        m = r.metrics
        rows.append({"run": str(r.path), "group": group_of[str(r.path)],
                     "task": r.task_label, "reward": r.reward, "seed": r.seed,
                     "status": r.status, "last_iteration": r.last_iteration,
                     "iterations": r.iterations,
                     "final_eval_length": _last_valid(m, LENGTH_COLUMNS["eval"]),
                     "final_train_length": _last_valid(m, LENGTH_COLUMNS["train"]),
                     "final_deaths_cumulative": _last_valid(m, DEATHS)})
    runs_df = pd.DataFrame(rows)
    final = []
    for group, g in (runs_df.groupby("group", sort=True) if len(runs_df) else []):
        final.append({
            "group": group, "runs": len(g),
            "complete": int((g["status"] == "complete").sum()),
            "seeds": " ".join(str(s) for s in sorted(g["seed"])),
            "last_iteration_min": int(g["last_iteration"].min()),
            "last_iteration_max": int(g["last_iteration"].max()),
            "eval_length_mean": g["final_eval_length"].mean(),
            "eval_length_std": g["final_eval_length"].std(ddof=0),
            "train_length_mean": g["final_train_length"].mean(),
            "deaths_cumulative_mean": g["final_deaths_cumulative"].mean(),
            "deaths_cumulative_std": g["final_deaths_cumulative"].std(ddof=0)})
    return {"curves": curves_df, "runs": runs_df, "final": pd.DataFrame(final)}


def sweep_report(cfg: SweepReportConfig) -> dict[str, pd.DataFrame]:
    """Reads the sweep, writes the tables and the figure; returns the tables."""
    if cfg.length not in LENGTH_COLUMNS:
        raise ValueError(f"length must be eval or train, got {cfg.length!r}")
    clock = common.Stopwatch()
    sweep = Path(cfg.sweep)
    if not sweep.is_dir():
        raise FileNotFoundError(f"no sweep directory {sweep}")
    with common.progress(len(find_run_dirs(sweep)), "sweep report", cfg.progress,
                         unit="run") as bar:
        runs, skipped = read_runs(sweep, bar)
    if not runs:
        reasons = "; ".join(f"{s['run']}: {s['reason']}" for s in skipped)
        raise ValueError(f"no usable run below {sweep}" + (f" ({reasons})" if reasons
                                                          else ""))
    out = common.prepare_out(cfg.out)
    tables = build_report(runs)
    tables["skipped"] = pd.DataFrame(skipped, columns=["run", "reason"])
    tables["curves"].to_csv(out / results.CURVES_FILE, index=False)
    tables["runs"].to_csv(out / results.RUNS_FILE, index=False)
    tables["skipped"].to_csv(out / results.SKIPPED_FILE, index=False)
    tables["final"].to_csv(out / results.FINAL_FILE, index=False)
    plots.save(plots.sweep_figure(results.load_sweep(out), length=cfg.length), out / FIGURE_FILE)
    common.write_command(out, "sweep_report", cfg, clock.seconds,
                         runs_used=len(runs), runs_skipped=len(skipped))
    return tables


def main(argv: Sequence[str]) -> None:
    cfg = parse_args(SweepReportConfig, argv)
    common.single_thread()
    tables = sweep_report(cfg)
    print(f"{len(tables['runs'])} run(s) used, {len(tables['skipped'])} skipped")
    for _, s in tables["skipped"].iterrows():
        print(f"  skipped {s['run']}: {s['reason']}")
    for _, r in tables["runs"].iterrows():
        if r["status"] != "complete":
            print(f"  {r['run']}: {r['status']}")
    with pd.option_context("display.width", 160, "display.max_columns", 20):
        print(tables["final"].to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    print(f"results: {cfg.out}")


if __name__ == "__main__":
    sys.exit(run_main(main))
