"""Training curves of a sweep (rewards x seeds): the paper's Fig. 3 and Fig. 5, top.

    python train.py -m reward=shaped,biased,homeo,cartpole seed=0,1,2,3,4
    python -m neural_homeostat.experiments.sweep_report sweep=multirun/2025-01-01/12-00-00

``sweep`` is a Hydra multirun directory (or any folder holding run directories, or
one run). Every run directory below it is read: its ``config.yaml`` (or
``.hydra/config.yaml``) for the task, reward and seed, and its ``metrics.csv`` for
the curves. Runs still going and runs that crashed are used up to their last logged
iteration; a run without ``metrics.csv``, without rows or without a config is
skipped, and the report says which and why. Writes into ``out``:

- ``curves.csv``: per run and iteration, the average test-episode length
  (``eval/length_mean``), the average training-episode length and the cumulative
  number of deaths;
- ``runs.csv``: one row per run used (status, last iteration, final values);
  ``skipped.csv``: the runs left out and why;
- ``final.csv``: one row per reward: runs, final average length and cumulative
  deaths (mean and standard deviation over seeds);
- ``sweep.png``: average episode length against iteration (a thin line per seed, a
  thick mean per reward) and cumulative deaths against iteration (lower is better).
"""

from __future__ import annotations

import csv
import dataclasses
import sys
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import pandas as pd
from omegaconf import OmegaConf

from neural_homeostat.cli import parse_args, run_main
from neural_homeostat.experiments import common, plots, results

METRICS = "metrics.csv"
SUMMARY = "summary.json"
CONFIGS = ("config.yaml", ".hydra/config.yaml")
LENGTH_COLUMNS = {"eval": "eval/length_mean", "train": "train/episode_length_mean"}
DEATHS = "train/deaths_cumulative"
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


@dataclasses.dataclass
class Run:
    """One run directory of the sweep and what was read from it."""

    path: Path
    task: str
    reward: str
    seed: int
    iterations: int | None
    """Iterations the run was configured for."""
    metrics: pd.DataFrame
    """Rows of ``metrics.csv`` with a valid iteration, by increasing iteration."""
    complete: bool
    """The run wrote its ``summary.json`` (it finished)."""

    @property
    def last_iteration(self) -> int:
        return int(self.metrics["iteration"].iloc[-1])

    @property
    def status(self) -> str:
        if self.complete:
            return "complete"
        target = f" of {self.iterations}" if self.iterations else ""
        return f"partial ({self.last_iteration}{target} iterations)"


def _is_run_dir(path: Path) -> bool:
    return ((path / METRICS).is_file() or (path / "checkpoints").is_dir()
            or any((path / c).is_file() for c in CONFIGS))


def find_run_dirs(sweep: Path) -> list[Path]:
    """Run directories at or below ``sweep`` (not inside another run), sorted."""
    found: list[Path] = []
    for path in sorted([sweep, *(p for p in sweep.rglob("*") if p.is_dir())],
                       key=lambda p: (len(p.parts), str(p))):
        if any(parent in found for parent in path.parents) or path in found:
            continue
        if path.name in (".hydra", "checkpoints") or not _is_run_dir(path):
            continue
        found.append(path)
    return sorted(found)


def _read_config(path: Path) -> dict[str, Any] | None:
    for name in CONFIGS:
        if (path / name).is_file():
            loaded = OmegaConf.to_container(OmegaConf.load(path / name), resolve=False)
            return loaded if isinstance(loaded, dict) else {}
    return None


def read_metrics(path: Path) -> pd.DataFrame:
    """``metrics.csv`` without damaged rows (a row torn by a run killed mid-write has
    fewer fields than the header), by increasing iteration."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows or "iteration" not in rows[0]:
        raise ValueError("no header with an iteration column")
    header = rows[0]
    whole = [r for r in rows[1:] if len(r) == len(header)]
    frame = pd.DataFrame(whole, columns=header).apply(pd.to_numeric, errors="coerce")
    frame = frame[frame["iteration"].notna()]
    return frame.drop_duplicates("iteration", keep="last").sort_values(
        "iteration").reset_index(drop=True)


def read_run(path: Path) -> Run | str:
    """The run at ``path``, or why it cannot be used."""
    config = _read_config(path)
    if config is None:
        return "no config.yaml or .hydra/config.yaml"
    if not (path / METRICS).is_file():
        return "no metrics.csv (crashed or stopped before its first iteration)"
    try:
        metrics = read_metrics(path / METRICS)
    except (ValueError, OSError, csv.Error) as err:
        return f"unreadable metrics.csv ({str(err).splitlines()[0] if str(err) else err})"
    if metrics.empty:
        return "metrics.csv has no complete row yet"
    try:
        task = str(config["env"]["name"])
        reward = str(config["reward"]["name"])
        seed = int(config.get("seed", 0))
    except (KeyError, TypeError, ValueError):
        return "its config names no env.name, reward.name or seed"
    iterations = config.get("iterations")
    return Run(path=path, task=task, reward=reward, seed=seed,
               iterations=int(iterations) if iterations is not None else None,
               metrics=metrics, complete=(path / SUMMARY).is_file())


def _last_valid(frame: pd.DataFrame, column: str) -> float:
    if column not in frame.columns:
        return float("nan")
    values = frame[column].dropna()
    return float(values.iloc[-1]) if len(values) else float("nan")


def build_report(runs: Sequence[Run]) -> dict[str, pd.DataFrame]:
    """``curves``, ``runs`` and ``final`` tables from the runs that could be read."""
    tasks = sorted({r.task for r in runs})
    curves, rows = [], []
    for r in runs:
        group = r.reward if len(tasks) == 1 else f"{r.task}/{r.reward}"
        m = r.metrics
        curve = pd.DataFrame({
            "run": str(r.path), "group": group, "task": r.task, "reward": r.reward,
            "seed": r.seed, "iteration": m["iteration"].astype(int),
            "eval_length": m.get(LENGTH_COLUMNS["eval"], np.nan),
            "train_length": m.get(LENGTH_COLUMNS["train"], np.nan),
            "deaths_cumulative": m.get(DEATHS, np.nan)})
        curves.append(curve)
        rows.append({"run": str(r.path), "group": group, "task": r.task,
                     "reward": r.reward, "seed": r.seed, "status": r.status,
                     "last_iteration": r.last_iteration, "iterations": r.iterations,
                     "final_eval_length": _last_valid(m, LENGTH_COLUMNS["eval"]),
                     "final_train_length": _last_valid(m, LENGTH_COLUMNS["train"]),
                     "final_deaths_cumulative": _last_valid(m, DEATHS)})
    curves_df = pd.concat(curves, ignore_index=True) if curves else pd.DataFrame(
        columns=["run", "group", "task", "reward", "seed", "iteration", "eval_length",
                 "train_length", "deaths_cumulative"])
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
    dirs = find_run_dirs(sweep)
    runs, skipped = [], []
    with common.progress(len(dirs), "sweep report", cfg.progress, unit="run") as bar:
        for path in dirs:
            run = read_run(path)
            if isinstance(run, Run):
                runs.append(run)
            else:
                skipped.append({"run": str(path), "reason": run})
            bar.update(1)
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
