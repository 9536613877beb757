"""The observation layout: sizes and order, declared once for every task."""

from __future__ import annotations

import numpy as np
import pytest

import neural_homeostat as nh
from neural_homeostat.homeostasis.observation import ObservationLayout


@pytest.mark.parametrize("task, size", [("trp", 69), ("thermal", 49), ("trp3", 90)])
def test_the_layout_of_each_task_has_the_spec_size(task, size):
    layout = ObservationLayout.of(nh.make_config(task))
    assert layout.size == size
    assert layout.n_proprio == 27


def test_interoception_comes_last():
    layout = ObservationLayout(n_kinds=2, n_bins=20, n_intero=2)
    flat = layout.flatten(np.zeros(27), np.zeros(40), np.array([0.5, -0.25]))
    assert flat.dtype == np.float32 and flat.shape == (69,)
    np.testing.assert_array_equal(flat[layout.interoception], [0.5, -0.25])


def test_proprioception_in_pieces_is_joined_in_order():
    layout = ObservationLayout(n_kinds=1, n_bins=3, n_intero=1)
    qpos, qvel = np.arange(26.0).reshape(2, 13), -np.arange(28.0).reshape(2, 14)
    flat = layout.flatten((qpos, qvel), np.ones((2, 3)), np.full((2, 1), 7.0))
    np.testing.assert_array_equal(flat[:, :13], qpos)
    np.testing.assert_array_equal(flat[:, 13:27], qvel)
    np.testing.assert_array_equal(flat[:, 27:30], 1.0)


def test_parts_of_the_wrong_size_are_refused():
    layout = ObservationLayout(n_kinds=2, n_bins=20, n_intero=2)
    with pytest.raises(ValueError, match="do not fit the layout"):
        layout.flatten(np.zeros(27), np.zeros(20), np.zeros(2))


def test_torch_parts_give_the_numpy_layouts_observation_on_their_device():
    import torch
    layout = ObservationLayout(n_kinds=2, n_bins=3, n_intero=2)
    rs = np.random.RandomState(0)
    parts = ((rs.randn(4, 13), rs.randn(4, 14).astype(np.float32)), rs.rand(4, 6),
             rs.randn(4, 2))
    expected = layout.flatten(*parts)
    got = layout.flatten(tuple(torch.from_numpy(p) for p in parts[0]),
                         torch.from_numpy(parts[1]), torch.from_numpy(parts[2]))
    assert isinstance(got, torch.Tensor) and got.dtype == torch.float32
    np.testing.assert_array_equal(got.numpy(), expected)
