"""The recipe ladder (issue 29): each rung's test lengths and meals against frames and
against training hours, and whether its update moves the policy.

    python -m neural_homeostat.experiments.ladder runs=inprogress/ladder out=inprogress/ladder

``runs`` is a folder of rung runs, one folder each, named ``<rung>_<task>_<reward>_s<seed>``
(``b_trp_shaped_s1000``: rung b, TRP shaped, seed 1000), as ``train.py`` wrote them or
as ``neural_homeostat.runs.snapshot`` copied them. Writes into ``out``:

- ``ladder.csv``: per run and test run (``eval.interval``), the frames, the training
  hours so far (collection and update, test runs left out: they measure, they do not
  train), the mean test length and the meals per test episode;
- ``ladder_runs.csv``: per run, its latest test length and meals, the frames and hours,
  the standard error of its final test (``summary.json``'s episodes), the share of
  iterations of its last two thirds whose whole-update KL (``update/kl``) lies in
  ``[0.005, 0.03]`` (empty for runs logged before that column), and its final test
  length against the ``reference`` rung's run of the same task, reward and seed:
  ``ratio_same_frames`` (to the reference's test at the same frames) and
  ``ratio_same_hours`` (to the reference's curve, interpolated linearly at this run's
  training hours; empty beyond the reference's range) and ``z_same_frames`` (the
  difference of the two final tests in standard errors);
- ``ladder_seeds.csv``: per rung, task and reward, over its runs tested as far as
  its furthest (an unfinished run is left out until it gets there): the frames of
  those tests, its seeds and the mean, lowest and highest test length over them, and,
  over the seeds the ``reference`` rung also ran to those frames, the ratio of the two
  means (``ratio_of_means``) and the lowest and highest per-seed
  ``ratio_same_frames``: one seed's run on this task can be 2 x another's with the
  same recipe, so a rung's gain is read over seeds;
- ``ladder.png``: test length and meals against frames and against hours, a line per
  run of the tuning ``seed`` (the ladder proper: one seed a rung; the other seeds are
  read in ``ladder_seeds.png``), the reference in black;
- ``ladder_seeds.png``: each run's latest test length, a column per rung run on more
  than one seed (and the reference), a marker per seed.
"""

from __future__ import annotations

import dataclasses
import math
import re
import sys
from pathlib import Path
from typing import Optional, Sequence

import numpy as np
import pandas as pd

from neural_homeostat.cli import UsageError, parse_args, run_main
from neural_homeostat.runs.layout import SUMMARY_FILE
from neural_homeostat.runs.read import find_run_dirs, read_metrics, training_hours

NAME = re.compile(r"^(?P<rung>[a-z0-9]+)_(?P<task>[a-z0-9]+)_(?P<reward>[a-z]+)_s(?P<seed>\d+)$")
"""A rung run's folder name."""

KL_BAND = (0.005, 0.03)
"""The whole-update KL of a healthy update (issue 29's target)."""


@dataclasses.dataclass
class LadderConfig:
    """Curves and table of the recipe ladder's runs."""

    runs: str = "inprogress/ladder"
    """The folder of rung runs (``<rung>_<task>_<reward>_s<seed>``)."""
    out: Optional[str] = None
    """Where ladder.csv, ladder_runs.csv and ladder.png go (default: ``runs``)."""
    reference: str = "a"
    """The rung every run is compared with (issue 29: rung a, ``experiment=fast_v1``,
    ``experiment=fast`` until 2026-12-22)."""
    seed: int = 1000
    """The tuning seed: ``ladder.png`` draws the runs of this seed (issue 29: 1000)."""


def _meals(metrics: pd.DataFrame) -> pd.Series:
    eaten = [c for c in metrics.columns if c.startswith("eval/eaten_") and c.endswith("_mean")]
    return metrics[eaten].sum(axis=1)


def kl_share(metrics: pd.DataFrame) -> float:
    """The share of the last two thirds of the iterations with ``update/kl`` in
    :data:`KL_BAND`; NaN without that column."""
    if "update/kl" not in metrics.columns:
        return math.nan
    tail = metrics["update/kl"].iloc[len(metrics) // 3:].dropna()
    if tail.empty:
        return math.nan
    return float(tail.between(*KL_BAND).mean())


def final_se(path: Path) -> float:
    """The standard error of the mean test length of the run's final test
    (``summary.json``'s episodes); NaN without them."""
    import json
    try:
        episodes = json.loads((path / SUMMARY_FILE).read_text()).get("episodes") or []
    except (OSError, ValueError):
        return math.nan
    lengths = [float(e["length"]) for e in episodes if "length" in e]
    if len(lengths) < 2:
        return math.nan
    return float(pd.Series(lengths).std(ddof=1) / math.sqrt(len(lengths)))


def compare(points: pd.DataFrame, runs: pd.DataFrame, reference: str) -> pd.DataFrame:
    """``runs`` with ``ratio_same_frames``, ``ratio_same_hours`` and ``z_same_frames``:
    each run's final test against the ``reference`` rung's run of its task, reward and
    seed (NaN where there is none, or where the reference has no test at those frames
    or does not reach those hours)."""
    runs = runs.copy()
    for col in ("ratio_same_frames", "ratio_same_hours", "z_same_frames"):
        runs[col] = math.nan
    if points.empty:
        return runs
    for i, run in runs.iterrows():
        ref = runs[(runs.rung == reference) & (runs.task == run.task)
                   & (runs.reward == run.reward) & (runs.seed == run.seed)]
        if ref.empty or math.isnan(run.latest_test_length):
            continue
        ref = ref.iloc[0]
        curve = points[points.run == ref.run].sort_values("hours")
        own = points[points.run == run.run]
        at = curve[curve.frames == own.frames.iloc[-1]]
        if not at.empty:
            runs.at[i, "ratio_same_frames"] = run.latest_test_length / at.test_length.iloc[-1]
            if own.frames.iloc[-1] == ref.frames:
                spread = math.hypot(run.final_se, ref.final_se)
                runs.at[i, "z_same_frames"] = ((run.latest_test_length - ref.latest_test_length)
                                               / spread if spread > 0 else math.nan)
        hours = own.hours.iloc[-1]
        if curve.hours.iloc[0] <= hours <= curve.hours.iloc[-1]:
            length = float(np.interp(hours, curve.hours, curve.test_length))
            runs.at[i, "ratio_same_hours"] = run.latest_test_length / length
    return runs


def furthest_tests(runs: pd.DataFrame) -> pd.DataFrame:
    """The runs of ``runs`` whose latest test is at the furthest frames a run of their
    rung, task and reward was tested at: a rung's seeds are read at the same frames, so
    a run not yet as far (one carried over unfinished) is left out until it is."""
    tested = runs[runs.latest_test_length.notna()]
    furthest = tested.groupby(["rung", "task", "reward"]).latest_test_frames.transform("max")
    return tested[tested.latest_test_frames == furthest]


def seeds(runs: pd.DataFrame, reference: str) -> pd.DataFrame:
    """Per rung, task and reward of ``runs`` (as :func:`compare` returns them), over the
    runs :func:`furthest_tests` keeps: the frames of their tests, their seeds, the
    mean, lowest and highest test length over them, and against the ``reference``
    rung's tests at the same frames, over the seeds both ran: the ratio of the two mean
    test lengths and the range of the per-seed ``ratio_same_frames`` (NaN without a
    shared seed)."""
    rows = []
    kept = furthest_tests(runs)
    for (rung, task, reward), tested in kept.groupby(["rung", "task", "reward"], sort=False):
        frames = int(tested.latest_test_frames.iloc[0])
        ref = kept[(kept.rung == reference) & (kept.task == task) & (kept.reward == reward)
                   & (kept.latest_test_frames == frames)].set_index("seed")
        shared = tested[tested.seed.isin(ref.index)
                        & tested.ratio_same_frames.notna()].set_index("seed")
        row = {"rung": rung, "task": task, "reward": reward, "frames": frames,
               "seeds": " ".join(str(seed) for seed in sorted(tested.seed, key=int)),
               "n_seeds": len(tested),
               "mean_test_length": tested.latest_test_length.mean(),
               "min_test_length": tested.latest_test_length.min(),
               "max_test_length": tested.latest_test_length.max(),
               "shared_seeds": len(shared), "ratio_of_means": math.nan,
               "min_ratio_same_frames": math.nan, "max_ratio_same_frames": math.nan}
        if len(shared):
            row["ratio_of_means"] = (shared.latest_test_length.mean()
                                     / ref.loc[shared.index, "latest_test_length"].mean())
            row["min_ratio_same_frames"] = shared.ratio_same_frames.min()
            row["max_ratio_same_frames"] = shared.ratio_same_frames.max()
        rows.append(row)
    return pd.DataFrame(rows)


def read_ladder(folder: Path) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(per test run rows, per run rows) of the rung runs under ``folder``."""
    points, runs = [], []
    for path in find_run_dirs(folder):
        match = NAME.match(path.name)
        if match is None:
            continue
        metrics = read_metrics(path / "metrics.csv")
        if metrics.empty:
            continue
        hours = training_hours(metrics)
        tested = metrics["eval/length_mean"].notna()
        meals = _meals(metrics)
        name = dict(match.groupdict(), run=path.name)
        for i in metrics.index[tested]:
            points.append({**name, "frames": int(metrics.at[i, "frames"]),
                           "hours": float(hours[i]),
                           "test_length": float(metrics.at[i, "eval/length_mean"]),
                           "meals": float(meals.at[i])})
        last = metrics.index[tested][-1] if tested.any() else None
        runs.append({**name, "iterations": int(metrics["iteration"].iloc[-1]),
                     "frames": int(metrics["frames"].iloc[-1]),
                     "hours": float(hours.iloc[-1]),
                     "latest_test_frames": (math.nan if last is None else
                                            int(metrics.at[last, "frames"])),
                     "latest_test_length": (math.nan if last is None else
                                            float(metrics.at[last, "eval/length_mean"])),
                     "latest_meals": math.nan if last is None else float(meals.at[last]),
                     "final_se": final_se(path),
                     "kl_in_band_last_two_thirds": kl_share(metrics)})
    return pd.DataFrame(points), pd.DataFrame(runs)


def draw(points: pd.DataFrame, path: Path, seed: int, reference: str) -> list[str]:
    """``ladder.png``: the curves of the runs of the tuning ``seed``, a colour and
    marker per rung (the reference in black), a line style per reward; the runs drawn
    (none: no figure)."""
    if points.empty:  # no run has a test yet
        return []
    points = points[points.seed == str(seed)]
    if points.empty:
        return []
    from matplotlib import colormaps
    from matplotlib.figure import Figure

    from neural_homeostat.experiments.analysis.plots import REWARD_STYLES, save
    fig = Figure(figsize=(13, 7))
    axes = fig.subplots(2, 2, sharey="row")
    rungs = sorted(points.rung.unique())
    colours, markers = colormaps["tab20"], "osD^v"
    drawn = []
    for run, group in points.groupby("run"):
        first = group.iloc[0]
        k = rungs.index(first.rung)
        look = dict(color="k" if first.rung == reference else colours(k % 20),
                    linewidth=2.5 if first.rung == reference else 1.2,
                    linestyle=REWARD_STYLES.get(first.reward, ("-",))[0],
                    marker=markers[(k // 20) % len(markers)],
                    label=f"{first.rung} {first.reward}")
        for col, x in enumerate(("frames", "hours")):
            for row, y in enumerate(("test_length", "meals")):
                axes[row, col].plot(group[x], group[y], **look)
        drawn.append(run)
    for col, label in enumerate(("frames (environment steps)",
                                 "training hours (collection + update)")):
        axes[1, col].set_xlabel(label)
    axes[0, 0].set_ylabel("mean test length (control steps)")
    axes[1, 0].set_ylabel("meals per test episode")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="center right", fontsize=8, ncol=1 + len(labels) // 26,
               title=f"rung, reward (seed {seed})", title_fontsize=8)
    fig.suptitle(f"Recipe ladder (issue 29), seed {seed}: a line per rung run; "
                 f"black: rung {reference}; dashed: homeo")
    fig.tight_layout(rect=(0, 0, 0.84, 1))
    save(fig, path, dpi=100)
    return drawn


def draw_seeds(runs: pd.DataFrame, reference: str, path: Path) -> bool:
    """``ladder_seeds.png``: the latest test length of every run of a rung run on more
    than one seed, and of the reference, a column per rung (task and reward) and a
    marker per seed, over the runs :func:`furthest_tests` keeps; False (nothing
    drawn) when no rung has two seeds."""
    tested = furthest_tests(runs)
    counts = tested.groupby(["rung", "task", "reward"]).seed.nunique()
    keep = [key for key, n in counts.items() if n > 1]
    if not keep:
        return False
    keep += [key for key in counts.index if key[0] == reference and key not in keep
             and any(key[1:] == k[1:] for k in keep)]
    from matplotlib.figure import Figure

    from neural_homeostat.experiments.analysis.plots import save
    keep.sort(key=lambda key: (key[1], key[2], key[0] != reference, key[0]))
    all_seeds = sorted(tested.seed.unique(), key=int)
    markers = "osD^v<>pPX*h"
    fig = Figure(figsize=(1.2 * len(keep) + 3, 4.5))
    ax = fig.subplots()
    for x, (rung, task, reward) in enumerate(keep):
        group = tested[(tested.rung == rung) & (tested.task == task)
                       & (tested.reward == reward)]
        ax.hlines(group.latest_test_length.mean(), x - 0.3, x + 0.3, color="k")
        for _, run in group.iterrows():
            seed = all_seeds.index(run.seed)
            ax.plot(x, run.latest_test_length, linestyle="none",
                    marker=markers[seed % len(markers)], color=f"C{seed % 10}",
                    label=f"seed {run.seed}")
    handles, labels = ax.get_legend_handles_labels()
    unique = dict(sorted(zip(labels, handles), key=lambda item: int(item[0].split()[-1])))
    ax.legend(unique.values(), unique.keys(), fontsize=8)
    ax.set_xticks(range(len(keep)), [f"{r}\n{t} {w}" for r, t, w in keep])
    ax.set_ylabel("latest test length (control steps)")
    ax.set_title("Recipe ladder over seeds: a marker per run, a bar at the mean")
    fig.tight_layout()
    save(fig, path, dpi=100)
    return True


def main(argv: Sequence[str]) -> None:
    cfg = parse_args(LadderConfig, argv)
    folder = Path(cfg.runs)
    if not folder.is_dir():
        raise UsageError(f"runs={cfg.runs} is not a folder")
    points, runs = read_ladder(folder)
    if runs.empty:
        raise UsageError(f"no rung runs (<rung>_<task>_<reward>_s<seed>) under {cfg.runs}")
    runs = compare(points, runs, cfg.reference)
    out = Path(cfg.out or cfg.runs)
    out.mkdir(parents=True, exist_ok=True)
    points.to_csv(out / "ladder.csv", index=False)
    runs.to_csv(out / "ladder_runs.csv", index=False)
    by_seed = seeds(runs, cfg.reference)
    by_seed.to_csv(out / "ladder_seeds.csv", index=False)
    written = [out / "ladder.csv", out / "ladder_runs.csv", out / "ladder_seeds.csv"]
    if draw(points, out / "ladder.png", cfg.seed, cfg.reference):
        written.append(out / "ladder.png")
    if draw_seeds(runs, cfg.reference, out / "ladder_seeds.png"):
        written.append(out / "ladder_seeds.png")
    print(runs.to_string(index=False))
    print(by_seed[by_seed.n_seeds > 1].to_string(index=False))
    print("wrote " + ", ".join(str(path) for path in written))


if __name__ == "__main__":
    sys.exit(run_main(main))
