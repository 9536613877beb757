"""Drawing: the training curves' panels and layouts."""

from __future__ import annotations

import numpy as np
import pandas as pd


def test_coinciding_curves_of_different_rewards_differ_in_line_style_and_marker():
    from matplotlib.figure import Figure

    from neural_homeostat.experiments.analysis import plots

    iterations = np.arange(1, 31)
    curves = pd.concat([pd.DataFrame({
        "group": reward, "run": f"trp_{reward}_0", "iteration": iterations,
        "frames": iterations * 100, "deaths_cumulative": iterations * 4.0})
        for reward in ("biased", "cartpole", "homeo")])  # three identical curves
    ax = Figure().subplots()
    plots.curve_panel(ax, curves, "deaths_cumulative")
    means = [line for line in ax.get_lines() if not line.get_label().startswith("_")]
    assert len(means) == 3
    assert len({(str(m.get_linestyle()), m.get_marker()) for m in means}) == 3
    assert all(m.get_marker() not in (None, "None", "") for m in means)
    assert len({str(m.get_markevery()) for m in means}) == 3  # markers on other points


def _two_rewards() -> pd.DataFrame:
    iterations = np.arange(1, 11)
    return pd.concat([pd.DataFrame({
        "group": f"trp/{reward}", "run": f"trp_{reward}_0", "iteration": iterations,
        "frames": iterations * 100, "eval_length": iterations * scale,
        "train_length": iterations * scale / 2, "deaths_cumulative": iterations * 3.0})
        for reward, scale in (("shaped", 100.0), ("homeo", 50.0))])


def test_the_sweep_report_and_the_results_draw_their_curves_with_one_drawer(
        monkeypatch):
    from neural_homeostat.experiments.analysis import plots

    drawn = []
    drawer = plots.training_figure
    monkeypatch.setattr(plots, "training_figure",
                        lambda *a, **k: drawn.append(k) or drawer(*a, **k))
    sweep = plots.sweep_figure({"curves": _two_rewards()}, length="train")
    assert drawn and drawn[0]["panels"] == plots.SWEEP_PANELS["train"]
    assert [ax.get_title() for ax in sweep.axes] == [
        "episode length (training)", "deaths during training (lower is better)"]
    assert tuple(sweep.get_size_inches()) == plots.SWEEP_SIZE
    assert {line.get_ydata()[-1] for line in sweep.axes[0].get_lines()} == {250.0, 500.0}


def test_the_random_policy_is_drawn_on_the_length_panels_only():
    from neural_homeostat.experiments.analysis import plots

    fig = plots.training_figure(_two_rewards(), reference=420.0, title="trp")
    assert [ax.get_title() for ax in fig.axes] == [p.title for p in plots.RESULTS_PANELS]
    assert [ax.get_ylabel() for ax in fig.axes] == [
        "average episode length (control steps)"] * 2 + ["cumulative deaths (resets)"]
    references = [[line for line in ax.get_lines()
                   if line.get_label() == "random policy (420)"] for ax in fig.axes]
    assert [len(r) for r in references] == [1, 1, 0]
    assert fig.get_suptitle() == "trp"
