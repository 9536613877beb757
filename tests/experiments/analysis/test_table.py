"""The results table's rules: pooled spreads, the random reference, "learnt?"."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from neural_homeostat.experiments.analysis import table


def test_the_pooled_spread_is_that_of_all_the_episodes_together():
    groups = [[800, 900, 1000], [600, 700, 800, 700], [650]]
    assert table.pooled_std([len(g) for g in groups], [np.mean(g) for g in groups],
                            [np.std(g, ddof=1) if len(g) > 1 else math.nan
                             for g in groups]) == pytest.approx(
        np.std(sum(groups, []), ddof=1))


def test_the_random_reference_is_the_random_policys_on_the_runs_climate():
    episodes = pd.DataFrame({"task": ["thermal"] * 3, "climate": ["random", "random",
                                                                  "sunny"],
                             "steps": [1000, 1200, 50]})
    ref = table.random_reference(episodes, "thermal", "random")
    assert (ref.mean, ref.n) == (1100, 2)
    assert math.isnan(table.random_reference(episodes, "trp", "-").mean)


@pytest.mark.parametrize("difference, se, verdict", [
    (300, 100, "yes"), (200, 100, "no"), (-200, 100, "no"), (-201, 100, "no (shorter)"),
    (300, math.nan, "?"), (math.nan, 100, "?")])
def test_learnt_needs_more_than_two_standard_errors_either_way(difference, se, verdict):
    assert table.learnt(difference, se) == verdict
