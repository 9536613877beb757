"""The learning-rate schedule and the derived seeds."""

from __future__ import annotations

import pytest

from neural_homeostat.training.schedule import Stream, derive_seed, linear_lr


@pytest.mark.parametrize("iterations", [2, 3, 25, 500])
def test_the_learning_rate_is_exactly_lr_final_at_the_last_iteration(iterations):
    assert linear_lr(iterations - 1, iterations, 3e-4, 1e-5) == 1e-5


def test_the_learning_rate_starts_at_lr_and_falls_linearly():
    lrs = [linear_lr(k, 500, 3e-4, 1e-5) for k in range(500)]
    assert lrs[0] == 3e-4
    steps = [a - b for a, b in zip(lrs, lrs[1:])]
    assert all(s == pytest.approx((3e-4 - 1e-5) / 499, rel=1e-9) for s in steps)


def test_a_one_iteration_run_uses_the_initial_rate():
    assert linear_lr(0, 1, 3e-4, 1e-5) == 3e-4


def test_an_iteration_outside_the_run_is_refused():
    with pytest.raises(ValueError):
        linear_lr(500, 500, 3e-4, 1e-5)


def test_derived_seeds_are_pure_and_distinct_per_stream_and_iteration():
    assert derive_seed(7, Stream.TRAIN_ENV, 3) == derive_seed(7, Stream.TRAIN_ENV, 3)
    seeds = {derive_seed(s, stream, k) for s in (0, 1) for stream in Stream
             for k in range(20)}
    assert len(seeds) == 2 * len(Stream) * 20
    assert all(0 <= s < 2 ** 31 for s in seeds)
