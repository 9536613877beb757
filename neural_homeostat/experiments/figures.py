"""The project's results: every training-curve figure and the results table, redrawn
from the committed run files.

    python -m neural_homeostat.experiments.figures results=results
    python -m neural_homeostat.experiments.figures results=results out=/tmp/f table=/tmp/f

``results`` is a folder of training runs, each a folder holding the ``config.yaml``,
``metrics.csv`` and (once finished) ``summary.json`` that ``train.py`` wrote into its
run directory (a folder below ``results`` with a ``manifest.csv`` of its own, such as
``results/campaign``, is another set of results: left out, drawn by naming it), plus
``manifest.csv`` (per run: folder, command, commit, machine, wall
time; :data:`~neural_homeostat.experiments.analysis.results.MANIFEST_COLUMNS`) and
``random_policy.csv`` (the random policy's episodes, written by
``experiments.random_policy out=...``). Both are optional: without the manifest the
command warns, without the random policy there is no reference line and no verdict.

Writes into ``out`` (default ``<results>/figures``), per task (``trp``, ``thermal``;
a non-default climate is appended, e.g. ``thermal-sunny``):

- ``<task>_iterations.png``: the average length of the test episodes
  (``eval/length_mean``) and of the training episodes, and the cumulative deaths, per
  iteration per reward: a thin line per seed, a thick mean over seeds, and the random
  policy's mean length as a dashed line (the paper's Fig. 3 and 5, top);
- ``<task>_frames.png``: the same against frames (environment steps);
- ``<task>_hours.png``: the same against training hours (each iteration's collection
  and update seconds from ``metrics.csv``, summed; the test runs left out), so that
  recipes of different cost compare at the same wall time;

and into ``table`` (default ``<results>``) the results table (:mod:`.analysis.table`):
``table.md`` (for the README), ``table.csv`` (the same rows at full precision) and
``table_runs.csv`` (each run at its final evaluation, with its manifest entry).

Run on unchanged inputs it writes the same bytes, and leaves ``command.json`` (whose
wall time would differ) as it was: a git tree with committed figures stays clean.
"""

from __future__ import annotations

import dataclasses
import os
import sys
from pathlib import Path
from typing import Any, Optional, Sequence

import pandas as pd

from neural_homeostat.cli import parse_args, run_main
from neural_homeostat.experiments import common
from neural_homeostat.experiments.analysis import plots, results, table
from neural_homeostat.runs.read import FRAMES, HOURS, Run, curves, read_runs

FIGURES_FOLDER = "figures"
FIGURE_NAMES = {"iteration": "iterations", FRAMES: "frames", HOURS: "hours"}
"""The figure of each x axis: ``<task>_<name>.png``."""


@dataclasses.dataclass
class FiguresConfig:
    """Figures and results table of the committed training runs."""

    results: str = "results"
    """The folder of runs, with manifest.csv and random_policy.csv."""
    out: Optional[str] = None
    """Where the PNGs go (default: <results>/figures)."""
    table: Optional[str] = None
    """Where table.md, table.csv and table_runs.csv go (default: <results>)."""
    random_policy: Optional[str] = None
    """The random policy's episodes (default: <results>/random_policy.csv)."""


def _check_writable(path: Path, what: str) -> None:
    """Raises a one-line ``ValueError`` unless ``path`` is, or can become, a folder
    this process may write into."""
    if path.exists() and not path.is_dir():
        raise ValueError(f"{what} {path} is not a folder")
    existing = path
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir() or not os.access(existing, os.W_OK | os.X_OK):
        raise ValueError(f"cannot write {what} into {path}")


def _nested_results(run: Path, root: Path) -> bool:
    """Whether ``run`` lies in a results folder of its own below ``root``: a folder
    with its own ``manifest.csv`` (e.g. ``results/campaign``), drawn by naming it."""
    return any((folder / results.MANIFEST_FILE).is_file()
               for folder in run.parents if folder != root and root in folder.parents)


def _manifest_warnings(manifest: pd.DataFrame | None, folders: Sequence[str],
                       path: Path) -> list[str]:
    if manifest is None:
        return [f"no {path}: the runs' commands, commits and machines are unrecorded"]
    listed = [str(Path(v)) for v in manifest["run"]]
    warnings = [f"run {f} is not in {path}" for f in folders if f not in listed]
    warnings += [f"{path} names {f}, which holds no usable run" for f in listed
                 if f not in folders]
    return warnings


def _per_run(runs: Sequence[Run], root: Path,
             manifest: pd.DataFrame | None) -> pd.DataFrame:
    rows = pd.DataFrame([table.final_evaluation(r, root) for r in runs])
    if manifest is None:
        return rows
    entries = manifest.assign(run=[str(Path(v)) for v in manifest["run"]])
    return rows.merge(entries.drop_duplicates("run", keep="last"), on="run", how="left")


def _episodes_per_eval(runs: Sequence[Run]) -> str:
    counts = sorted({r.eval_episodes for r in runs if r.eval_episodes is not None})
    if not counts:
        return "test episodes"
    spread = str(counts[0]) if len(counts) == 1 else f"{counts[0]}–{counts[-1]}"
    return f"{spread} test episodes"


def _draw(runs: Sequence[Run], random_episodes: pd.DataFrame | None,
          out: Path) -> list[Path]:
    """The figures of every task; returns their paths."""
    paths = []
    for task in sorted({r.task_label for r in runs}):
        of_task = [r for r in runs if r.task_label == task]
        head = of_task[0]
        reference = table.random_reference(random_episodes, head.task, head.climate)
        data = curves(of_task, group_by_task=False)
        rewards = ", ".join(sorted({r.reward for r in of_task}))
        title = f"{task}: {len(of_task)} run{'s' if len(of_task) > 1 else ''} ({rewards})"
        axes = ["iteration"] + [x for x in (FRAMES, HOURS) if data[x].notna().any()]
        for x in axes:
            figure = plots.training_figure(data, x=x, reference=reference.mean,
                                           title=title)
            name = FIGURE_NAMES[x]
            paths.append(plots.save(figure, out / f"{task}_{name}.png"))
    return paths


def _contents(paths: Sequence[Path]) -> dict[Path, bytes]:
    return {p: p.read_bytes() for p in paths if p.is_file()}


def figures(cfg: FiguresConfig) -> dict[str, Any]:
    """Reads ``cfg.results``, draws the figures and writes the tables.

    Returns ``figures`` (paths), ``tables`` (paths), ``table`` and ``runs`` (the
    DataFrames written), ``skipped`` (run folders left out, and why) and ``warnings``.

    Raises:
      FileNotFoundError: no ``results`` folder.
      ValueError: no usable run, an unreadable manifest or random-policy file, or an
        output folder that cannot be written; nothing is written then.
    """
    clock = common.Stopwatch()
    root = Path(cfg.results)
    if not root.is_dir():
        raise FileNotFoundError(f"no results folder {root}")
    out = Path(cfg.out) if cfg.out else root / FIGURES_FOLDER
    table_dir = Path(cfg.table) if cfg.table else root
    manifest_path = root / results.MANIFEST_FILE
    random_path = (Path(cfg.random_policy) if cfg.random_policy
                   else root / results.RANDOM_POLICY_FILE)
    manifest = (results.load_manifest(manifest_path) if manifest_path.is_file()
                else None)
    if cfg.random_policy and not random_path.is_file():
        raise FileNotFoundError(f"no random-policy file {random_path}")
    random_episodes = (results.load_random_policy(random_path) if random_path.is_file()
                       else None)
    runs, skipped = read_runs(root)
    runs = [r for r in runs if not _nested_results(r.path, root)]
    skipped = [s for s in skipped if not _nested_results(Path(s["run"]), root)]
    if not runs:
        reasons = "; ".join(f"{s['run']}: {s['reason']}" for s in skipped)
        raise ValueError(f"no usable run in {root}"
                         + (f" ({reasons})" if reasons else ""))
    _check_writable(out, "out")
    _check_writable(table_dir, "table")

    warnings = _manifest_warnings(manifest, [str(r.path.relative_to(root)) for r in runs],
                                  manifest_path)
    if random_episodes is None:
        warnings.append(f"no {random_path}: no random-policy reference")
    per_run = _per_run(runs, root, manifest)
    summary = table.results_table(runs, random_episodes, per_run)
    common.prepare_out(out)
    common.prepare_out(table_dir)
    written = [table_dir / results.TABLE_MD, table_dir / results.TABLE_CSV,
               table_dir / results.TABLE_RUNS_CSV]
    before = _contents([*out.glob("*.png"), *written])
    drawn = _draw(runs, random_episodes, out)
    written[0].write_text(table.markdown_document(summary, per_run,
                                                  _episodes_per_eval(runs)))
    summary.to_csv(written[1], index=False)
    per_run.to_csv(written[2], index=False)
    unchanged = _contents([*drawn, *written]) == {p: before.get(p) for p in
                                                   [*drawn, *written]}
    common.write_command(out, "figures", cfg, clock.seconds, keep_unchanged=unchanged,
                         runs_used=len(runs), runs_skipped=len(skipped))
    return {"figures": drawn, "tables": written, "table": summary, "runs": per_run,
            "skipped": skipped, "warnings": warnings}


def main(argv: Sequence[str]) -> None:
    cfg = parse_args(FiguresConfig, argv)
    done = figures(cfg)
    for warning in done["warnings"]:
        print(f"warning: {warning}", file=sys.stderr)
    print(f"{len(done['runs'])} run(s) used, {len(done['skipped'])} skipped")
    for s in done["skipped"]:
        print(f"  skipped {s['run']}: {s['reason']}")
    print(table.to_markdown(done["table"]), end="")
    for path in done["figures"]:
        print(f"figure: {path}")
    for path in done["tables"]:
        print(f"table: {path}")


if __name__ == "__main__":
    sys.exit(run_main(main))
