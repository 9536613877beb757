"""The run's surroundings: torch's thread count, and Ctrl-C."""

from __future__ import annotations

import contextlib
import signal
import threading
from pathlib import Path

import torch

from neural_homeostat.cli import resume_command
from neural_homeostat.training import checkpoint as ckpt

_DEFAULT_THREADS = torch.get_num_threads()
"""Torch's own choice of intra-op threads, taken before anything changes it."""


class TrainingInterrupted(Exception):
    """Ctrl-C: the checkpoint of the last completed iteration is on disk."""


def interrupted(run_dir: Path, iteration: int) -> TrainingInterrupted:
    """The error of a run stopped by Ctrl-C after ``iteration`` iterations."""
    return TrainingInterrupted(
        f"interrupted during iteration {iteration + 1}; the checkpoint of iteration "
        f"{iteration} is {ckpt.checkpoint_dir(run_dir) / ckpt.LAST}; continue with "
        f"`{resume_command(run_dir)}`")


@contextlib.contextmanager
def torch_threads(n: int):
    """Runs the block with ``n`` torch threads (0: torch's default), then restores."""
    before = torch.get_num_threads()
    torch.set_num_threads(n if n > 0 else _DEFAULT_THREADS)
    try:
        yield
    finally:
        torch.set_num_threads(before)


class CtrlC:
    """What :func:`watch_ctrl_c` yields: whether Ctrl-C was pressed, and :meth:`held`,
    a block that a Ctrl-C waits for."""

    def __init__(self) -> None:
        self._pressed = threading.Event()
        self._held = 0
        self._pending = False

    def is_set(self) -> bool:
        """True once Ctrl-C was pressed."""
        return self._pressed.is_set()

    def _press(self) -> None:
        self._pressed.set()
        if self._held:
            self._pending = True
            return
        raise KeyboardInterrupt

    @contextlib.contextmanager
    def held(self):
        """Runs the block whole: a Ctrl-C pressed inside it raises ``KeyboardInterrupt``
        when the block ends (for writes that belong together, such as a metrics row and
        its checkpoint)."""
        self._held += 1
        try:
            yield
        finally:
            self._held -= 1
        if not self._held and self._pending:
            self._pending = False
            raise KeyboardInterrupt


@contextlib.contextmanager
def watch_ctrl_c():
    """Records a Ctrl-C (SIGINT) before it raises ``KeyboardInterrupt`` as usual;
    yields a :class:`CtrlC`.

    Some library code turns the ``KeyboardInterrupt`` into another exception as it
    unwinds (TorchRL's loss does, inside a context manager); the record tells the loop
    that the user stopped the run. Off the main thread, signals cannot be watched and
    only ``KeyboardInterrupt`` itself is recognised.
    """
    watch = CtrlC()

    def handler(signum, frame):
        watch._press()  # pylint: disable=protected-access

    try:
        previous = signal.signal(signal.SIGINT, handler)
    except ValueError:  # not the main thread
        yield watch
        return
    try:
        yield watch
    finally:
        signal.signal(signal.SIGINT, previous)


__all__ = ["CtrlC", "TrainingInterrupted", "interrupted", "torch_threads", "watch_ctrl_c"]
