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


def nonfinite_error(action: Any) -> ValueError:
    """The error of an action holding NaN or an infinity, naming where it does."""
    return ValueError(
        f"the action holds NaN or infinite values ({describe_nonfinite(action)}); a "
        "policy that diverged? (nonfinite_actions='physics_error' ends such a step as "
        "a physics error instead)")


def _check_shape(action: Any, shape: tuple[int, ...]) -> None:
    if tuple(action.shape) != tuple(shape):
        raise ValueError(f"action must have shape {tuple(shape)}, "
                         f"got {tuple(action.shape)}")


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
    _check_shape(action, shape)
    xp = array_namespace(action)
    bad = ~xp.isfinite(action).all(axis=-1)
    if bool(bad.any()):
        if nonfinite == "raise":
            raise nonfinite_error(action)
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

    Deferred (:attr:`deferred` True, torch tensors only): a call reads nothing back
    to the host, which on a GPU would wait for the device at every step. Every row
    holding NaN or an infinity gets zeros and is returned in ``bad`` (in both modes);
    the gate remembers on the device that such an action came, and the first one, and
    :meth:`check`, called once per batch, raises the ValueError of the ``"raise"``
    mode, or logs the ``"physics_error"`` mode's warning, naming that action's values.
    """

    def __init__(self, shape: tuple[int, ...], nonfinite: str = "raise") -> None:
        self.shape = tuple(int(n) for n in shape)
        self.nonfinite = nonfinite
        self._warned = False
        self.deferred = False
        self._pending: Any = None  # a non-finite action came since check() (0-d bool)
        self._first: Any = None  # the first one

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
        if self.deferred and is_tensor(action):
            return self._deferred(action)
        prepared, bad = prepare_action(action, self.shape, self._nonfinite)
        if not self._warned and bool(bad.any()):
            self._warn(action)
        return prepared, bad

    def _warn(self, action: Any) -> None:
        self._warned = True
        log.warning("actions held NaN or infinite values (%s): those steps end "
                    "their episodes as physics errors (logged once per "
                    "environment)", describe_nonfinite(action))

    def _deferred(self, action: Any) -> tuple[Any, Any]:
        """The deferred call: the same kernels whatever the values, no host read."""
        _check_shape(action, self.shape)
        xp = array_namespace(action)
        bad = ~xp.isfinite(action).all(axis=-1)
        seen = bad.any()
        if self._pending is None:
            self._pending = xp.zeros_like(seen)
            self._first = xp.zeros_like(action)
        self._first = xp.where(seen & ~self._pending, action, self._first)
        self._pending = self._pending | seen
        prepared = xp.where(bad[..., None], xp.zeros_like(action), action)
        return xp.clip(prepared, ACTION_LOW, ACTION_HIGH), bad

    def check(self) -> None:
        """After deferred calls: one read of the device. Raises the ``"raise"``
        mode's ValueError, or logs the ``"physics_error"`` mode's warning (once per
        gate), if an action since the last check held NaN or an infinity, naming the
        first such action's environments and elements."""
        pending, first = self._pending, self._first
        self.discard()
        if pending is None or not bool(pending):
            return
        if self._nonfinite == "raise":
            raise nonfinite_error(first)
        if not self._warned:
            self._warn(first)

    def discard(self) -> None:
        """Forgets what deferred calls saw since the last :meth:`check`."""
        self._pending = self._first = None


__all__ = ["ACTION_HIGH", "ACTION_LOW", "ActionGate", "NONFINITE_ACTIONS",
           "check_nonfinite_mode", "describe_nonfinite", "nonfinite_error",
           "prepare_action"]
