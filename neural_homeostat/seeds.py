"""The one rule for seeds: an int in [0, 2**32), what ``numpy.random.RandomState``
(and so a composer environment's random state) takes. ``train.py seed=``,
``env.seed=``, ``neural_homeostat.load(seed=...)`` and the gymnasium envs' seeds and
``reset(seed=...)`` all check it here."""

from __future__ import annotations

import numbers

MAX_SEED = 2**32
"""Seeds lie in [0, MAX_SEED)."""


def check_seed(seed: int, name: str = "seed") -> int:
    """``seed`` as an int; TypeError if it is not an int, ValueError if it lies
    outside [0, 2**32). ``name`` is the key the message names."""
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral):
        raise TypeError(f"{name} must be an int, got {seed!r}")
    if not 0 <= int(seed) < MAX_SEED:
        raise ValueError(f"{name} must lie in [0, 2**32), got {seed}")
    return int(seed)


__all__ = ["MAX_SEED", "check_seed"]
