"""The homeostatic drive and the viability check, batched over a leading axis."""

from __future__ import annotations

import numpy as np


def drive(x: np.ndarray, setpoint: np.ndarray | float = 0.0) -> np.ndarray:
    """Quadratic drive ``D(x) = ||x - x*||^2`` over the last axis.

    Args:
      x: interoception, shape ``(..., k)``.
      setpoint: the target ``x*``, broadcastable to ``x``.

    Returns:
      The drive, shape ``(...)``.
    """
    d = np.asarray(x, dtype=np.float64) - setpoint
    return np.sum(d * d, axis=-1)


def is_viable(x: np.ndarray, bound: float = 1.0) -> np.ndarray:
    """True where every interoceptive variable lies inside ``[-bound, bound]``.

    Death is ``|x_k| > bound`` for any ``k`` (SPEC 2), so the boundary itself is alive.
    """
    return np.all(np.abs(np.asarray(x)) <= bound, axis=-1)
