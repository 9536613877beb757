"""diagnostics.backend_compare's statistics: each quantity passes or fails on its own,
the thermal task's body temperature among them (no MuJoCo Warp needed)."""

from __future__ import annotations

import numpy as np

from neural_homeostat.diagnostics import backend_compare


def _episodes(rng, n: int, temperature: float) -> dict[str, np.ndarray]:
    return {"length": rng.normal(600, 50, n), "meals": rng.poisson(3, n).astype(float),
            "torso_height": rng.normal(0.55, 0.05, n),
            "torso_speed": rng.normal(0.8, 0.1, n),
            "body_temperature": rng.normal(temperature, 0.2, n)}


def test_the_thermal_comparison_fails_on_the_body_temperature_alone():
    rng = np.random.default_rng(0)
    cpu = _episodes(rng, 200, 38.0)
    same = backend_compare.compare(_episodes(rng, 200, 38.0), cpu,
                                   backend_compare.THERMAL_QUANTITIES)
    assert set(same) == set(backend_compare.THERMAL_QUANTITIES)
    assert all(row["ok"] for row in same.values())
    warmer = backend_compare.compare(_episodes(rng, 200, 38.3), cpu,
                                     backend_compare.THERMAL_QUANTITIES)
    assert [k for k, row in warmer.items() if not row["ok"]] == ["body_temperature"]


def test_trp_compares_the_four_quantities_it_has():
    rng = np.random.default_rng(1)
    rows = backend_compare.compare(_episodes(rng, 50, 38.0), _episodes(rng, 50, 38.0))
    assert tuple(rows) == backend_compare.QUANTITIES
