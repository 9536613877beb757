"""What an environment accepts as an action, checked once where the action comes in.

Every environment acts in the box ``[-1, 1]^d`` (the motors' ctrlrange, then any
task-specific action such as the thermal ``u_ev``). :func:`prepare_action` is the one
gate an action passes before anything reads it (the physics controls, the control
cost, the thermal body's motor heat), for the composer task and the batched and GPU
envs alike, on numpy arrays or torch tensors:

- an action of the wrong shape is an error (ValueError naming both shapes);
- an action holding NaN or an infinity is an error (ValueError naming the
  environments and elements), or, in the ``"physics_error"`` mode, that environment's
  step is handled as a step whose physics diverged: its motors get zeros, and the
  caller marks the step diverged (reward 0, the episode ends, ``physics_error`` set);
- finite values outside ``[-1, 1]`` are clipped to it; values inside pass unchanged,
  bit for bit.

Each environment holds one :class:`ActionGate`: the gate with its shape and its mode,
which also logs, once, that non-finite actions are being turned into physics errors.
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np

from neural_homeostat.homeostasis.xp import array_namespace, is_tensor

ACTION_LOW = -1.0
"""Lower bound of every action entry."""
ACTION_HIGH = 1.0
"""Upper bound of every action entry."""

NONFINITE_ACTIONS = ("raise", "physics_error")
"""What an environment does with an action holding NaN or an infinity: raise a
ValueError, or end that environment's episode as a physics error (training's choice,
so that a policy that diverged shows in the metrics instead of crashing the run)."""

_LISTED = 8
"""Environments a non-finite action error lists by name."""

log = logging.getLogger(__name__)


def check_nonfinite_mode(mode: str) -> str:
    """``mode`` if it is one of :data:`NONFINITE_ACTIONS`, else ValueError."""
    if mode not in NONFINITE_ACTIONS:
        raise ValueError(f"nonfinite_actions must be one of {list(NONFINITE_ACTIONS)}, "
                         f"got {mode!r}")
    return mode


def describe_nonfinite(action: Any) -> str:
    """Where ``action`` (``(d,)`` or ``(N, d)``) holds NaN or an infinity, in words."""
    a = np.asarray(action.detach().cpu() if is_tensor(action) else action)
    bad = ~np.isfinite(a)
    if a.ndim == 1:
        return f"elements {np.flatnonzero(bad).tolist()}"
    rows = np.flatnonzero(bad.any(axis=-1))
    parts = [f"environment {i}: elements {np.flatnonzero(bad[i]).tolist()}"
             for i in rows[:_LISTED]]
    if len(rows) > _LISTED:
        parts.append(f"and {len(rows) - _LISTED} more environments")
    return "; ".join(parts)


def prepare_action(action: Any, shape: tuple[int, ...], nonfinite: str = "raise"
                   ) -> tuple[Any, Any]:
    """The action an environment steps with, and where it was not finite.

    Args:
      action: ``(d,)`` for one environment or ``(N, d)`` for N, float (numpy or torch).
      shape: the shape the environment expects.
      nonfinite: one of :data:`NONFINITE_ACTIONS`.

    Returns:
      ``(action, bad)``: the action clipped to ``[-1, 1]``, with zeros in the rows that
      held NaN or an infinity (``"physics_error"`` mode only), and the mask of those
      rows, ``()`` or ``(N,)`` bool. The caller marks the ``bad`` rows' step diverged.

    Raises:
      ValueError: the action's shape is not ``shape``; or, in the ``"raise"`` mode,
        it holds NaN or an infinity.
    """
    if tuple(action.shape) != tuple(shape):
        raise ValueError(f"action must have shape {tuple(shape)}, "
                         f"got {tuple(action.shape)}")
    xp = array_namespace(action)
    bad = ~xp.isfinite(action).all(axis=-1)
    if bool(bad.any()):
        if nonfinite == "raise":
            where = describe_nonfinite(action)
            raise ValueError(
                f"the action holds NaN or infinite values ({where}); a policy that "
                "diverged? (nonfinite_actions='physics_error' ends such a step as a "
                "physics error instead)")
        check_nonfinite_mode(nonfinite)
        action = xp.where(bad[..., None], 0.0, action)
    return xp.clip(action, ACTION_LOW, ACTION_HIGH), bad


class ActionGate:
    """:func:`prepare_action` for an environment's actions of one ``shape``, in its
    ``nonfinite`` mode (settable), logging a warning the first time a non-finite
    action becomes a physics error: one line per environment, not one per step of a
    policy that diverged.

    The composer task, the batched env and the GPU env each hold one, so what an
    action may be and what a non-finite one does are said here alone.
    """

    def __init__(self, shape: tuple[int, ...], nonfinite: str = "raise") -> None:
        self.shape = tuple(int(n) for n in shape)
        self.nonfinite = nonfinite
        self._warned = False

    @property
    def nonfinite(self) -> str:
        """One of :data:`NONFINITE_ACTIONS`."""
        return self._nonfinite

    @nonfinite.setter
    def nonfinite(self, mode: str) -> None:
        self._nonfinite = check_nonfinite_mode(mode)

    def __call__(self, action: Any) -> tuple[Any, Any]:
        """``(action, bad)`` of :func:`prepare_action` (``action`` as the env has it:
        float64, numpy or torch); raises as it does."""
        prepared, bad = prepare_action(action, self.shape, self._nonfinite)
        if not self._warned and bool(bad.any()):
            self._warned = True
            log.warning("actions held NaN or infinite values (%s): those steps end "
                        "their episodes as physics errors (logged once per "
                        "environment)", describe_nonfinite(action))
        return prepared, bad


__all__ = ["ACTION_HIGH", "ACTION_LOW", "ActionGate", "NONFINITE_ACTIONS",
           "check_nonfinite_mode", "describe_nonfinite", "prepare_action"]
