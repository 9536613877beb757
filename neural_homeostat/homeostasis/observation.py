"""The observation's layout (SPEC 2): proprioception, exteroception, interoception.

One flat float32 vector per environment, in this order:

- proprioception, :data:`PROPRIOCEPTION_SIZE` values: the walker's ``qpos[2:]``
  (torso height, torso quaternion, 8 joint angles) then ``qvel`` (6 free-joint and 8
  joint velocities);
- exteroception: the range sensor, ``n_bins`` bins per food kind, kind-major;
- interoception: the body's ``k`` variables, last (experiments clamp them there).

:class:`ObservationLayout` is the one place that knows the sizes and the order; the
composer task, the batched and GPU envs and the experiments read it.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Sequence

import numpy as np

from neural_homeostat.homeostasis.xp import array_namespace

PROPRIOCEPTION_SIZE = 27
"""The low-gear Ant's ``qpos[2:]`` (13) and ``qvel`` (14)."""


@dataclasses.dataclass(frozen=True)
class ObservationLayout:
    """Sizes and order of the flat observation.

    Attributes:
      n_kinds: kinds of food, one sensor block each.
      n_bins: angular bins of the sensor, per kind.
      n_intero: interoceptive variables.
      n_proprio: proprioceptive values.
    """

    n_kinds: int
    n_bins: int
    n_intero: int
    n_proprio: int = PROPRIOCEPTION_SIZE

    @classmethod
    def of(cls, config: Any) -> "ObservationLayout":
        """The layout of a task config (its food kinds, sensor bins and
        interoception)."""
        return cls(n_kinds=len(config.food_kinds), n_bins=int(config.sensor_bins),
                   n_intero=len(config.interoception_names))

    @property
    def n_extero(self) -> int:
        return self.n_kinds * self.n_bins

    @property
    def size(self) -> int:
        """Length of the flat observation (69 for TRP, 49 thermal, 90 for trp3)."""
        return self.n_proprio + self.n_extero + self.n_intero

    @property
    def interoception(self) -> slice:
        """Where the interoception sits in the flat observation."""
        return slice(self.size - self.n_intero, self.size)

    def flatten(self, proprio: np.ndarray | Sequence[np.ndarray], extero: np.ndarray,
                intero: np.ndarray) -> np.ndarray:
        """The flat float32 observation of ``(..., n)`` parts, in the layout's order
        (numpy arrays, or torch tensors on their device for the GPU env).

        ``proprio`` may come in pieces (e.g. ``(qpos[:, 2:], qvel)``), joined in order.
        """
        pieces = tuple(proprio) if isinstance(proprio, (tuple, list)) else (proprio,)
        sizes = (sum(np.shape(p)[-1] for p in pieces), np.shape(extero)[-1],
                 np.shape(intero)[-1])
        if sizes != (self.n_proprio, self.n_extero, self.n_intero):
            raise ValueError(f"observation parts of sizes {sizes} do not fit the layout "
                             f"{(self.n_proprio, self.n_extero, self.n_intero)}")
        xp = array_namespace(extero, intero, *pieces)
        if xp is np:
            return np.concatenate((*pieces, extero, intero), axis=-1, dtype=np.float32)
        return xp.cat([xp.astype(p, xp.float32) for p in (*pieces, extero, intero)],
                      dim=-1)


__all__ = ["ObservationLayout", "PROPRIOCEPTION_SIZE"]
