"""The perturbation command: a heat kick of the asked size, and what follows it."""

from __future__ import annotations

import numpy as np

from neural_homeostat.experiments.analysis import results


def test_perturbation_kicks_the_temperature_by_the_asked_amount(results_dir):
    data = results.load_perturbation(results_dir / "perturbation")
    assert data["labels"] == ["unperturbed", "heated (+2.0 C)", "cooled (-2.0 C)"]
    table = results.perturbation_summary(data)
    kick = table["celsius_after"] - table["celsius_before"]
    np.testing.assert_allclose(kick, [0.0, 2.0, -2.0], atol=0.02)
    np.testing.assert_allclose(data["joules"], [0.0, 1429.56, -1429.56], rtol=1e-4)
    assert np.isnan(table["recovered_fraction"][0])
