"""The array module a homeostat computation runs on: numpy, or torch through a shim.

The homeostat core is written once against numpy's names (the array-API subset that
numpy 2 and torch share, plus the few below). :func:`array_namespace` returns numpy
for numpy arrays (and lists, scalars) and :data:`TORCH` for torch tensors, so the same
lines run on either. Torch is imported only when a tensor is seen: the package stays
simulator-free and torch-free on the numpy path.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np


class _TorchNamespace:
    """The numpy names the core uses, on torch tensors (float64 where numpy's would be).

    Only the functions whose torch spelling or result differs from numpy's are defined
    here; every other name is torch's own (``sum``, ``all``, ``abs``, ``sqrt``,
    ``atan2``, ``asin``, ``square``, ``einsum``, ``moveaxis``, ``clip``, ``stack``...).
    """

    def __init__(self) -> None:
        import torch
        self._torch = torch
        self.float64 = torch.float64
        self.int64 = torch.int64
        self.pi = float(np.pi)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._torch, name)

    def asarray(self, x, dtype=None, like=None):
        """``torch.asarray``; ``like`` puts a numpy array on that tensor's device."""
        device = like.device if like is not None else None
        return self._torch.asarray(x, dtype=dtype, device=device)

    def astype(self, x, dtype):
        return x.to(dtype)

    def where(self, condition, a, b):
        """``torch.where`` with Python numbers taken as float64 (numpy's promotion).

        The numbers become 0-d tensors filled on the device (``torch.full``), not
        copied from the host, which on a GPU would wait for the device."""
        t = self._torch
        like = condition
        if not t.is_tensor(a):
            a = t.full((), a, dtype=t.float64, device=like.device)
        if not t.is_tensor(b):
            b = t.full((), b, dtype=t.float64, device=like.device)
        return t.where(condition, a, b)

    def max(self, x, axis):
        return self._torch.amax(x, dim=axis)


@functools.lru_cache(maxsize=None)
def _torch_namespace() -> _TorchNamespace:
    return _TorchNamespace()


def is_tensor(x: Any) -> bool:
    """True for a torch tensor (without importing torch)."""
    return type(x).__module__.startswith("torch")


def array_namespace(*arrays: Any) -> Any:
    """numpy, or the torch shim when any of ``arrays`` is a torch tensor."""
    # Called several times per step on tiny batches: numpy arrays skip the test.
    for a in arrays:
        if type(a) is not np.ndarray and is_tensor(a):
            return _torch_namespace()
    return np


def asarray(xp: Any, x: Any, dtype: Any = None, like: Any = None) -> Any:
    """``x`` as an array of ``xp`` (on ``like``'s device for torch)."""
    if xp is np:
        return np.asarray(x, dtype=dtype)
    return xp.asarray(x, dtype=dtype, like=like)


_CONSTANTS: dict = {}
"""constant()'s device copies: key -> (the numpy array, a copy of its values, tensor)."""


def constant(xp: Any, x: np.ndarray, dtype: Any = None, like: Any = None) -> Any:
    """:func:`asarray` of a numpy array that a step reads again and again (a task's
    food kinds): for torch, copied to ``like``'s device once and reused while the
    array holds the same values, so that a step on a GPU does not copy it from the
    host (a copy that waits for the device) every time."""
    if xp is np or not isinstance(x, np.ndarray):
        return asarray(xp, x, dtype=dtype, like=like)
    device = like.device if like is not None else None
    key = (id(x), str(dtype), str(device))
    hit = _CONSTANTS.get(key)
    if hit is not None and hit[0] is x and np.array_equal(hit[1], x):
        return hit[2]
    tensor = xp.asarray(x, dtype=dtype, like=like)
    if len(_CONSTANTS) >= 256:  # arrays of worlds long gone: start afresh
        _CONSTANTS.clear()
    _CONSTANTS[key] = (x, np.array(x, copy=True), tensor)
    return tensor


__all__ = ["array_namespace", "asarray", "constant", "is_tensor"]
