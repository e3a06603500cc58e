"""The ops of :func:`~lyapcert.verify.from_onnx`, each as the ONNX spec defines it.

Every value is either a constant (a numpy array: float64, or int64 for ONNX integer
tensors, which shapes, axes and indices are) or an SX row ``(1, k)`` that depends on the
state (a batch of one row; a tensor of one number of any rank is a ``(1, 1)`` SX). An op's
attributes arrive completed with the schema's defaults (:mod:`.from_onnx_spec`); anything an
op does not cover raises :class:`~lyapcert.errors.UnsupportedOnnxError` naming the attribute
or input and its value.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np

from ...errors import UnsupportedOnnxError
from .onnx_shape_ops import INT_TYPES, SHAPE_OPS, reshape_state
from .torch_ops import UNARY

#: The float element types (``onnx.TensorProto`` codes): numpy type and the relative
#: tolerance of the check against ONNX Runtime when it is the narrowest one in the graph.
FLOAT_TYPES = {1: (np.float32, 1e-5), 10: (np.float16, 1e-2), 11: (np.float64, 1e-9), 16: (np.float32, 1e-2)}


def _softplus(x: Any) -> Any:
    """ONNX Softplus ``log(1 + exp(x))``, as ``max(x, 0) + log1p(exp(-|x|))`` (no overflow)."""
    return ca.fmax(x, 0) + ca.log1p(ca.exp(-ca.fabs(x)))


#: Elementwise ops of one input, by ONNX op type (with attributes: :func:`evaluate`).
ELEMENTWISE: dict[str, Callable[[Any], Any]] = {
    "Tanh": UNARY["tanh"],
    "Relu": UNARY["relu"],
    "Sigmoid": UNARY["sigmoid"],
    "Softplus": _softplus,
    "Softsign": UNARY["softsign"],
    "Exp": UNARY["exp"],
    "Log": UNARY["log"],
    "Sqrt": UNARY["sqrt"],
    "Abs": UNARY["abs"],
    "Neg": UNARY["neg"],
    "Sin": UNARY["sin"],
    "Cos": UNARY["cos"],
    "Reciprocal": lambda v: 1.0 / v,
}
#: Elementwise ops of two inputs, with ONNX (numpy) broadcasting of a constant.
BINARY: dict[str, Callable[[Any, Any], Any]] = {
    "Add": lambda a, b: a + b,
    "Sub": lambda a, b: a - b,
    "Mul": lambda a, b: a * b,
    "Div": lambda a, b: a / b,
}


def evaluate(onnx: Any, op: str, args: list, attrs: dict) -> Any:
    """The value of one node of type ``op`` from its inputs ``args`` (None where omitted)."""
    if op == "Constant":
        return constant_attribute(onnx, attrs)
    if op in ("Identity", "Dropout", "Flatten", "Cast"):
        return _pass_through(op, args, attrs)
    if op in ELEMENTWISE:
        return _map(ELEMENTWISE[op], args[0])
    if op == "LeakyRelu":
        alpha = float(attrs["alpha"])
        return _map(lambda v: ca.fmax(v, 0) + alpha * ca.fmin(v, 0), args[0])
    if op == "Elu":
        alpha = float(attrs["alpha"])
        return _map(lambda v: ca.if_else(v > 0, v, alpha * ca.expm1(v)), args[0])
    if op == "Clip":
        lo = _optional(args, 1, attrs.get("min", -np.inf))
        hi = _optional(args, 2, attrs.get("max", np.inf))
        lo, hi = _number(lo, "Clip min"), _number(hi, "Clip max")
        return _map(lambda v: ca.fmin(ca.fmax(v, lo), hi), args[0])
    if op in BINARY:
        return _binary(op, args[0], args[1])
    if op == "Pow":
        if not _symbolic(args[0]) and _integer(args[0]):
            raise UnsupportedOnnxError("from_onnx: Pow of an integer tensor is not covered")
        p = _number(args[1], "the exponent of Pow")
        return _map(lambda v: v * v if p == 2 else ca.power(v, p), args[0])
    if op in ("Gemm", "MatMul"):
        return _gemm(op, args, attrs)
    if op in ("ReduceSum", "ReduceMean"):
        return _reduce(op, args, attrs)
    if op == "Concat":
        return _concat(args, attrs)
    if op == "Gather":
        return _gather(args, attrs)
    if op == "Slice":
        return _slice(args, attrs)
    if op in SHAPE_OPS:
        return SHAPE_OPS[op](args, attrs)
    return _reshape(op, args, attrs)


def _optional(args: list, k: int, default: Any) -> Any:
    return args[k] if len(args) > k and args[k] is not None else default


def _symbolic(v: Any) -> bool:
    return isinstance(v, (ca.SX, ca.MX))


def _integer(v: Any) -> bool:
    return np.issubdtype(np.asarray(v).dtype, np.integer) or np.asarray(v).dtype == bool


def _pass_through(op: str, args: list, attrs: dict) -> Any:
    """Identity, Dropout (inference: ``training_mode`` absent or a constant false), Flatten,
    Cast (to a float type: the identity on the state, read as a real-number function; a
    constant is rounded to the target type as ONNX Runtime rounds it)."""
    v = args[0]
    if op == "Dropout":
        mode = _optional(args, 2, np.asarray(False))
        if _symbolic(mode) or np.asarray(mode).size != 1 or bool(np.asarray(mode).reshape(())):
            raise UnsupportedOnnxError(
                "from_onnx: Dropout with training_mode not a constant false is not covered (random)"
            )
    if op == "Cast":
        if attrs["to"] in INT_TYPES and not _symbolic(v):  # shape arithmetic, folded
            return as_constant(np.asarray(v).astype(INT_TYPES[attrs["to"]]))
        if attrs["to"] not in FLOAT_TYPES:
            raise UnsupportedOnnxError(
                f"from_onnx: Cast with to={attrs['to']} is not covered (float types {sorted(FLOAT_TYPES)} only)"
            )
        if not _symbolic(v):
            return np.asarray(np.asarray(v).astype(FLOAT_TYPES[attrs["to"]][0]), dtype=np.float64)
    if op == "Flatten":
        if not _symbolic(v):
            a = np.asarray(v)
            axis = attrs["axis"] + a.ndim if attrs["axis"] < 0 else attrs["axis"]
            return a.reshape(int(np.prod(a.shape[:axis], dtype=np.int64)), -1)
        if attrs["axis"] != 1:
            raise UnsupportedOnnxError(
                f"from_onnx: Flatten with axis={attrs['axis']} on the state is not covered (only axis 1)"
            )
    return v


def _map(f: Callable[[Any], Any], v: Any) -> Any:
    """``f`` elementwise: on an SX row, or on a constant (through a DM, the same formula)."""
    if _symbolic(v):
        return f(v)
    a = np.asarray(v, dtype=float)
    return np.array(f(ca.DM(a.reshape(1, -1))), dtype=float).reshape(a.shape)


def _row(c: np.ndarray, width: int) -> Any:
    """A constant broadcast against a ``(1, width)`` row, as ONNX (numpy) broadcasting reads it."""
    c = np.asarray(c, dtype=float)
    if c.size == 1 and c.ndim <= 2:
        return float(c.reshape(()))
    if c.ndim > 2 or (c.ndim == 2 and c.shape[0] != 1) or c.shape[-1] not in (1, width):
        raise UnsupportedOnnxError(
            f"from_onnx: a constant of shape {c.shape} against a (batch, {width}) tensor is not covered"
        )
    return ca.DM(np.broadcast_to(c.reshape(1, -1), (1, width)))


def _binary(op: str, a: Any, b: Any) -> Any:
    f = BINARY[op]
    if not _symbolic(a) and not _symbolic(b):
        if _integer(a) and _integer(b):
            if op == "Div":
                raise UnsupportedOnnxError("from_onnx: Div of integer tensors (truncating) is not covered")
            return f(np.asarray(a, dtype=np.int64), np.asarray(b, dtype=np.int64))
        return f(np.asarray(a, dtype=float), np.asarray(b, dtype=float))
    if _symbolic(a) and _symbolic(b):
        if a.shape != b.shape and a.numel() != 1 and b.numel() != 1:
            raise UnsupportedOnnxError(
                f"from_onnx: broadcasting a {a.shape} tensor against a {b.shape} one is not covered"
            )
        return f(a, b)
    if _symbolic(a):
        return f(a, _row(b, a.shape[1]))
    return f(_row(a, b.shape[1]), b)


def _number(v: Any, what: str) -> float:
    if _symbolic(v) or np.asarray(v).size != 1:
        raise UnsupportedOnnxError(f"from_onnx: {what} must be a constant number")
    return float(np.asarray(v).reshape(()))


def _gemm(op: str, args: list, attrs: dict) -> Any:
    """``Gemm``: ``alpha A' B' + beta C``; ``MatMul``: ``A B`` (numpy's rules for 1-D operands)
    -- the state times a constant, or constants."""
    a, b = args[0], args[1]
    if _symbolic(b):
        raise UnsupportedOnnxError(f"from_onnx: {op} with the state as its second operand is not covered (only x @ W)")
    b = np.asarray(b, dtype=float)
    if op == "Gemm":
        if attrs["transA"]:
            if _symbolic(a):
                raise UnsupportedOnnxError("from_onnx: Gemm with transA=1 on the state is not covered")
            a = np.asarray(a).T
        b = b.T if attrs["transB"] else b
    if not _symbolic(a):
        y = np.asarray(a, dtype=float) @ b
    elif b.ndim > 2:
        raise UnsupportedOnnxError(f"from_onnx: {op} of the state with a constant of shape {b.shape} is not covered")
    else:
        y = ca.mtimes(a, ca.DM(b.reshape(b.shape[0], -1)))
    if op == "Gemm":
        y = float(attrs["alpha"]) * y
        c = _optional(args, 2, None)
        if c is not None:
            beta = float(attrs["beta"])
            if _symbolic(c):
                if c.shape != y.shape and c.numel() != 1:
                    raise UnsupportedOnnxError(
                        f"from_onnx: Gemm's C of shape {c.shape} against {y.shape} is not covered"
                    )
                return y + beta * c
            c = beta * np.asarray(c, dtype=float)
            y = y + (_row(c, y.shape[1]) if _symbolic(y) else c)
    return y


def _axes(args: list, attrs: dict, k: int = 1) -> list[int] | None:
    """The axes, from input ``k`` (opset 13+/18+) or the ``axes`` attribute; None if neither."""
    given = _optional(args, k, None)
    if given is not None:
        if _symbolic(given):
            raise UnsupportedOnnxError("from_onnx: axes computed from the state are not covered")
        return [int(v) for v in np.asarray(given).ravel()]
    axes = attrs.get("axes")
    return None if axes is None else [int(v) for v in axes]


def _reduce(op: str, args: list, attrs: dict) -> Any:
    """ReduceSum/ReduceMean: over ``axes``; no axes (or empty) means every axis, or the
    identity when ``noop_with_empty_axes`` is 1."""
    v, axes = args[0], _axes(args, attrs)
    if not axes:
        if attrs.get("noop_with_empty_axes", 0):
            return v
        axes = None
    if not _symbolic(v):
        a = np.asarray(v, dtype=float)
        red = np.sum if op == "ReduceSum" else np.mean
        return red(a, axis=None if axes is None else tuple(axes), keepdims=bool(attrs["keepdims"]))
    if axes is not None and not set(axes) <= {1, -1}:
        raise UnsupportedOnnxError(f"from_onnx: {op} over axes {list(axes)} is not covered (only the feature axis)")
    s = ca.sum2(v)
    return s / v.shape[1] if op == "ReduceMean" else s


def _concat(args: list, attrs: dict) -> Any:
    if not any(_symbolic(a) for a in args):
        if all(_integer(a) for a in args):  # shape arithmetic stays int64
            return np.concatenate([np.asarray(a, dtype=np.int64) for a in args], axis=attrs["axis"])
        return np.concatenate([np.asarray(a, dtype=float) for a in args], axis=attrs["axis"])
    if attrs["axis"] not in (1, -1):
        raise UnsupportedOnnxError(
            f"from_onnx: Concat with axis={attrs['axis']} is not covered (only the feature axis)"
        )
    parts = [a if _symbolic(a) else ca.DM(np.asarray(a, dtype=float).reshape(1, -1)) for a in args]
    return ca.horzcat(*parts)


def _gather(args: list, attrs: dict) -> Any:
    """Gather with constant indices: on constants as numpy; on the state's feature axis."""
    v, axis = args[0], int(attrs["axis"])
    if _symbolic(args[1]):
        raise UnsupportedOnnxError("from_onnx: Gather with indices computed from the state is not covered")
    idx = np.asarray(args[1]).astype(np.int64)
    if not _symbolic(v):
        a = np.asarray(v)
        n = a.shape[axis] if -a.ndim <= axis < a.ndim else None
        if n is None or (idx.size and (idx.min() < -n or idx.max() >= n)):
            raise UnsupportedOnnxError(
                f"from_onnx: Gather indices {idx.ravel().tolist()} on axis {axis} out of range for a constant "
                f"of shape {a.shape} (expected indices in [-{n}, {n}) on an axis of the tensor)"
            )
        return np.take(a, idx, axis=axis)
    if axis not in (1, -1) or idx.ndim > 1:
        raise UnsupportedOnnxError(
            f"from_onnx: Gather with axis={axis} and indices of shape {idx.shape} on the state is "
            f"not covered (only constant scalar or 1-D indices on the feature axis)"
        )
    k = v.shape[1]
    if not idx.size:
        raise UnsupportedOnnxError("from_onnx: a Gather of the state that keeps no column is not covered")
    if idx.min() < -k or idx.max() >= k:
        raise UnsupportedOnnxError(f"from_onnx: Gather indices {idx.ravel().tolist()} out of range for {k} columns")
    cols = [int(i) % k for i in idx.ravel()]
    return v[0, cols[0]] if idx.ndim == 0 else v[0, cols]


def slice_indices(n: int, start: int, end: int, step: int) -> list[int]:
    """The indices ONNX Slice keeps of an axis of length ``n`` (negative values count from
    the end; starts and ends clamped to ``[0, n]``, or to ``[0, n-1]`` and ``[-1, n-1]`` for a
    negative step)."""
    if step == 0:
        raise UnsupportedOnnxError("from_onnx: Slice with a step of 0 is not defined")
    if step < 0 and int(end) == 2**63 - 1:
        raise UnsupportedOnnxError(
            "from_onnx: Slice with a negative step and end INT64_MAX is not covered (the spec "
            "reads it as an empty slice, ONNX Runtime as one to the first element)"
        )
    start, end = (int(v) + n if int(v) < 0 else int(v) for v in (start, end))
    if step > 0:
        start, end = min(max(start, 0), n), min(max(end, 0), n)
    else:
        start, end = min(max(start, 0), n - 1), min(max(end, -1), n - 1)
    return list(range(start, end, int(step)))


def _slice(args: list, attrs: dict) -> Any:
    """Slice (constant starts, ends, axes, steps: inputs from opset 10, attributes before)."""
    v = args[0]
    params = args[1:5] if len(args) > 1 else [attrs.get("starts"), attrs.get("ends"), attrs.get("axes"), None]
    params = list(params) + [None] * (4 - len(params))
    if any(_symbolic(p) for p in params):
        raise UnsupportedOnnxError(
            "from_onnx: Slice with starts, ends, axes or steps computed from the state is not covered"
        )
    starts, ends = (np.asarray(p, dtype=np.int64).ravel() for p in params[:2])
    axes = np.asarray(params[2], dtype=np.int64).ravel() if params[2] is not None else np.arange(len(starts))
    steps = np.asarray(params[3], dtype=np.int64).ravel() if params[3] is not None else np.ones(len(starts), np.int64)
    if not _symbolic(v):
        a = np.asarray(v)
        for st, en, ax, sp in zip(starts, ends, axes, steps):
            a = np.take(a, slice_indices(a.shape[int(ax)], int(st), int(en), int(sp)), axis=int(ax))
        return a
    # the whole batch axis (``x[0:]``: start 0, end INT64_MAX, step 1) is the identity at any batch
    whole = np.isin(axes, (0, -2)) & (starts == 0) & (ends == 2**63 - 1) & (steps == 1)
    starts, ends, axes, steps = starts[~whole], ends[~whole], axes[~whole], steps[~whole]
    if not len(axes):
        return v
    if list(axes) not in ([1], [-1]):
        raise UnsupportedOnnxError(
            f"from_onnx: Slice over axes {axes.tolist()} of the state is not covered (only the feature axis)"
        )
    cols = slice_indices(v.shape[1], int(starts[0]), int(ends[0]), int(steps[0]))
    if not cols:
        raise UnsupportedOnnxError("from_onnx: a Slice of the state that keeps no column is not covered")
    return v[0, cols]


def _reshape(op: str, args: list, attrs: dict) -> Any:
    """``Reshape``, ``Squeeze``, ``Unsqueeze``: of a constant, as numpy; of the state, the
    identity on a single number (anything else is not covered)."""
    v = args[0]
    if _symbolic(v) and op == "Reshape" and v.numel() > 1:
        return reshape_state(v, args[1], attrs)
    if _symbolic(v):
        if v.numel() == 1:
            return v
        raise UnsupportedOnnxError(
            f"from_onnx: {op} of a (batch, {v.shape[1]}) tensor is not covered (only of one number)"
        )
    a = np.asarray(v)
    if op == "Reshape":
        shape = [int(s) for s in np.asarray(args[1]).ravel()]
        if not attrs.get("allowzero", 0):
            shape = [a.shape[i] if s == 0 else s for i, s in enumerate(shape)]
        return a.reshape(shape)
    axes = _axes(args, attrs)
    if op == "Squeeze":
        return np.squeeze(a) if not axes else np.squeeze(a, axis=tuple(axes))
    if axes is None:
        raise UnsupportedOnnxError("from_onnx: Unsqueeze without axes")
    return np.expand_dims(a, tuple(axes))


def constant_attribute(onnx: Any, attrs: dict) -> np.ndarray:
    """A Constant node's value: float tensors as float64, integer tensors as int64."""
    if "value" in attrs:
        return as_constant(onnx.numpy_helper.to_array(attrs["value"]))
    if "value_float" in attrs:
        return np.asarray(float(attrs["value_float"]))
    if "value_floats" in attrs:
        return np.asarray(attrs["value_floats"], dtype=np.float64)
    if "value_int" in attrs:
        return np.asarray(int(attrs["value_int"]), dtype=np.int64)
    if "value_ints" in attrs:
        return np.asarray(attrs["value_ints"], dtype=np.int64)
    raise UnsupportedOnnxError(f"from_onnx: a Constant with attributes {sorted(attrs)} is not covered")


def as_constant(a: np.ndarray) -> np.ndarray:
    """A stored tensor as float64 (floats) or int64 (integers and booleans)."""
    a = np.asarray(a)
    if np.issubdtype(a.dtype, np.integer) or a.dtype == bool:
        return a.astype(np.int64)
    if not np.issubdtype(a.dtype, np.floating):
        raise UnsupportedOnnxError(f"from_onnx: a constant tensor of numpy type {a.dtype} is not covered")
    return a.astype(np.float64)
