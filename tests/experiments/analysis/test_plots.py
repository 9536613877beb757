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

