"""Test-wide set-up: headless rendering before anything imports dm_control."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")


import pytest  # noqa: E402


@pytest.fixture
def interrupt_at(monkeypatch):
    """``interrupt_at(iteration, patch=monkeypatch)``: Ctrl-C at the start of
    ``iteration`` (0-based) of the next training run, as a user would press it."""
    from neural_homeostat.training import loop

    def arm(iteration: int, patch=monkeypatch) -> None:
        real = loop.linear_lr

        def lr(k, *args):
            if k == iteration:
                raise KeyboardInterrupt
            return real(k, *args)
        patch.setattr(loop, "linear_lr", lr)
    return arm
