"""The one gate of actions (numpy for the CPU envs, torch for the GPU env): shape,
finiteness and the clip to [-1, 1], which leaves values inside the box bit for bit."""

import re

import numpy as np
import pytest
import torch

from neural_homeostat.homeostasis.actions import prepare_action

ARRAYS = {"numpy": np.asarray,
          "torch": lambda a: torch.as_tensor(np.asarray(a), dtype=torch.float64)}
each_array = pytest.mark.parametrize("array", ARRAYS.values(), ids=ARRAYS.keys())


def _numpy(a):
    return a.numpy() if isinstance(a, torch.Tensor) else np.asarray(a)


@each_array
def test_values_inside_the_box_pass_bit_for_bit(array):
    rs = np.random.RandomState(0)
    inside = np.concatenate([rs.uniform(-1, 1, (3, 6)),
                             [[-1.0, 1.0, 0.0, -0.0, 1e-300, -np.nextafter(1, 0)]]])
    out, bad = prepare_action(array(inside), (4, 6))
    np.testing.assert_array_equal(_numpy(out).view(np.int64), inside.view(np.int64))
    assert not _numpy(bad).any()


@each_array
def test_finite_values_outside_the_box_are_clipped_to_its_edge(array):
    out, _ = prepare_action(array([[1e6, -1e6, 1.5, -3.0, 0.25]]), (1, 5))
    np.testing.assert_array_equal(_numpy(out), [[1.0, -1.0, 1.0, -1.0, 0.25]])


@each_array
@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_a_nonfinite_value_raises_naming_its_environment_and_element(array, value):
    action = np.zeros((3, 4))
    action[2, 1] = value
    with pytest.raises(ValueError, match=r"NaN or infinite values \(environment 2: "
                                         r"elements \[1\]\)"):
        prepare_action(array(action), (3, 4))


@each_array
def test_in_physics_error_mode_the_nonfinite_rows_get_zeros_and_are_marked(array):
    action = np.full((3, 4), 0.5)
    action[1, 3] = np.nan
    out, bad = prepare_action(array(action), (3, 4), "physics_error")
    assert _numpy(bad).tolist() == [False, True, False]
    np.testing.assert_array_equal(_numpy(out), [[0.5] * 4, [0.0] * 4, [0.5] * 4])


@each_array
@pytest.mark.parametrize("shape", [(3,), (2, 3), (1, 4, 3)])
def test_a_wrong_shape_names_the_expected_and_the_given_one(array, shape):
    message = f"must have shape (1, 3), got {shape}"
    with pytest.raises(ValueError, match=re.escape(message)):
        prepare_action(array(np.zeros(shape)), (1, 3))


def test_one_environments_action_is_checked_alike():
    out, bad = prepare_action(np.array([2.0, -0.5]), (2,))
    np.testing.assert_array_equal(out, [1.0, -0.5])
    assert not bad
    with pytest.raises(ValueError, match=r"elements \[0\]"):
        prepare_action(np.array([np.nan, 0.0]), (2,))


def test_the_gate_warns_once_per_environment_and_checks_its_mode(caplog):
    import logging

    from neural_homeostat.homeostasis.actions import ActionGate
    with pytest.raises(ValueError, match="nonfinite_actions must be one of"):
        ActionGate((2, 3), "ignore")
    gate = ActionGate((2, 3))
    with pytest.raises(ValueError, match="NaN or infinite"):
        gate(np.array([[0.0, np.nan, 0.0], [0.0, 0.0, 0.0]]))
    gate.nonfinite = "physics_error"
    other = ActionGate((2, 3), "physics_error")
    with caplog.at_level(logging.WARNING, logger="neural_homeostat"):
        for _ in range(3):
            out, bad = gate(np.array([[0.0, np.nan, 0.0], [2.0, 0.0, 0.0]]))
        other(np.array([[np.inf, 0.0, 0.0], [0.0, 0.0, 0.0]]))
    assert bad.tolist() == [True, False] and out.tolist() == [[0, 0, 0], [1, 0, 0]]
    messages = [r.getMessage() for r in caplog.records]
    assert len(messages) == 2  # one per gate, not one per step
    assert "environment 0: elements [1]" in messages[0]
