"""The results table: per task and reward, how long the trained agents live.

Every number comes from the run directories (:mod:`..runs`) and the random policy's
episodes (``random_policy.csv``):

- Each run enters at its **final evaluation**, the last iteration of ``metrics.csv``
  with an ``eval/length_mean`` (for a finished run, its last iteration). Frames,
  test length (``eval/length_mean``, ``eval/length_min``, ``eval/length_max``) and
  cumulative deaths (``train/deaths_cumulative``) are read from that row; a run not
  evaluated yet is left out of the table.
- The spread over test episodes is the sample standard deviation s of the lengths of
  every test episode of those final evaluations, pooled over the seeds (n episodes):
  from ``summary.json``'s ``episodes``. A run without ``summary.json`` (still running,
  or not copied) enters with its mean, its ``eval.episodes`` and, for its own spread,
  the largest standard deviation its ``eval/length_min`` and ``eval/length_max`` allow,
  (max - min) / 2 * sqrt(k / (k - 1)) for k episodes, so that the verdict below can
  only be more cautious.
- The **first test length** is the mean test length of each run's first evaluation
  (mean over seeds), beside the final one: a run that beats the random policy from its
  first evaluation on (a property of the untrained Beta policy, whose actions are
  smaller than the uniform policy's) has not learnt that by training.
- **learnt?** compares the final test length L (mean over seeds) with the random
  policy's mean length R: with SE = sqrt(s²/n + s_r²/n_r) (s, n: the pooled standard
  deviation and number of test episodes; s_r, n_r: the same over the random policy's
  episodes), ``yes`` when L - R > 2 SE, ``no (shorter)`` when L - R < -2 SE, ``no``
  otherwise, and ``?`` when SE is unknown (fewer than two episodes on either side).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import pandas as pd

from neural_homeostat.runs.read import DEATHS, FRAMES, LENGTH_COLUMNS, Run

LEARNT_Z = 2.0
"""Standard errors by which the final test length must beat the random policy's."""
PAPER_RESULTS = {
    ("trp", "shaped"): "best (Fig. 3)",
    ("trp", "homeo"): "improves (Fig. 3)",
    ("trp", "biased"): "improves (Fig. 3)",
    ("trp", "cartpole"): "fails (Fig. 3)",
    ("thermal", "shaped"): "survives (Fig. 5)",
    ("thermal", "biased"): "survives (Fig. 5)",
    ("thermal", "homeo"): "not among the survivors (Fig. 5)",
    ("thermal", "cartpole"): "not among the survivors (Fig. 5)",
}
"""The paper's qualitative result per (task, reward)."""
TASK_ORDER = ("trp", "thermal")
REWARD_ORDER = ("shaped", "homeo", "biased", "cartpole", "food")
EVAL_MIN, EVAL_MAX = "eval/length_min", "eval/length_max"


@dataclasses.dataclass
class Reference:
    """The random policy's episode lengths on one task, in control steps."""

    mean: float = math.nan
    std: float = math.nan
    """Sample standard deviation (NaN for fewer than two episodes)."""
    n: int = 0


def random_reference(episodes: pd.DataFrame | None, task: str, climate: str
                     ) -> Reference:
    """The random policy's episodes (``random_policy.csv``) of ``task`` in ``climate``."""
    if episodes is None:
        return Reference()
    steps = episodes.loc[(episodes["task"] == task) & (episodes["climate"] == climate),
                         "steps"].dropna().to_numpy(dtype=float)
    if not len(steps):
        return Reference()
    return Reference(mean=float(steps.mean()),
                     std=float(steps.std(ddof=1)) if len(steps) > 1 else math.nan,
                     n=len(steps))


def _value(row: pd.Series, column: str) -> float:
    return float(row[column]) if column in row.index else math.nan


def final_evaluation(run: Run, root: Path | None = None) -> dict[str, Any]:
    """One row of ``table_runs.csv``: the run at its final evaluation (NaN: none yet).

    ``test_episode_lengths`` holds the final evaluation's test-episode lengths from
    ``summary.json`` (space-separated; empty without a summary of that iteration);
    ``test_episodes`` and ``test_length_std`` their number and sample standard
    deviation, or without them ``eval.episodes`` and the bound on the standard
    deviation that the minimum and maximum give (``test_length_std_is_bound``).
    """
    folder = run.path.relative_to(root) if root is not None else run.path
    row: dict[str, Any] = {
        "run": str(folder), "task": run.task_label, "reward": run.reward,
        "seed": run.seed, "status": run.status, "finished": run.finished,
        "eval_iteration": math.nan, "frames": math.nan, "test_length_mean": math.nan,
        "first_eval_iteration": math.nan, "first_test_length_mean": math.nan,
        "test_length_min": math.nan, "test_length_max": math.nan,
        "deaths_cumulative": math.nan, "test_episodes": math.nan,
        "test_length_std": math.nan, "test_length_std_is_bound": False,
        "test_episode_lengths": ""}
    column = LENGTH_COLUMNS["eval"]
    if column not in run.metrics.columns:
        return row
    evaluated = run.metrics.dropna(subset=[column])
    if evaluated.empty:
        return row
    last, first = evaluated.iloc[-1], evaluated.iloc[0]
    iteration = int(last["iteration"])
    row.update(first_eval_iteration=int(first["iteration"]),
               first_test_length_mean=float(first[column]),
               eval_iteration=iteration, frames=_value(last, FRAMES),
               test_length_mean=float(last[column]),
               test_length_min=_value(last, EVAL_MIN),
               test_length_max=_value(last, EVAL_MAX),
               deaths_cumulative=_value(last, DEATHS))
    summary = run.summary()
    lengths = []
    if summary is not None and summary.get("iteration") == iteration:
        lengths = [int(e["length"]) for e in summary.get("episodes", [])]
    if lengths:
        row.update(test_episode_lengths=" ".join(str(v) for v in lengths),
                   test_episodes=len(lengths),
                   test_length_std=(float(np.std(lengths, ddof=1)) if len(lengths) > 1
                                    else math.nan))
    elif run.eval_episodes is not None:
        k = run.eval_episodes
        half_range = (row["test_length_max"] - row["test_length_min"]) / 2
        row.update(test_episodes=k, test_length_std_is_bound=True,
                   test_length_std=half_range * math.sqrt(k / (k - 1)) if k > 1
                   else math.nan)
    return row


def pooled_std(n: Sequence[float], mean: Sequence[float], std: Sequence[float]
               ) -> float:
    """Sample standard deviation of the union of groups of ``n`` values each with
    ``mean`` and sample standard deviation ``std`` (NaN for fewer than two values)."""
    n, mean, std = (np.asarray(v, dtype=float) for v in (n, mean, std))
    total = n.sum()
    if total < 2:
        return math.nan
    grand = (n * mean).sum() / total
    within = np.where(n > 1, (n - 1) * np.nan_to_num(std) ** 2, 0.0).sum()
    between = (n * (mean - grand) ** 2).sum()
    return float(math.sqrt((within + between) / (total - 1)))


def learnt(difference: float, standard_error: float) -> str:
    """The table's verdict on ``L - R`` (control steps) given its standard error."""
    if not (math.isfinite(difference) and math.isfinite(standard_error)):
        return "?"
    if difference > LEARNT_Z * standard_error:
        return "yes"
    if difference < -LEARNT_Z * standard_error:
        return "no (shorter)"
    return "no"


def _order(values: Sequence[str], first: Sequence[str]) -> list[str]:
    return sorted(set(values), key=lambda v: (first.index(v) if v in first
                                              else len(first), v))


def results_table(runs: Sequence[Run], random_episodes: pd.DataFrame | None,
                  per_run: pd.DataFrame | None = None) -> pd.DataFrame:
    """One row per (task, reward) over the runs' final evaluations.

    ``per_run`` is the :func:`final_evaluation` table of ``runs`` (computed when None).
    """
    if per_run is None:
        per_run = pd.DataFrame([final_evaluation(r) for r in runs])
    base = {r.task_label: (r.task, r.climate) for r in runs}
    evaluated = per_run.dropna(subset=["eval_iteration"])
    rows = []
    for task in _order(evaluated["task"], TASK_ORDER):
        base_task, climate = base[task]
        ref = random_reference(random_episodes, base_task, climate)
        of_task = evaluated[evaluated["task"] == task]
        for reward in _order(of_task["reward"], REWARD_ORDER):
            g = of_task[of_task["reward"] == reward].sort_values("seed")
            spread = g.dropna(subset=["test_episodes"])
            spread = spread[(spread["test_episodes"] == 1)
                            | spread["test_length_std"].notna()]
            n = int(spread["test_episodes"].sum())
            std = pooled_std(spread["test_episodes"], spread["test_length_mean"],
                             spread["test_length_std"])
            mean = float(g["test_length_mean"].mean())
            difference = mean - ref.mean
            se = (math.sqrt(std ** 2 / n + ref.std ** 2 / ref.n)
                  if math.isfinite(std) and ref.n > 1 else math.nan)
            rows.append({
                "task": task, "reward": reward, "runs": len(g),
                "seeds": " ".join(str(s) for s in g["seed"]),
                "finished": int(g["finished"].sum()),
                "iteration_min": int(g["eval_iteration"].min()),
                "iteration_max": int(g["eval_iteration"].max()),
                "frames_min": g["frames"].min(), "frames_max": g["frames"].max(),
                "test_length_mean": mean,
                "first_iteration_min": int(g["first_eval_iteration"].min()),
                "first_iteration_max": int(g["first_eval_iteration"].max()),
                "first_test_length_mean": float(g["first_test_length_mean"].mean()),
                "test_length_seed_min": float(g["test_length_mean"].min()),
                "test_length_seed_max": float(g["test_length_mean"].max()),
                "test_episodes": n, "test_length_std": std,
                "test_spread_bounded_runs": int(
                    spread["test_length_std_is_bound"].astype(bool).sum()),
                "test_length_min": float(g["test_length_min"].min()),
                "test_length_max": float(g["test_length_max"].max()),
                "deaths_cumulative_mean": float(g["deaths_cumulative"].mean()),
                "deaths_cumulative_min": float(g["deaths_cumulative"].min()),
                "deaths_cumulative_max": float(g["deaths_cumulative"].max()),
                "random_length_mean": ref.mean, "random_length_std": ref.std,
                "random_episodes": ref.n, "difference": difference,
                "standard_error": se,
                "z": difference / se if math.isfinite(se) and se > 0 else math.nan,
                "learnt": learnt(difference, se),
                "paper": PAPER_RESULTS.get((base_task, reward), "-")})
    return pd.DataFrame(rows)


# ----------------------------------------------------------------------- markdown
def _num(value: float) -> str:
    """A number as the table prints it: thousands separated, one decimal unless whole."""
    if value is None or not math.isfinite(float(value)):
        return "-"
    value = float(value)
    return f"{value:,.0f}" if value.is_integer() else f"{value:,.1f}"


def _span(low: float, high: float) -> str:
    return _num(low) if _num(low) == _num(high) else f"{_num(low)}–{_num(high)}"


HEADER = ("task", "reward", "runs (seeds)", "finished", "iterations", "frames",
          "final test length, mean over seeds", "range over seeds",
          "first test length (iteration)",
          "test episodes: n, std", "min–max over test episodes",
          "cumulative deaths, mean (range)", "random policy: mean ± std (n)",
          "(L − R) / SE", "learnt?", "paper")
"""Columns of ``table.md``."""


def to_markdown(table: pd.DataFrame) -> str:
    """``table.md``'s table: one line per (task, reward), numbers as in ``table.csv``."""
    lines = ["| " + " | ".join(HEADER) + " |", "|" + "---|" * len(HEADER)]
    for _, r in table.iterrows():
        cells = [
            r["task"], r["reward"], f"{r['runs']} ({r['seeds'].replace(' ', ', ')})",
            f"{r['finished']} of {r['runs']}",
            _span(r["iteration_min"], r["iteration_max"]),
            _span(r["frames_min"], r["frames_max"]), _num(r["test_length_mean"]),
            _span(r["test_length_seed_min"], r["test_length_seed_max"]),
            f"{_num(r['first_test_length_mean'])} "
            f"({_span(r['first_iteration_min'], r['first_iteration_max'])})",
            f"{r['test_episodes']}, {_num(r['test_length_std'])}"
            + ("*" if r["test_spread_bounded_runs"] else ""),
            _span(r["test_length_min"], r["test_length_max"]),
            f"{_num(r['deaths_cumulative_mean'])} "
            f"({_span(r['deaths_cumulative_min'], r['deaths_cumulative_max'])})",
            (f"{_num(r['random_length_mean'])} ± {_num(r['random_length_std'])} "
             f"({r['random_episodes']})" if r["random_episodes"] else "-"),
            f"{r['z']:+.1f}" if math.isfinite(r["z"]) else "-", r["learnt"], r["paper"]]
        lines.append("| " + " | ".join(str(c) for c in cells) + " |")
    return "\n".join(lines) + "\n"


NOTES = """\
Episode lengths in control steps (20 per second). Each run enters at its final
evaluation (the last iteration with test runs: {episodes} with stochastic actions);
range over seeds: the lowest and highest seed's mean. First test length: the mean at
each run's first evaluation (its iteration), mean over seeds: what training added is
the final length against this one, not against the random policy (the untrained Beta
policy's actions are smaller than uniform ones). Test episodes: the number and the
standard deviation of the lengths of every test episode of those evaluations, pooled
over seeds, from `summary.json`; * marks a row with a run that has none (still
running): its spread is taken as the largest its min and max allow. Min–max from
`metrics.csv`. Cumulative deaths: `train/deaths_cumulative` at that iteration.
learnt?: `yes` when L − R > 2 SE, L the final test length, R the random policy's mean
length, SE = sqrt(s²/n + s_r²/n_r) from the standard deviations and counts of the test
episodes and of the random policy's episodes; `no (shorter)` when L − R < −2 SE; `no`
otherwise; `?` without the spreads. Paper: the qualitative result of Fig. 3 (TRP) and
Fig. 5 (thermal).
"""


def markdown_document(table: pd.DataFrame, per_run: pd.DataFrame,
                      episodes_per_eval: str) -> str:
    """``table.md``: the table, how to read it, and the runs it leaves out or that are
    still short of their iterations."""
    notes = [NOTES.format(episodes=episodes_per_eval)]
    short = per_run[~per_run["finished"].astype(bool)]
    if len(short):
        notes.append("\nRuns short of their iterations:\n\n")
    for _, r in short.iterrows():
        where = ("not evaluated yet, not in the table"
                 if not math.isfinite(r["eval_iteration"])
                 else f"in the table at iteration {int(r['eval_iteration'])}")
        notes.append(f"- `{r['run']}`: {r['status']}, {where}.\n")
    return to_markdown(table) + "\n" + "".join(notes)


__all__ = ["HEADER", "LEARNT_Z", "PAPER_RESULTS", "Reference", "final_evaluation",
           "learnt", "markdown_document", "pooled_std", "random_reference",
           "results_table", "to_markdown"]
