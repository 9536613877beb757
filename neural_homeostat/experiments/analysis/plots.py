"""Every figure of the experiments, drawn from the data the commands write.

Each function takes what the matching ``load`` function of :mod:`.results` returns
(e.g. :func:`~neural_homeostat.experiments.analysis.results.load_trace`) and returns a
:class:`matplotlib.figure.Figure`. Figures are built without ``pyplot``, so they draw
headless (Agg) from the commands and display inline in the notebooks; :func:`save`
writes a PNG.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, Rectangle
from matplotlib.ticker import MaxNLocator

KIND_COLOURS = {"blue": "tab:blue", "red": "tab:red", "green": "tab:green",
                "nutrient": "0.35", "temperature": "tab:red"}
"""Colour of each food kind and interoceptive variable."""
REWARD_COLOURS = {"shaped": "tab:red", "homeo": "tab:blue", "biased": "tab:green",
                  "cartpole": "tab:purple", "food": "tab:orange"}
"""Colour of each reward definition in the sweep figure."""
REWARD_STYLES = {"shaped": ("-", "o"), "homeo": ("--", "s"), "biased": (":", "^"),
                 "cartpole": ("-.", "D"), "food": ((0, (5, 1, 1, 1, 1, 1)), "v")}
"""Line style and marker of each reward definition: curves that coincide (the deaths
of homeo, biased and cartpole on TRP) stay apart by their dashes and markers."""
_STYLE_CYCLE = (("-", "o"), ("--", "s"), (":", "^"), ("-.", "D"),
                ((0, (5, 1, 1, 1, 1, 1)), "v"), ((0, (1, 3)), "P"))
END_COLOURS = {"death": "tab:red", "physics": "tab:orange", "cap": "tab:green"}
_CYCLE = ("tab:red", "tab:blue", "tab:green", "tab:purple", "tab:orange", "tab:brown",
          "tab:pink", "tab:olive", "tab:cyan")


def save(fig: Figure, path: str | Path, dpi: int = 120) -> Path:
    """Writes ``fig`` as a PNG; returns the path."""
    path = Path(path)
    fig.savefig(path, dpi=dpi, format="png")
    return path


def _nanmean(x: np.ndarray, axis: int) -> np.ndarray:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", category=RuntimeWarning)
        return np.nanmean(x, axis=axis)


def _nanstd(x: np.ndarray, axis: int) -> np.ndarray:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", category=RuntimeWarning)
        return np.nanstd(x, axis=axis)


def smooth(x: np.ndarray, window: int) -> np.ndarray:
    """Centred moving average over ``window`` steps, ignoring NaN."""
    if window <= 1:
        return x
    return pd.Series(x).rolling(window, min_periods=1, center=True).mean().to_numpy()


def _condition_colour(label: str, index: int) -> str:
    if label.startswith(("normal", "unperturbed")):
        return "0.45"
    if label.startswith(("over-heat", "heated")):
        return "tab:red"
    if label.startswith(("freezing", "cooled")):
        return "tab:blue"
    return _CYCLE[index % len(_CYCLE)]


def _marker(n: int) -> dict[str, Any]:
    """A visible marker for a curve of a single point."""
    return {"marker": "o", "markersize": 4} if n == 1 else {}


# ------------------------------------------------------------------- evaluation
def eval_figure(data: Mapping[str, Any]) -> Figure:
    """Episode lengths (coloured by how each ended) and meals per episode."""
    episodes, meta = data["episodes"], data["eval"]
    fig = Figure(figsize=(10, 4), layout="constrained")
    ax_len, ax_meal = fig.subplots(1, 2)
    index = np.arange(len(episodes))
    ax_len.bar(index, episodes["length"],
               color=[END_COLOURS.get(str(e), "0.5") for e in episodes["end"]])
    ax_len.axhline(meta["max_steps"], color="0.5", ls="--", lw=1)
    ax_len.set(xlabel="test episode", ylabel="length (control steps)",
               title=f"{meta['task']}/{meta['reward']}, iteration {meta['iteration']}")
    ended = {"death": "died", "physics": "physics error", "cap": "reached the cap"}
    ax_len.legend(handles=[Patch(color=c, label=ended[e]) for e, c in END_COLOURS.items()]
                  + [Line2D([], [], color="0.5", ls="--", label="cap (max_steps)")],
                  loc="center right", fontsize=8, framealpha=0.9)
    bottom = np.zeros(len(episodes))
    for column in [c for c in episodes.columns if c.startswith("eaten_")]:
        kind = column[len("eaten_"):]
        ax_meal.bar(index, episodes[column], bottom=bottom, label=kind,
                    color=KIND_COLOURS.get(kind))
        bottom += episodes[column].to_numpy()
    ax_meal.set(xlabel="test episode", ylabel="balls eaten")
    ax_meal.yaxis.set_major_locator(MaxNLocator(integer=True))
    for ax in (ax_len, ax_meal):
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax_meal.legend(fontsize=8)
    return fig


# ------------------------------------------------------------------------ sweep
X_LABELS = {"iteration": "PPO iteration", "frames": "frames (environment steps)",
            "hours": "training hours (collection + update, test runs left out)"}
"""Axis label of each x column of the training curves."""


def _group_colours(groups: list[str]) -> dict[str, str]:
    """A colour per group: the reward's own when every group is a different reward."""
    rewards = [g.split("/")[-1] for g in groups]
    by_reward = len(set(rewards)) == len(rewards)
    return {g: (REWARD_COLOURS.get(r, _CYCLE[i % len(_CYCLE)]) if by_reward
                else _CYCLE[i % len(_CYCLE)])
            for i, (g, r) in enumerate(zip(groups, rewards))}


def _group_styles(groups: list[str]) -> dict[str, tuple[Any, str]]:
    """A line style and a marker per group: the reward's own when every group is a
    different reward, else one of a cycle."""
    rewards = [g.split("/")[-1] for g in groups]
    by_reward = len(set(rewards)) == len(rewards)
    return {g: (REWARD_STYLES.get(r, _STYLE_CYCLE[i % len(_STYLE_CYCLE)]) if by_reward
                else _STYLE_CYCLE[i % len(_STYLE_CYCLE)])
            for i, (g, r) in enumerate(zip(groups, rewards))}


def _mean_markers(n: int, index: int, groups: int) -> dict[str, Any]:
    """Markers on a mean curve of ``n`` points: about ten, each group's shifted so
    that the markers of coinciding curves fall on different points."""
    if n == 1:
        return {"marker_size": 5}
    step = max(1, n // 10)
    return {"markevery": (min(n - 1, index * step // max(groups, 1)), step),
            "marker_size": 5}


def curve_panel(ax, curves: pd.DataFrame, column: str, x: str = "iteration") -> None:
    """One panel of training curves: a thin line per run (seed) and, per group, a
    thick line for the mean over the runs that logged that iteration.

    Each group has its colour, line style and marker (:data:`REWARD_STYLES`), so that
    curves lying on top of each other stay distinguishable. ``curves`` is
    :func:`neural_homeostat.runs.read.curves`' table; ``x`` is ``iteration``,
    ``frames`` or ``hours`` (the mean curve sits at the runs' mean frames or hours).
    """
    groups = sorted(curves["group"].astype(str).unique())
    colours = _group_colours(groups)
    styles = _group_styles(groups)
    for index, group in enumerate(groups):
        g = curves[curves["group"].astype(str) == group]
        colour = colours[group]
        dashes, marker = styles[group]
        for _, r in g.groupby("run"):
            rr = r[[x, column]].dropna()
            ax.plot(rr[x], rr[column], color=colour, lw=0.8, alpha=0.35, ls=dashes,
                    **_marker(len(rr)))
        # The mean curve's x at an iteration is the mean over every run that reached it,
        # also those that logged no value of ``column`` there: hours differ per run, and
        # a mean over a changing subset of runs would run backwards.
        at = g.assign(_x=g[x]).dropna(subset=["_x"]).groupby("iteration")["_x"].mean()
        values = g.dropna(subset=[x, column]).groupby("iteration")[column].mean()
        mean = values.to_frame().join(at, how="inner")
        n_runs = g["run"].nunique()
        markers = _mean_markers(len(mean), index, len(groups))
        ax.plot(mean["_x"], mean[column], color=colour, lw=2.0, ls=dashes,
                marker=marker, markersize=markers.pop("marker_size"),
                markeredgecolor="white", markeredgewidth=0.6, **markers,
                label=f"{group} ({n_runs} run{'s' if n_runs > 1 else ''})")
    ax.set_xlabel(X_LABELS[x])
    if x == "iteration":
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))


@dataclasses.dataclass(frozen=True)
class CurvePanel:
    """One panel of :func:`training_figure`: a column of the curves and its heading."""

    column: str
    """A column of :func:`neural_homeostat.runs.read.curves`' table."""
    title: str

    @property
    def is_length(self) -> bool:
        """An episode-length panel (the random policy's reference is drawn on it)."""
        return self.column != "deaths_cumulative"

    @property
    def ylabel(self) -> str:
        return ("average episode length (control steps)" if self.is_length
                else "cumulative deaths (resets)")


DEATHS_PANEL = CurvePanel("deaths_cumulative", "deaths during training (lower is better)")
RESULTS_PANELS = (CurvePanel("eval_length", "test episodes (stochastic actions)"),
                  CurvePanel("train_length", "training episodes"), DEATHS_PANEL)
"""The results' figure (the ``figures`` command): test length, training length, deaths."""
SWEEP_PANELS = {"eval": (CurvePanel("eval_length", "episode length (test runs)"),
                         DEATHS_PANEL),
                "train": (CurvePanel("train_length", "episode length (training)"),
                          DEATHS_PANEL)}
"""The sweep report's figure, by the length it plots: that length, and deaths."""
RESULTS_SIZE, SWEEP_SIZE = (15, 4.4), (11, 4.2)
"""Figure sizes in inches of the two layouts."""


def training_figure(curves: pd.DataFrame, x: str = "iteration",
                    reference: float | None = None, title: str = "",
                    panels: Sequence[CurvePanel] = RESULTS_PANELS,
                    size: tuple[float, float] = RESULTS_SIZE) -> Figure:
    """Fig. 3 / 5 top: training curves against ``x`` (``iteration``, ``frames`` or
    ``hours``), one :func:`curve_panel` per entry of ``panels``, a group (reward) per
    line.

    The one drawer of training curves: the ``figures`` command draws the results'
    three panels (:data:`RESULTS_PANELS`) per task, the sweep report two
    (:func:`sweep_figure`) for the whole sweep. ``reference`` (control steps), when
    given, is drawn on every length panel as the random policy's mean episode length;
    the first panel carries the legend.
    """
    fig = Figure(figsize=size, layout="constrained")
    axes = fig.subplots(1, len(panels))
    for ax, panel in zip(axes, panels):
        curve_panel(ax, curves, panel.column, x)
        ax.set_title(panel.title)
        ax.set_ylabel(panel.ylabel)
        if panel.is_length and reference is not None and math.isfinite(reference):
            ax.axhline(reference, color="0.3", ls="--", lw=1.2,
                       label=f"random policy ({reference:,.0f})")
    axes[0].legend(fontsize=8)
    if title:
        fig.suptitle(title)
    return fig


def sweep_figure(data: Mapping[str, pd.DataFrame], length: str = "eval") -> Figure:
    """The sweep report's figure (Fig. 3 / 5 top): average episode length (``eval``:
    test runs, ``train``: training) and cumulative deaths per iteration, drawn by
    :func:`training_figure` from :func:`~.results.load_sweep`'s data."""
    return training_figure(data["curves"], panels=SWEEP_PANELS[length], size=SWEEP_SIZE)


# ------------------------------------------------------------------------ trace
def trace_figure(data: Mapping[str, Any]) -> Figure:
    """Fig. 3 bottom / Fig. 5 a: trajectory with meals by colour; interoception."""
    xy, done = data["torso_xy"], data["done"].astype(bool)
    intero, names = data["interoception"], list(data["interoception_names"])
    t = np.arange(1, len(xy) + 1)
    fig = Figure(figsize=(12.5, 4.8), layout="constrained")
    ax_xy, ax_t = fig.subplots(1, 2, width_ratios=[1.0, 1.7])
    episodes = np.split(np.arange(len(xy)), np.flatnonzero(done[:-1]) + 1)
    for segment in episodes:
        ax_xy.plot(xy[segment, 0], xy[segment, 1], color="0.6", lw=0.5)
    meals = data["meals"]
    for kind, m in meals.groupby("kind"):
        ax_xy.scatter(m["x"], m["y"], s=20, color=KIND_COLOURS.get(str(kind), "k"),
                      edgecolors="k", linewidths=0.3, zorder=3,
                      label=f"{kind} eaten ({len(m)})")
    half = float(data["arena_half_width"])
    ax_xy.add_patch(Rectangle((-half, -half), 2 * half, 2 * half, fill=False,
                              color="0.2", lw=1.2))
    ax_xy.set(xlim=(-half - 0.5, half + 0.5), ylim=(-half - 0.5, half + 0.5),
              xlabel="x (m)", ylabel="y (m)", aspect="equal", title="trajectory")
    if len(meals):
        ax_xy.legend(fontsize=8, loc="upper right")

    def by_episode(ax, values: np.ndarray, **style) -> None:
        for segment in episodes:  # no line across a reset
            ax.plot(t[segment], values[segment], lw=0.9, **style)

    if data["task"] == "thermal":
        ni = names.index("nutrient")
        by_episode(ax_t, intero[:, ni], color=KIND_COLOURS["nutrient"])
        ax_t.set(ylabel="nutrient (normalised)", ylim=(-1.05, 1.05))
        ax_c = ax_t.twinx()
        by_episode(ax_c, data["temperature_celsius"], color="tab:red")
        low, high = data["temperature_range_celsius"]
        ax_c.set(ylabel="core temperature (°C)", ylim=(low - 0.2, high + 0.2))
        ax_c.axhline((low + high) / 2, color="tab:red", ls="--", lw=0.7)
        ax_t.legend(handles=[Line2D([], [], color="0.35", label="energy (nutrient)"),
                             Line2D([], [], color="tab:red", label="core temperature")],
                    fontsize=8, loc="lower right")
    else:
        for i, name in enumerate(names):
            by_episode(ax_t, intero[:, i], color=KIND_COLOURS.get(name))
        ax_t.set(ylabel="nutrient (normalised)", ylim=(-1.05, 1.05))
        ax_t.legend(handles=[Line2D([], [], color=KIND_COLOURS.get(n), label=n)
                             for n in names], fontsize=8, loc="lower right")
    ax_t.axhline(0, color="0.7", lw=0.7)
    for d in np.flatnonzero(done):
        ax_t.axvline(d + 1, color="k", ls=":", lw=0.8)
    ax_t.set(xlabel="control step (20 per second)",
             title=f"interoception ({data['task']}/{data['reward_name']}, "
                   f"{int(done.sum())} death(s))")
    return fig


# -------------------------------------------------------------------- clamping
def trp_clamping_figure(data: Mapping[str, Any]) -> Figure:
    """Fig. 4: P(any meal) and P(red) - P(blue) over the clamped interoception."""
    grid, kinds = np.asarray(data["grid"]), list(data["kinds"])
    step = float(grid[1] - grid[0]) if len(grid) > 1 else 1.0
    lo, hi = float(grid[0]) - step / 2, float(grid[-1]) + step / 2
    extent = (lo, hi, lo, hi)
    p_kind = data["p_kind_mean"]
    n_agents = len(data["agents"])
    fig = Figure(figsize=(11, 4.6), layout="constrained")
    ax_any, ax_pref = fig.subplots(1, 2)
    image = ax_any.imshow(data["p_any_mean"], origin="lower", extent=extent, vmin=0,
                          vmax=1, cmap="viridis")
    fig.colorbar(image, ax=ax_any, label="P(any meal)")
    ax_any.set_title(f"food capture ({n_agents} agent{'s' if n_agents > 1 else ''})")
    preference = p_kind[kinds.index("red")] - p_kind[kinds.index("blue")]
    image = ax_pref.imshow(preference, origin="lower", extent=extent, vmin=-1, vmax=1,
                           cmap="RdBu_r")
    fig.colorbar(image, ax=ax_pref, label="P(red) - P(blue)")
    ax_pref.set_title("preference (red: red balls, blue: blue balls)")
    for ax in (ax_any, ax_pref):
        ax.set(xlabel="clamped blue nutrient", ylabel="clamped red nutrient")
        ax.axhline(0, color="w", lw=0.6, alpha=0.7)
        ax.axvline(0, color="w", lw=0.6, alpha=0.7)
    return fig


def _temperature_axis(ax, data: Mapping[str, Any]) -> None:
    low, high = (float(v) for v in data["temperature_range_celsius"])
    mid, half = (low + high) / 2, (high - low) / 2
    ax.secondary_yaxis("right", functions=(lambda n: mid + half * n,
                                           lambda c: (c - mid) / half)
                       ).set_ylabel("°C")


def _condition_curves(ax, data: Mapping[str, Any], key: str, window: int = 1,
                      spread: bool = True) -> None:
    values = data[key]
    t = np.arange(1, values.shape[-1] + 1)
    for c, label in enumerate(data["labels"]):
        colour = _condition_colour(label, c)
        mean = smooth(_nanmean(values[c], axis=0), window)
        ax.plot(t, mean, color=colour, lw=1.6, label=label)
        if spread and values.shape[1] > 1:
            std = smooth(_nanstd(values[c], axis=0), window)
            ax.fill_between(t, mean - std, mean + std, color=colour, alpha=0.15, lw=0)


def thermal_clamping_figure(data: Mapping[str, Any], window: int = 200) -> Figure:
    """Fig. 5 b, c: real temperature and motor activity, per clamping condition.

    Lines are means over runs (bands: one standard deviation); motor activity is
    smoothed over ``window`` steps. Dotted lines mark the clamped observations.
    """
    fig = Figure(figsize=(11.5, 4.3), layout="constrained")
    ax_temp, ax_motor = fig.subplots(1, 2)
    _condition_curves(ax_temp, data, "temperature")
    for c, value in enumerate(data["values"]):
        if not math.isnan(value):
            ax_temp.axhline(value, color=_condition_colour(data["labels"][c], c),
                            ls=":", lw=1)
    ax_temp.axhline(0, color="k", ls="--", lw=0.7)
    _temperature_axis(ax_temp, data)
    ax_temp.set(xlabel="control step", ylabel="real body temperature (normalised)",
                title=f"b) temperature ({data['temperature'].shape[1]} runs each)")
    ax_temp.legend(fontsize=8)
    _condition_curves(ax_motor, data, "motor_rms", window=window, spread=False)
    ax_motor.set(xlabel="control step", ylabel="motor activity (RMS of 8 motor actions)",
                 title=f"c) motor activity (moving average of {window} steps)")
    return fig


def perturbation_figure(data: Mapping[str, Any], window: int = 200) -> Figure:
    """Supp. H: core temperature around a heat kick, and motor activity."""
    fig = Figure(figsize=(11.5, 4.3), layout="constrained")
    ax_temp, ax_motor = fig.subplots(1, 2)
    _condition_curves(ax_temp, data, "temperature_celsius")
    at = int(data["at_step"])
    for ax in (ax_temp, ax_motor):
        ax.axvline(at, color="k", ls=":", lw=1)
    ax_temp.axhline(float(data["setpoint_celsius"]), color="k", ls="--", lw=0.7,
                    label="setpoint")
    ax_temp.set(xlabel="control step", ylabel="core temperature (°C)",
                title=f"temperature after a kick at step {at} "
                      f"({data['temperature'].shape[1]} runs each)")
    ax_temp.legend(fontsize=8)
    _condition_curves(ax_motor, data, "motor_rms", window=window, spread=False)
    ax_motor.set(xlabel="control step", ylabel="motor activity (RMS of 8 motor actions)",
                 title=f"motor activity (moving average of {window} steps)")
    return fig


__all__ = ["DEATHS_PANEL", "END_COLOURS", "KIND_COLOURS", "RESULTS_PANELS", "RESULTS_SIZE",
           "REWARD_COLOURS", "REWARD_STYLES", "SWEEP_PANELS", "SWEEP_SIZE", "X_LABELS",
           "CurvePanel", "curve_panel",
           "eval_figure", "perturbation_figure", "save", "smooth", "sweep_figure",
           "thermal_clamping_figure", "trace_figure", "training_figure",
           "trp_clamping_figure"]
