"""What the commands wrote, reduced: choice by need and the thermal response, each
in one number."""

from __future__ import annotations

import math

import pandas as pd
import pytest

from neural_homeostat.experiments.analysis import results


def trial(blue: float, red: float, end: str = "meal", eaten_blue: float = 1.0) -> dict:
    return {"clamp_blue": blue, "clamp_red": red, "end": end,
            "eaten_blue": eaten_blue if end == "meal" else 0.0,
            "eaten_red": 1.0 - eaten_blue if end == "meal" else 0.0}


def test_only_cells_a_whole_unit_apart_count_and_the_lacking_colour_is_the_lower_one():
    trials = pd.DataFrame([
        trial(-1.0, 0.0, eaten_blue=1.0),     # blue lacking, blue eaten: a hit
        trial(0.6, -0.4, eaten_blue=0.0),     # red lacking, red eaten: a hit
        trial(0.8, -0.2, eaten_blue=1.0),     # red lacking, blue eaten: a miss
        trial(-1.0, 0.0, end="timeout"),      # no meal
        trial(0.2, 0.0, eaten_blue=1.0),      # gap 0.2: not a choice cell
    ])
    out = results.choice_by_need(trials)
    assert out["trials"] == 4 and out["meals"] == 3
    assert out["p_lacking"] == pytest.approx(2 / 3)
    assert out["p_meal"] == pytest.approx(3 / 4)
    assert out["low"] < 2 / 3 < out["high"]


def test_a_meal_of_both_colours_in_one_step_counts_for_each_in_proportion():
    out = results.choice_by_need(pd.DataFrame([trial(-1.0, 0.5, eaten_blue=0.5)]))
    assert out["p_lacking"] == 0.5


def test_the_wilson_interval_is_the_textbook_one():
    low, high = results.wilson_interval(7, 10)
    assert (round(low, 4), round(high, 4)) == (0.3968, 0.8922)
    assert all(math.isnan(v) for v in results.wilson_interval(0, 0))


def test_the_thermal_response_is_hot_over_cold_motor_activity():
    summary = pd.DataFrame({"condition": ["normal", "hot", "cold"],
                            "clamp": [math.nan, 0.2, -0.2],
                            "motor_rms_late": [0.3, 0.2, 0.4]})
    out = results.thermal_response(summary)
    assert out["hot_over_cold"] == pytest.approx(0.5)
    assert (out["clamp_hot"], out["clamp_cold"]) == (0.2, -0.2)
