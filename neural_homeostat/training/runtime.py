"""The run's surroundings: the kind of machine, torch's thread count, and Ctrl-C and
SIGTERM.

:func:`machine_kind` names the kind of machine whose floats a run repeats exactly (the
CPU's vendor and the capability its torch reports); a run records the kinds it ran on
in its checkpoint and says so when it resumes on another (docs/training.md, "What is
exact on which machine").

SIGTERM (what Slurm, systemd and ``kill`` send first) stops a run as Ctrl-C does: the
row and checkpoint being written are finished, the lock released, and the run says
where to resume; ``train.py`` then exits with 143 (128 + 15, "terminated": a scheduler
may requeue the job) instead of Ctrl-C's 130."""

from __future__ import annotations

import contextlib
import signal
import threading
from pathlib import Path

import torch

from neural_homeostat.runs.directory import resume_command
from neural_homeostat.runs.layout import last_checkpoint

CPUINFO = Path("/proc/cpuinfo")


def cpu_vendor() -> str:
    """``intel``, ``amd`` or ``other``, from the first ``vendor_id`` of /proc/cpuinfo."""
    try:
        text = CPUINFO.read_text()
    except OSError:
        return "other"
    for line in text.splitlines():
        if line.startswith("vendor_id"):
            vendor = line.split(":", 1)[1].strip()
            return {"GenuineIntel": "intel", "AuthenticAMD": "amd"}.get(vendor, "other")
    return "other"


def machine_kind() -> str:
    """The kind of machine whose floats a run repeats exactly: the CPU's vendor and the
    vectorised kernels its torch picks (``torch.backends.cpu.get_cpu_capability()``),
    e.g. ``amd-AVX512``, ``intel-AVX512``, ``amd-AVX2``. The capability alone does not
    name the kind: an AMD Zen 4 and an Intel Xeon both pick AVX512 and round apart
    (tests/training/test_golden_run.py)."""
    return f"{cpu_vendor()}-{torch.backends.cpu.get_cpu_capability()}"


_DEFAULT_THREADS = torch.get_num_threads()
"""Torch's own choice of intra-op threads, taken before anything changes it."""


class TrainingInterrupted(Exception):
    """Ctrl-C: the checkpoint of the last completed iteration is on disk."""

    exit_status = 130
    """What ``train.py`` exits with: 128 + SIGINT."""


class TrainingTerminated(TrainingInterrupted):
    """SIGTERM: as :class:`TrainingInterrupted`, the checkpoint is on disk."""

    exit_status = 128 + signal.SIGTERM


class Terminated(KeyboardInterrupt):
    """SIGTERM raised as an exception where it arrives (:func:`terminate_as_interrupt`
    and :func:`watch_ctrl_c`): it unwinds as a Ctrl-C does, releasing locks and
    removing a failed start's directory, and ``train.py`` exits with 143."""

    exit_status = 128 + signal.SIGTERM


def interrupted(run_dir: Path, iteration: int) -> TrainingInterrupted:
    """The error of a run stopped by Ctrl-C after ``iteration`` iterations."""
    return TrainingInterrupted(
        f"interrupted during iteration {iteration + 1}; the checkpoint of iteration "
        f"{iteration} is {last_checkpoint(run_dir)}; continue with "
        f"`{resume_command(run_dir)}`")


def stopped(run_dir: Path, iteration: int, signum: int | None) -> TrainingInterrupted:
    """The error of a run stopped by ``signum`` (SIGINT, SIGTERM; None: a
    ``KeyboardInterrupt`` that was no signal) after ``iteration`` iterations."""
    err = interrupted(run_dir, iteration)
    if signum == signal.SIGTERM:
        return TrainingTerminated(f"terminated (SIGTERM): {err}")
    return err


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
    """What :func:`watch_ctrl_c` yields: whether Ctrl-C (or SIGTERM) came, which
    (:attr:`signum`), and :meth:`held`, a block that either waits for."""

    def __init__(self) -> None:
        self._pressed = threading.Event()
        self._held = 0
        self._pending = False
        self.signum: int | None = None
        """The first signal that came: SIGINT or SIGTERM (None: none yet)."""

    def is_set(self) -> bool:
        """True once Ctrl-C was pressed (or SIGTERM came)."""
        return self._pressed.is_set()

    def _press(self, signum: int = signal.SIGINT) -> None:
        if self.signum is None:
            self.signum = signum
        self._pressed.set()
        if self._held:
            self._pending = True
            return
        raise self._interrupt()

    def _interrupt(self) -> KeyboardInterrupt:
        return Terminated() if self.signum == signal.SIGTERM else KeyboardInterrupt()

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
            raise self._interrupt()


@contextlib.contextmanager
def watch_ctrl_c():
    """Records a Ctrl-C (SIGINT) or a SIGTERM before it raises ``KeyboardInterrupt``
    (:class:`Terminated` for SIGTERM); yields a :class:`CtrlC`.

    Some library code turns the ``KeyboardInterrupt`` into another exception as it
    unwinds (TorchRL's loss does, inside a context manager); the record tells the loop
    that the user stopped the run. Off the main thread, signals cannot be watched and
    only ``KeyboardInterrupt`` itself is recognised.
    """
    watch = CtrlC()

    def handler(signum, frame):
        watch._press(signum)  # pylint: disable=protected-access

    try:
        previous = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    except ValueError:  # not the main thread
        yield watch
        return
    try:
        yield watch
    finally:
        for s, before in previous.items():
            signal.signal(s, before)


def raise_terminated(signum, frame) -> None:
    """A SIGTERM handler: raises :class:`Terminated` where the signal arrives."""
    raise Terminated()


@contextlib.contextmanager
def terminate_as_interrupt():
    """Runs the block with SIGTERM raising :class:`Terminated` (a
    ``KeyboardInterrupt``) instead of ending the process at once, so that locks are
    released and a failed start's directory is removed, as for a Ctrl-C. Off the
    main thread, nothing changes."""

    try:
        previous = signal.signal(signal.SIGTERM, raise_terminated)
    except ValueError:  # not the main thread
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


__all__ = ["CtrlC", "Terminated", "TrainingInterrupted", "TrainingTerminated",
           "cpu_vendor", "machine_kind", "interrupted", "raise_terminated", "stopped",
           "terminate_as_interrupt", "torch_threads", "watch_ctrl_c"]
