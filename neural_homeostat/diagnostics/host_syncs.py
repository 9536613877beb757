"""Counts the torch calls that would make the host wait for a GPU, on any device.

On a CUDA device some tensor operations block the Python thread until the device has
finished everything queued before them: reading a value into Python (``bool(t)``,
``if t.any():``, ``int(t)``, ``.item()``, ``.tolist()``), moving a tensor to the host
(``.cpu()``, ``.numpy()``), an operation whose output size depends on the values
(``nonzero``, indexing with a boolean mask, ``masked_select``, ``unique``), and
building a tensor from host data (``torch.as_tensor(numpy_array, device=...)``: a copy
from pageable memory, which waits on the stream). On a GPU each costs about the launch
queue's depth, which for the small kernels of an environment step can exceed the step.

:class:`HostSyncs` is a ``TorchFunctionMode`` that sees every torch call made between
its ``with`` and records those, with the line of the calling code outside torch. It
works on the CPU too (where none of them costs anything), so a test on warp's CPU
device can assert that the GPU path would not synchronise. It sees torch calls only:
a copy between two tensors on different devices (``dst[:] = cpu_tensor``) looks the
same as one on a single device and is not counted; neither is work inside warp.
"""

from __future__ import annotations

import collections
import os
import traceback
from typing import Any

import numpy as np
import torch
from torch.overrides import TorchFunctionMode

_T = torch.Tensor
READS = {_T.__bool__: "bool", _T.__int__: "int", _T.__float__: "float",
         _T.__index__: "index", _T.item: "item", _T.tolist: "tolist",
         _T.numpy: "numpy", _T.cpu: "cpu", _T.__array__: "__array__",
         _T.nonzero: "nonzero", torch.nonzero: "nonzero",
         _T.masked_select: "masked_select", torch.masked_select: "masked_select",
         _T.unique: "unique", torch.unique: "unique"}
"""Calls that read the device into the host, or whose output size needs its values."""
BUILDERS = {torch.as_tensor: "as_tensor", torch.asarray: "asarray",
            torch.tensor: "tensor", torch.from_numpy: "from_numpy"}
"""Calls that build a tensor; counted when their data is host data (not a tensor)."""
INDEXING = {_T.__getitem__: "getitem[bool mask]", _T.__setitem__: "setitem[bool mask]"}
"""Indexing, counted when an index is a boolean tensor (its size needs the values)."""

_TORCH_DIR = os.path.dirname(torch.__file__)
_HERE = os.path.abspath(__file__)


def _has_bool_mask(index: Any) -> bool:
    items = index if isinstance(index, tuple) else (index,)
    return any(isinstance(i, torch.Tensor) and i.dtype == torch.bool for i in items)


def _caller(depth: int = 3) -> str:
    """``file:line`` of the ``depth`` innermost frames outside torch and this module,
    innermost first."""
    found = []
    for frame in reversed(traceback.extract_stack()):
        path = os.path.abspath(frame.filename)
        if path != _HERE and not path.startswith(_TORCH_DIR):
            found.append(f"{os.path.relpath(path)}:{frame.lineno}")
            if len(found) == depth:
                break
    return " < ".join(found) or "?"


class HostSyncs(TorchFunctionMode):
    """``with HostSyncs() as syncs: ...``; then :attr:`calls` lists ``(what, where)``
    of every call that would synchronise on a GPU (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__()
        self.calls: list[tuple[str, str]] = []

    def __torch_function__(self, func, types, args=(), kwargs=None):
        kwargs = kwargs or {}
        name = READS.get(func)
        if name is None and func in BUILDERS and args:
            data = args[0]
            if not isinstance(data, torch.Tensor):
                name = BUILDERS[func] + ("[numpy]" if isinstance(data, np.ndarray)
                                         else "[python]")
        if name is None and func in INDEXING and len(args) > 1 and _has_bool_mask(
                args[1]):
            name = INDEXING[func]
        if name is not None:
            self.calls.append((name, _caller()))
        return func(*args, **kwargs)

    def __len__(self) -> int:
        return len(self.calls)

    def summary(self) -> str:
        """One line per call site: count, what, where (most frequent first)."""
        counts = collections.Counter(self.calls)
        return "\n".join(f"{n:5d}  {what:20s} {where}"
                         for (what, where), n in counts.most_common())


__all__ = ["HostSyncs"]
