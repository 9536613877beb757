"""The homeostatic drive and the viability check, batched over a leading axis.

Both run on numpy arrays or torch tensors (see :mod:`neural_homeostat.homeostasis.xp`).
"""

from __future__ import annotations

import numpy as np

from neural_homeostat.homeostasis.xp import array_namespace


def drive(x: np.ndarray, setpoint: np.ndarray | float = 0.0) -> np.ndarray:
    """Quadratic drive ``D(x) = ||x - x*||^2`` over the last axis.

    Args:
      x: interoception, shape ``(..., k)``.
      setpoint: the target ``x*``, broadcastable to ``x``.

    Returns:
      The drive, shape ``(...)``.
    """
    xp = array_namespace(x)
    d = xp.asarray(x, dtype=xp.float64)
    # x - 0 equals x but for the sign of a zero, which the square drops: skipped.
    if not (isinstance(setpoint, (int, float)) and setpoint == 0):
        d = d - setpoint
    return (d * d).sum(axis=-1)


def is_viable(x: np.ndarray, bound: float = 1.0) -> np.ndarray:
    """True where every interoceptive variable lies inside ``[-bound, bound]``.

    Death is ``|x_k| > bound`` for any ``k`` (SPEC 2), so the boundary itself is alive.
    """
    xp = array_namespace(x)
    return (abs(xp.asarray(x)) <= bound).all(axis=-1)
