"""Per-iteration schedules: the learning rate and the seeds (SPEC 5)."""

from __future__ import annotations

import enum

import numpy as np


def linear_lr(iteration: int, iterations: int, lr: float, lr_final: float) -> float:
    """Learning rate of iteration ``iteration`` (0-based) of ``iterations``.

    Linear from ``lr`` at the first iteration to exactly ``lr_final`` at the last one
    (``iterations - 1``); a one-iteration run uses ``lr``.
    """
    if not 0 <= iteration < iterations:
        raise ValueError(f"iteration {iteration} outside [0, {iterations})")
    if iterations == 1:
        return float(lr)
    f = iteration / (iterations - 1)
    # (1 - f) * lr + f * lr_final is exactly lr_final at f = 1 (unlike lr + f * delta).
    return float((1.0 - f) * lr + f * lr_final)


class Stream(enum.IntEnum):
    """Independent random streams derived from the run's seed."""

    INIT = 0
    """Network initialisation."""
    TRAIN_ENV = 1
    """Training environments (their episode draws)."""
    TRAIN_TORCH = 2
    """Action sampling and minibatch shuffling in an iteration."""
    EVAL_ENV = 3
    """Evaluation environments."""
    EVAL_TORCH = 4
    """Action sampling during an evaluation."""


def derive_seed(seed: int, stream: Stream, iteration: int = 0) -> int:
    """A 31-bit seed for ``stream`` at ``iteration``, a pure function of its arguments."""
    seq = np.random.SeedSequence([int(seed) & 0xFFFFFFFF, int(stream), int(iteration)])
    return int(seq.generate_state(1)[0] & 0x7FFFFFFF)


__all__ = ["Stream", "derive_seed", "linear_lr"]
