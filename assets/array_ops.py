"""The array library the task computes with: numpy for numpy inputs, torch for tensors.

The task's math (kinematics, reference queries, rewards, observation) is written once against
a namespace ``xp`` with numpy's names. :func:`namespace` returns the ``numpy`` module itself
for numpy inputs, so that path runs exactly the numpy calls it always did, and for torch
tensors a :class:`TorchNamespace` bound to the tensors' device and floating dtype, which maps
the few numpy names torch lacks or spells differently and creates new arrays (``empty``,
``zeros``, ``eye``, ``asarray`` of Python data) on that device in that dtype. Everything else
(``sin``, ``exp``, ``arctan2``, ``einsum``, ...) is torch's function of the same name.

Nothing here imports torch (the layers below ``agents`` do not depend on it): a tensor can
only reach this module from a process that has imported torch, so it is taken from
``sys.modules``. It lives in ``assets`` because the kinematics and rotations there use it.
"""

from __future__ import annotations

import functools
import sys
from typing import Any

import numpy as np


def namespace(*arrays: Any) -> Any:
    """``numpy`` unless one of ``arrays`` is a torch tensor; then the torch namespace of the
    first floating tensor's device and dtype (of the first tensor's device and torch's
    default float dtype if none is floating)."""
    torch = sys.modules.get("torch")  # a tensor implies torch is imported already
    if torch is None:
        return np
    tensor = torch.Tensor
    first = None
    # A plain loop: this runs at every call of the task's functions, numpy ones included.
    for array in arrays:
        if isinstance(array, tensor):
            if array.is_floating_point():
                return torch_namespace(array.device, array.dtype)
            if first is None:
                first = array
    if first is None:
        return np
    return torch_namespace(first.device, torch.get_default_dtype())


def constant(xp: Any, table: np.ndarray) -> Any:
    """A constant numpy table (robot description, trunk corners) as ``xp`` computes with it:
    the table itself for numpy, else a tensor on the namespace's device, converted once."""
    if xp is np:
        return table
    return xp.constant(table)


@functools.lru_cache(maxsize=16)
def torch_namespace(device: Any, dtype: Any) -> TorchNamespace:
    """The (cached) :class:`TorchNamespace` of ``device`` and floating ``dtype``."""
    return TorchNamespace(device, dtype)


class _TorchLinalg:
    """``numpy.linalg`` names used by the task."""

    def __init__(self, torch: Any):
        self._torch = torch

    def norm(self, x: Any, axis: Any = None, keepdims: bool = False) -> Any:
        # Only vector norms (or the Frobenius norm of the flattened array) are used.
        return self._torch.linalg.vector_norm(x, dim=axis, keepdim=keepdims)


class TorchNamespace:
    """numpy-named functions over torch tensors on one device, new floats in one dtype."""

    def __init__(self, device: Any, dtype: Any):
        torch = sys.modules["torch"]
        self._torch = torch
        self.device = torch.device(device)
        self.dtype = dtype
        self.float32 = torch.float32
        self.float64 = torch.float64
        self.int64 = torch.int64
        self.linalg = _TorchLinalg(torch)
        self._constants: dict[int, tuple[np.ndarray, Any]] = {}

    def __getattr__(self, name: str) -> Any:
        # sin, cos, exp, abs, arccos, arctan2, floor, round, einsum, zeros_like, ...: torch
        # has them under numpy's name with numpy's meaning.
        return getattr(self._torch, name)

    def __repr__(self) -> str:
        return f"TorchNamespace({self.device}, {self.dtype})"

    # -- conversion ---------------------------------------------------------------------
    def _dtype(self, dtype: Any) -> Any:
        if dtype is None:
            return None
        if dtype is float:
            return self.dtype
        if dtype is int:
            return self._torch.int64
        if isinstance(dtype, self._torch.dtype):
            return dtype
        return getattr(self._torch, np.dtype(dtype).name)

    def asarray(self, x: Any, dtype: Any = None) -> Any:
        """A tensor on this device; Python or numpy floats come in this namespace's dtype
        (``dtype=float`` means that dtype too), so constants never promote float32 math."""
        dtype = self._dtype(dtype)
        if isinstance(x, self._torch.Tensor):
            x = x.to(self.device)
            return x if dtype is None else x.to(dtype)
        out = self._torch.as_tensor(np.asarray(x), device=self.device)
        if dtype is None and out.is_floating_point():
            dtype = self.dtype
        return out if dtype is None else out.to(dtype)

    def astype(self, x: Any, dtype: Any) -> Any:
        return x.to(self._dtype(dtype))

    def constant(self, table: np.ndarray) -> Any:
        """``table`` on this device (floats in this dtype), converted once per table."""
        entry = self._constants.get(id(table))
        if entry is None or entry[0] is not table:
            # Holding the table keeps its id from being reused by another array.
            entry = (table, self.asarray(table))
            self._constants[id(table)] = entry
        return entry[1]

    # -- creation: this device, this dtype ---------------------------------------------
    def empty(self, shape: Any) -> Any:
        return self._torch.empty(tuple(shape), dtype=self.dtype, device=self.device)

    def zeros(self, shape: Any) -> Any:
        shape = (shape,) if isinstance(shape, int) else tuple(shape)
        return self._torch.zeros(shape, dtype=self.dtype, device=self.device)

    def eye(self, n: int) -> Any:
        return self._torch.eye(n, dtype=self.dtype, device=self.device)

    # -- numpy signatures torch spells differently ---------------------------------------
    def sum(self, x: Any, axis: Any = None, keepdims: bool = False) -> Any:
        if axis is None:
            return x.sum()
        return self._torch.sum(x, dim=axis, keepdim=keepdims)

    def mean(self, x: Any, axis: Any = None, keepdims: bool = False) -> Any:
        if axis is None:
            return x.mean()
        return self._torch.mean(x, dim=axis, keepdim=keepdims)

    def all(self, x: Any, axis: Any = None) -> Any:
        return x.all() if axis is None else self._torch.all(x, dim=axis)

    def any(self, x: Any, axis: Any = None) -> Any:
        return x.any() if axis is None else self._torch.any(x, dim=axis)

    def trace(self, x: Any, axis1: int = 0, axis2: int = 1) -> Any:
        return self._torch.diagonal(x, dim1=axis1, dim2=axis2).sum(-1)

    def stack(self, arrays: Any, axis: int = 0) -> Any:
        return self._torch.stack(list(arrays), dim=axis)

    def concatenate(self, arrays: Any, axis: int = 0) -> Any:
        return self._torch.cat(list(arrays), dim=axis)

    def repeat(self, x: Any, repeats: Any, axis: Any = None) -> Any:
        return self._torch.repeat_interleave(x, repeats, dim=axis)

    def flip(self, x: Any, axis: int) -> Any:
        return self._torch.flip(x, dims=(axis,))

    def cumsum(self, x: Any, axis: int) -> Any:
        return self._torch.cumsum(x, dim=axis)

    def broadcast_to(self, x: Any, shape: Any) -> Any:
        return self._torch.broadcast_to(x, tuple(shape))

    def _like(self, x: Any, value: Any) -> Any:
        if isinstance(value, self._torch.Tensor):
            return value.to(x.dtype)
        return self._torch.as_tensor(value, dtype=x.dtype, device=x.device)

    def clip(self, x: Any, low: Any, high: Any) -> Any:
        # torch.clamp wants both bounds numbers or both tensors; numpy takes either.
        return self._torch.clamp(x, self._like(x, low), self._like(x, high))

    def minimum(self, a: Any, b: Any) -> Any:
        return self._torch.minimum(a, self._like(a, b))

    def maximum(self, a: Any, b: Any) -> Any:
        return self._torch.maximum(a, self._like(a, b))

    def where(self, condition: Any, a: Any, b: Any) -> Any:
        return self._torch.where(condition, a, b)
