"""Reading back what the experiment commands wrote (no simulator, no torch needed).

Every command writes its data into its ``out`` folder; the functions here read a
folder back into plain arrays and DataFrames, which is what
:mod:`neural_homeostat.experiments.analysis.plots` draws and what the notebooks show.
They are light to import, so a notebook starts in a second or two.

=========================  ===========================================================
command                    files (besides ``command.json`` and the figure)
=========================  ===========================================================
``evaluate``               ``eval.json``, ``episodes.csv``, ``stats.csv``
``sweep_report``           ``curves.csv``, ``runs.csv``, ``skipped.csv``, ``final.csv``
``trace``                  ``trace.npz``, ``meals.csv``
``clamping`` (TRP)         ``trp_clamping.npz``, ``trp_trials.csv``
``clamping`` (thermal)     ``thermal_clamping.npz``, ``thermal_clamping.csv``
``perturbation``           ``perturbation.npz``, ``perturbation.csv``
``random_policy out=FILE`` one row per episode (:data:`RANDOM_POLICY_COLUMNS`)
``figures``                ``table.md``, ``table.csv``, ``table_runs.csv``
``choice``                 the clamping files, and ``choice.json``
=========================  ===========================================================

The committed results (``results/`` at the repository root) also hold
``manifest.csv``, written by hand: one row per training run
(:data:`MANIFEST_COLUMNS`).
"""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import pandas as pd

EVAL_FILE, EPISODES_FILE, STATS_FILE = "eval.json", "episodes.csv", "stats.csv"
CURVES_FILE, RUNS_FILE, SKIPPED_FILE, FINAL_FILE = ("curves.csv", "runs.csv",
                                                    "skipped.csv", "final.csv")
TRACE_FILE, MEALS_FILE = "trace.npz", "meals.csv"
TRP_FILE, TRP_TRIALS_FILE = "trp_clamping.npz", "trp_trials.csv"
THERMAL_FILE, THERMAL_TABLE = "thermal_clamping.npz", "thermal_clamping.csv"
PERTURBATION_FILE, PERTURBATION_TABLE = "perturbation.npz", "perturbation.csv"
RANDOM_POLICY_FILE, MANIFEST_FILE = "random_policy.csv", "manifest.csv"
TABLE_MD, TABLE_CSV, TABLE_RUNS_CSV = "table.md", "table.csv", "table_runs.csv"

RANDOM_POLICY_COLUMNS = ("task", "climate", "weather", "seed", "episode", "steps",
                         "cause", "max_steps", "seconds")
"""``random_policy.csv``: per episode of a uniformly random policy, the task, the
configured climate (``-`` for TRP), the drawn weather, the command's seed, the
episode's index within its (task, climate), its length in control steps, how it ended
(``viability:<variable>``, ``physics`` or ``cap``), the cap in control steps and the
wall time spent in ``env.step`` in seconds."""
MANIFEST_COLUMNS = ("run", "command", "commit", "machine", "wall_time_s")
"""``manifest.csv``: per training run, its folder (relative to the results folder),
the command that trained it, the git commit it ran at, the machine (CPU, GPU) and the
training's wall time in seconds. More columns (e.g. ``notes``) are kept."""


def _npz(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise FileNotFoundError(f"no {path.name} in {path.parent}; run the command that "
                                f"writes it with out={path.parent}")
    with np.load(path) as f:
        return {k: f[k] for k in f.files}


def _csv(path: Path, **kwargs: Any) -> pd.DataFrame:
    if not path.is_file():
        raise FileNotFoundError(f"no {path.name} in {path.parent}; run the command that "
                                f"writes it with out={path.parent}")
    return pd.read_csv(path, **kwargs)


def _strings(values: np.ndarray) -> list[str]:
    return [str(v) for v in np.atleast_1d(values)]


def load_eval(folder: str | Path) -> dict[str, Any]:
    """``evaluate``: ``eval`` (the JSON: metrics and episodes), ``episodes`` and
    ``stats`` (DataFrames)."""
    folder = Path(folder)
    if not (folder / EVAL_FILE).is_file():
        raise FileNotFoundError(f"no {EVAL_FILE} in {folder}")
    return {"eval": json.loads((folder / EVAL_FILE).read_text()),
            "episodes": _csv(folder / EPISODES_FILE, index_col="episode"),
            "stats": _csv(folder / STATS_FILE, index_col="statistic")}


def load_sweep(folder: str | Path) -> dict[str, pd.DataFrame]:
    """``sweep_report``: the ``curves``, ``runs``, ``skipped`` and ``final`` tables."""
    folder = Path(folder)
    return {name: _csv(folder / file) for name, file in (
        ("curves", CURVES_FILE), ("runs", RUNS_FILE), ("skipped", SKIPPED_FILE),
        ("final", FINAL_FILE))}


def load_trace(folder: str | Path) -> dict[str, Any]:
    """``trace``: per-step arrays (time on axis 0) and ``meals`` (a DataFrame).

    Arrays: ``interoception`` (T, k) true state, ``observed`` (T, k), ``torso_xy``
    (T, 2) in metres, ``eaten`` (T, n_kinds), ``action`` (T, A) in [-1, 1],
    ``motor_rms``, ``reward``, ``done``, ``physics_error`` (T,), and for the thermal
    task ``temperature_celsius`` (T,) and ``temperature_range_celsius``.
    """
    folder = Path(folder)
    data = _npz(folder / TRACE_FILE)
    for key in ("task", "reward_name"):
        data[key] = str(data[key])
    data["kinds"] = _strings(data["kinds"])
    data["interoception_names"] = _strings(data["interoception_names"])
    data["meals"] = _csv(folder / MEALS_FILE)
    return data


def load_trp_clamping(folder: str | Path) -> dict[str, Any]:
    """``clamping`` on TRP agents: per-cell probabilities and ``trials``.

    Cell arrays index ``[..., red clamp, blue clamp]`` (rows red, columns blue):
    ``p_any`` (agents, G, G), ``p_kind`` (agents, kinds, G, G), ``count`` and their
    means over agents ``p_any_mean``, ``p_kind_mean``; ``grid`` holds the clamp values.
    """
    folder = Path(folder)
    data = _npz(folder / TRP_FILE)
    data["kinds"] = _strings(data["kinds"])
    data["agents"] = _strings(data["agents"])
    data["trials"] = _csv(folder / TRP_TRIALS_FILE)
    return data


def _load_conditions(path: Path) -> dict[str, Any]:
    data = _npz(path)
    data["labels"] = _strings(data["labels"])
    data["agents"] = _strings(data["agents"])
    return data


def load_thermal_clamping(folder: str | Path) -> dict[str, Any]:
    """``clamping`` on thermal agents: arrays ``(condition, run, step)``.

    ``temperature`` (true, normalised), ``temperature_celsius``,
    ``observed_temperature`` (what the policy read), ``nutrient``, ``motor_rms`` (NaN
    after a run's first death) and ``alive``; ``values`` (NaN: unclamped), ``labels``.
    """
    return _load_conditions(Path(folder) / THERMAL_FILE)


def load_perturbation(folder: str | Path) -> dict[str, Any]:
    """``perturbation``: the arrays of :func:`load_thermal_clamping` plus
    ``delta_celsius``, ``joules`` and ``at_step`` of each condition."""
    return _load_conditions(Path(folder) / PERTURBATION_FILE)


def _checked_csv(path: Path, required: tuple[str, ...], **kwargs: Any) -> pd.DataFrame:
    try:
        frame = pd.read_csv(path, **kwargs)
    except (OSError, ValueError) as err:  # pandas' parser errors are ValueErrors
        raise ValueError(f"cannot read {path}: {str(err).splitlines()[0]}") from None
    missing = [c for c in required if c not in frame.columns]
    if missing:
        raise ValueError(f"{path} lacks the column(s) {', '.join(missing)}")
    return frame


def load_random_policy(path: str | Path) -> pd.DataFrame:
    """``random_policy.csv`` (:data:`RANDOM_POLICY_COLUMNS`); ``task``, ``climate``
    and ``steps`` are required."""
    frame = _checked_csv(Path(path), ("task", "climate", "steps"),
                         dtype={"task": str, "climate": str})
    return frame.assign(steps=pd.to_numeric(frame["steps"], errors="coerce"))


def load_manifest(path: str | Path) -> pd.DataFrame:
    """``manifest.csv`` (:data:`MANIFEST_COLUMNS`), every value a string but
    ``wall_time_s`` (seconds, NaN where blank)."""
    frame = _checked_csv(Path(path), MANIFEST_COLUMNS, dtype=str, keep_default_na=False)
    return frame.assign(wall_time_s=pd.to_numeric(frame["wall_time_s"], errors="coerce"))


def _nanmean(x: np.ndarray) -> float:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", category=RuntimeWarning)
        return float(np.nanmean(x))


def thermal_summary(data: dict[str, Any], window: float = 0.5) -> pd.DataFrame:
    """Per clamping condition: mean real temperature and motor RMS over the last
    ``window`` of the runs, the temperature the policy read, and the deaths."""
    t = data["temperature"].shape[-1]
    tail = slice(int(t * (1 - window)), t)
    rows = []
    for c, label in enumerate(data["labels"]):
        rows.append({
            "condition": label, "clamp": float(data["values"][c]),
            "runs": int(data["temperature"].shape[1]),
            "deaths": int((~data["alive"][c, :, -1]).sum()),
            "temperature_celsius_late": _nanmean(data["temperature_celsius"][c, :, tail]),
            "temperature_late": _nanmean(data["temperature"][c, :, tail]),
            "observed_temperature_mean": _nanmean(data["observed_temperature"][c]),
            "motor_rms_late": _nanmean(data["motor_rms"][c, :, tail]),
            "motor_rms_mean": _nanmean(data["motor_rms"][c])})
    return pd.DataFrame(rows)


def perturbation_summary(data: dict[str, Any]) -> pd.DataFrame:
    """Per perturbation condition: core temperature just before and just after the
    kick and at the end, the distance to the setpoint at the end, and the share of
    the kick undone by the end (1: fully, 0: not at all)."""
    kicked = int(data["at_step"]) - 1  # row t holds the state after step t + 1
    celsius = data["temperature_celsius"]
    setpoint = float(data["setpoint_celsius"])
    rows = []
    for c, label in enumerate(data["labels"]):
        before = _nanmean(celsius[c, :, max(kicked - 1, 0)])
        after = _nanmean(celsius[c, :, kicked])
        end = _nanmean(celsius[c, :, -1])
        kick = after - before
        delta = float(data["delta_celsius"][c])
        rows.append({"condition": label, "delta_celsius": delta,
                     "joules": float(data["joules"][c]), "runs": int(celsius.shape[1]),
                     "deaths": int((~data["alive"][c, :, -1]).sum()),
                     "celsius_before": before, "celsius_after": after,
                     "celsius_end": end, "distance_to_setpoint_end": abs(end - setpoint),
                     "recovered_fraction": ((after - end) / kick
                                            if delta != 0 and abs(kick) > 1e-9
                                            else math.nan)})
    return pd.DataFrame(rows)


__all__ = ["MANIFEST_COLUMNS", "RANDOM_POLICY_COLUMNS", "load_eval", "load_manifest",
           "load_perturbation", "load_random_policy", "load_sweep",
           "load_thermal_clamping", "load_trace", "load_trp_clamping",
           "perturbation_summary", "thermal_summary"]


# ------------------------------------------------------------ behavioural numbers
CHOICE_GAP = 1.0
"""Fig. 4's choice cells: one clamped nutrient at least this far below the other."""


def wilson_interval(successes: float, n: int, z: float = 1.96) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion (95 % by default)."""
    if n <= 0:
        return (math.nan, math.nan)
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (max(0.0, centre - half), min(1.0, centre + half))


def choice_by_need(trials: pd.DataFrame, kinds: Sequence[str] = ("blue", "red"),
                   gap: float = CHOICE_GAP) -> dict[str, float]:
    """Does the agent eat what it lacks? From the TRP clamping trials
    (``trp_trials.csv``): in the cells where one clamped nutrient is at least ``gap``
    below the other, ``p_lacking`` = P(the first meal is of the lacking colour | a
    meal), over ``meals`` meals, with its 95 % Wilson interval ``[low, high]``, and
    ``p_meal`` = P(a meal) over those ``trials``. A meal of two colours in one step
    counts for each in proportion. Chance is 0.5 with one ball of each colour."""
    if len(kinds) != 2:
        raise ValueError(f"choice by need compares two nutrients, got {list(kinds)}")
    a, b = kinds
    diff = trials[f"clamp_{a}"] - trials[f"clamp_{b}"]
    cells = trials[diff.abs() >= gap - 1e-9]
    meals = cells[cells["end"] == "meal"]
    lacking = np.where(meals[f"clamp_{a}"] < meals[f"clamp_{b}"],
                       meals[f"eaten_{a}"], meals[f"eaten_{b}"])
    n = len(meals)
    hits = float(lacking.sum())
    low, high = wilson_interval(hits, n)
    return {"p_lacking": hits / n if n else math.nan, "low": low, "high": high,
            "meals": n, "trials": len(cells),
            "p_meal": n / len(cells) if len(cells) else math.nan}


def thermal_response(summary: pd.DataFrame) -> dict[str, float]:
    """Fig. 5 b, c in one number: the late motor activity (RMS of the motor actions)
    clamped hot over clamped cold, from ``thermal_clamping.csv``; below 1 the agent
    moves less when it believes it is hot, as the paper's does."""
    clamped = summary.dropna(subset=["clamp"])
    hot = clamped.loc[clamped["clamp"].idxmax()]
    cold = clamped.loc[clamped["clamp"].idxmin()]
    return {"motor_rms_hot": float(hot["motor_rms_late"]),
            "motor_rms_cold": float(cold["motor_rms_late"]),
            "hot_over_cold": float(hot["motor_rms_late"] / cold["motor_rms_late"]),
            "clamp_hot": float(hot["clamp"]), "clamp_cold": float(cold["clamp"])}
