"""Shape arithmetic of :func:`~lyapcert.verify.from_onnx`, folded to constants at conversion time.

Exporters write a dynamic batch dimension as a subgraph on shapes: ``Shape`` of a tensor,
``Gather``/``Slice``/``Concat``/``Unsqueeze``/``Cast``/``Mul``/``Add`` on the int64 result, and
``ConstantOfShape``/``Reshape``/``Expand`` consuming it. The state is rebuilt as a batch of one
row, so every shape is known: ``Shape`` of the state's ``(1, k)`` row is the constant
``[1, k]`` and the rest of the subgraph is evaluated as numpy (:mod:`.onnx_ops` keeps integer
tensors int64). A folding error changes a value, and the converter's check against ONNX Runtime
(at random points, batch one) refuses it; a shape the state cannot take (``Reshape`` to
anything but ``(1, k)``, ``Expand`` to more rows) is refused here by name and value.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np

from ...errors import UnsupportedOnnxError

#: The integer element types (``onnx.TensorProto`` codes) a ``Cast`` of a constant may target.
INT_TYPES = {
    2: np.uint8,
    3: np.int8,
    4: np.uint16,
    5: np.int16,
    6: np.int32,
    7: np.int64,
    9: np.bool_,
    12: np.uint32,
    13: np.uint64,
}


def _symbolic(v: Any) -> bool:
    return isinstance(v, (ca.SX, ca.MX))


def _shape_of(v: Any) -> tuple[int, ...]:
    return (1, int(v.shape[1])) if _symbolic(v) else tuple(np.asarray(v).shape)


def _int_shape(v: Any, what: str) -> list[int]:
    if _symbolic(v):
        raise UnsupportedOnnxError(f"from_onnx: {what} computed from the state is not covered")
    a = np.asarray(v)
    if not (np.issubdtype(a.dtype, np.integer) or a.dtype == bool) or a.ndim > 1:
        raise UnsupportedOnnxError(f"from_onnx: {what} must be a 1-D integer tensor; got {a.dtype} of shape {a.shape}")
    return [int(s) for s in a.ravel()]


def _shape(args: list, attrs: dict) -> np.ndarray:
    """``Shape`` (``start``/``end`` from opset 15, clamped to the rank as the spec says)."""
    dims = _shape_of(args[0])
    r = len(dims)
    start, end = int(attrs.get("start", 0)), attrs.get("end")
    end = r if end is None else int(end)
    start, end = (min(max(s + r if s < 0 else s, 0), r) for s in (start, end))
    return np.asarray(dims[start:end], dtype=np.int64)


def _constant_of_shape(args: list, attrs: dict) -> np.ndarray:
    """``ConstantOfShape``: ``value`` (one element; default float 0) repeated to the shape."""
    shape = _int_shape(args[0], "the shape of ConstantOfShape")
    if any(s < 0 for s in shape):
        raise UnsupportedOnnxError(f"from_onnx: ConstantOfShape with a negative dimension in {shape}")
    value = attrs.get("value")
    if value is None:
        fill = np.zeros(1, dtype=np.float64)
    else:
        import onnx.numpy_helper  # present: the converter required onnx before reading any node

        fill = np.asarray(onnx.numpy_helper.to_array(value)).ravel()
        if fill.size != 1:
            raise UnsupportedOnnxError(f"from_onnx: ConstantOfShape value of {fill.size} elements (the spec: one)")
    integer = np.issubdtype(fill.dtype, np.integer) or fill.dtype == bool
    return np.full(shape, fill[0], dtype=np.int64 if integer else np.float64)


def _expand(args: list, attrs: dict) -> Any:
    """``Expand``: numpy broadcasting of the input against the shape (bidirectional)."""
    v, shape = args[0], _int_shape(args[1], "the shape of Expand")
    try:
        out = np.broadcast_shapes(_shape_of(v), tuple(shape))
    except ValueError:
        raise UnsupportedOnnxError(
            f"from_onnx: Expand of a {_shape_of(v)} tensor to {shape}: the shapes do not broadcast"
        ) from None
    if not _symbolic(v):
        return np.broadcast_to(np.asarray(v), out).copy()
    rest = [s for s in out[:-1] if s != 1]
    if rest or (v.shape[1] != out[-1] and v.shape[1] != 1):
        raise UnsupportedOnnxError(
            f"from_onnx: Expand of the state's (1, {v.shape[1]}) row to {list(out)} is not covered "
            f"(only along the feature axis)"
        )
    return v if v.shape[1] == out[-1] else ca.repmat(v, 1, int(out[-1]))


def reshape_state(v: Any, shape: Any, attrs: dict) -> Any:
    """``Reshape`` of the state's ``(1, k)`` row: covered when the target resolves to ``(1, k)``
    (``0`` copies the input's dimension unless ``allowzero``; one ``-1`` is inferred)."""
    target, k = _int_shape(shape, "the shape of Reshape"), int(v.shape[1])
    dims = (1, k)
    if not attrs.get("allowzero", 0):
        target = [dims[i] if s == 0 and i < 2 else s for i, s in enumerate(target)]
    if target.count(-1) == 1:
        known = int(np.prod([s for s in target if s != -1], dtype=np.int64))
        target = [k // known if s == -1 and known and k % known == 0 else s for s in target]
    if target != [1, k]:
        raise UnsupportedOnnxError(
            f"from_onnx: Reshape of the state's (batch, {k}) tensor to {_int_shape(shape, 'shape')} is not "
            f"covered (only to (batch, {k}), read at batch 1 as (1, {k}))"
        )
    return v


def _equal(args: list, attrs: dict) -> np.ndarray:
    """``Equal`` of constants (torch writes it on shapes to resolve ``-1`` in ``expand``)."""
    if any(_symbolic(a) for a in args):
        raise UnsupportedOnnxError("from_onnx: Equal of the state is not covered (only of constants)")
    return np.equal(np.asarray(args[0]), np.asarray(args[1])).astype(np.int64)


def _where(args: list, attrs: dict) -> np.ndarray:
    """``Where`` of constants: ``X`` where the condition holds, else ``Y`` (numpy broadcasting)."""
    if any(_symbolic(a) for a in args):
        raise UnsupportedOnnxError("from_onnx: Where on the state is not covered (only on constants)")
    x, y = np.asarray(args[1]), np.asarray(args[2])
    return np.where(np.asarray(args[0]).astype(bool), x, y).astype(np.result_type(x, y))


#: The shape ops, by ONNX op type: ``(args, attrs) -> value``.
SHAPE_OPS: dict[str, Callable[[list, dict], Any]] = {
    "Shape": _shape,
    "ConstantOfShape": _constant_of_shape,
    "Expand": _expand,
    "Equal": _equal,
    "Where": _where,
}
