"""``from_onnx(path)``: a network stored as ONNX as a CasADi function, for the verifiers.

The peers' tools (alpha-beta-CROWN, VNN-COMP benchmarks, LyZNet's exports) exchange their
networks as ONNX files. This converter reads the file with ``onnx`` (the ``export`` extra) and
rebuilds its graph, node by node, as an SX expression of one input ``x`` (a batch of one row,
``(1, dim)``), with the stored weights cast exactly to float64, under
:func:`~lyapcert.verify.problem.faithful_sx` (no on-the-fly simplification). The result is a
``casadi.Function`` ``R^dim -> R^m`` (``m = 1``: an energy ``V``; ``m = dim``: a field ``f``)
that :func:`~lyapcert.verify.certify` and :func:`~lyapcert.verify.largest_sublevel` accept.

Covered (:data:`COVERED`), in the default ONNX domain, as far as they act on the feature axis of
a ``(batch, features)`` tensor: ``Gemm`` (``alpha``, ``beta``, ``transB``; ``transA`` on
constants), ``MatMul`` (a row times a constant matrix), ``Add Sub Mul Div Pow`` (constant
exponent), ``Tanh Relu Sigmoid Softplus Softsign LeakyRelu Elu Exp Log Sqrt Abs Neg
Reciprocal Sin Cos Clip``, ``ReduceSum ReduceMean`` over the feature axis, ``Concat`` on the
feature axis, ``Gather`` and ``Slice`` of columns (constant indices, the feature axis),
``Identity Dropout Flatten Cast`` (to a float type), ``Constant``, and ``Reshape Squeeze
Unsqueeze`` of a single number. Softplus is ONNX's, ``log(1 + exp(x))`` with no
threshold (written ``max(x, 0) + log1p(exp(-|x|))``, the same real number without overflow).

Every node that is not covered is named in one :class:`~lyapcert.errors.UnsupportedOnnxError`
(its op type, name and domain), with the list of what is covered, before anything is built.

**What is certified.** The rebuilt function is the graph's real-number function of the stored
weights, evaluated in float64, like lyapcert's own CasADi twins. It is compared with ONNX
Runtime (the ``export`` extra) at ``check_points`` random points of ``check_box``, one row at a
time, and refused where they differ by more than :data:`RTOL` of the file's input type (float32
networks are checked to ``1e-5`` relative: ONNX Runtime rounds every operation to float32). A
certificate is then a statement about that real function; it says nothing about float32
rounding at run time.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable

import casadi as ca
import numpy as np

from ..errors import DimensionError, InvalidInputError, UnsupportedOnnxError
from ..optional import require
from .conversion_check import first_mismatch, sample_box
from .from_torch import UNARY
from .problem import faithful_sx
from .report_base import tag_source

#: Relative tolerance of the check against ONNX Runtime, by the graph input's element type
#: (``onnx.TensorProto`` codes: 1 float32, 10 float16, 11 float64, 16 bfloat16).
RTOL = {1: 1e-5, 10: 1e-2, 11: 1e-9, 16: 1e-2}


def _softplus(x: Any) -> Any:
    """ONNX Softplus ``log(1 + exp(x))``, as ``max(x, 0) + log1p(exp(-|x|))`` (no overflow)."""
    return ca.fmax(x, 0) + ca.log1p(ca.exp(-ca.fabs(x)))


#: Elementwise ops of one input, by ONNX op type (attributes read in :func:`_elementwise`).
ELEMENTWISE: dict[str, Callable[[Any], Any]] = {
    "Tanh": UNARY["tanh"], "Relu": UNARY["relu"], "Sigmoid": UNARY["sigmoid"], "Softplus": _softplus,
    "Softsign": UNARY["softsign"], "Exp": UNARY["exp"], "Log": UNARY["log"], "Sqrt": UNARY["sqrt"],
    "Abs": UNARY["abs"], "Neg": UNARY["neg"], "Sin": UNARY["sin"], "Cos": UNARY["cos"],
    "Reciprocal": lambda v: 1.0 / v,
}
#: Elementwise ops of two inputs, with ONNX (numpy) broadcasting of a constant.
BINARY: dict[str, Callable[[Any, Any], Any]] = {
    "Add": lambda a, b: a + b, "Sub": lambda a, b: a - b, "Mul": lambda a, b: a * b, "Div": lambda a, b: a / b,
}
#: Every op type covered.
COVERED = tuple(sorted(set(ELEMENTWISE) | set(BINARY) | {
    "Gemm", "MatMul", "Pow", "LeakyRelu", "Elu", "Clip", "ReduceSum", "ReduceMean", "Concat", "Identity", "Dropout",
    "Flatten", "Cast", "Constant", "Reshape", "Squeeze", "Unsqueeze", "Gather", "Slice"}))
_FLOAT_TYPES = (1, 10, 11, 16)


def from_onnx(model: Any, dim: int | None = None, output: str | None = None, name: str | None = None,
              check_box: Any = None, check_points: int = 256, seed: int = 0) -> Any:
    """The ``casadi.Function`` ``R^dim -> R^m`` that the ONNX graph computes on a batch of one row.

    Args:
        model: the path of an ``.onnx`` file, or an ``onnx.ModelProto``.
        dim: the state dimension; read from the graph input's last axis when that is fixed,
            and then it must agree.
        output: the graph output to convert (needed when there are several).
        name: the function's name (default: the graph's name).
        check_box: ``(lo, hi)`` in which the conversion is checked against ONNX Runtime
            (default ``[-1, 1]^dim``); check_points (256; 0 skips the check, and then nothing
            vouches that the reading is the file's), seed (0): how many random points, drawn how.

    Raises:
        MissingDependencyError: ``onnx`` (or, for the check, ``onnxruntime``) is not installed.
        UnsupportedOnnxError: some nodes are not covered (every one is named in the message).
        DimensionError: ``dim`` is missing or disagrees with the graph input.
        InvalidInputError: not an ONNX model, several inputs or outputs, or the rebuilt function
            differs from ONNX Runtime at a checked point.
    """
    (onnx,) = require("onnx", purpose="reading an ONNX file into the verifiers")
    proto = _load(onnx, model)
    graph = proto.graph
    weights = {t.name: onnx.numpy_helper.to_array(t).astype(np.float64) for t in graph.initializer}
    inputs = [i for i in graph.input if i.name not in weights]
    if len(inputs) != 1:
        raise InvalidInputError(f"from_onnx needs a graph with one input (the state); got {len(inputs)}: "
                                f"{[i.name for i in inputs]}")
    x_info, out_name = inputs[0], _output_name(graph, output)
    elem, dim = x_info.type.tensor_type.elem_type, _dimension(x_info, dim)
    uncovered = [f"{n.op_type} (node {n.name!r}{', domain ' + repr(n.domain) if n.domain not in ('', 'ai.onnx') else ''})"
                 for n in graph.node if n.op_type not in COVERED or n.domain not in ("", "ai.onnx")]
    if uncovered:
        raise UnsupportedOnnxError(f"from_onnx: {len(uncovered)} node{'s' if len(uncovered) > 1 else ''} not covered: "
                                   f"{', '.join(uncovered)}; covered op types: {', '.join(COVERED)}")
    with faithful_sx():
        x = ca.SX.sym("x", dim, 1)
        values: dict[str, Any] = {**weights, x_info.name: x.T}
        for node in graph.node:
            _run(onnx, node, values, dim)
        out = values[out_name]
        out = ca.SX(ca.DM(np.asarray(out, dtype=float))) if isinstance(out, np.ndarray) else ca.SX(out)
        fn = ca.Function(name or graph.name or "onnx_model", [x], [ca.reshape(out, out.numel(), 1)])
    if check_points:
        _check(proto, x_info.name, out_name, elem, fn, dim, check_box, check_points, seed)
    if isinstance(model, (str, Path)):  # reports about fn are bound to these bytes (report_base.binding)
        return tag_source(fn, Path(model).read_bytes(), "the ONNX file's bytes")
    return tag_source(fn, proto.SerializeToString(), "the serialised ONNX ModelProto")


def _load(onnx: Any, model: Any) -> Any:
    if isinstance(model, onnx.ModelProto):
        return model
    if isinstance(model, (str, Path)):
        path = Path(model)
        if not path.is_file():
            raise InvalidInputError(f"from_onnx: no such file {str(path)!r}")
        try:
            return onnx.load(str(path))
        except Exception as exc:  # onnx raises DecodeError and friends, not one class
            raise InvalidInputError(f"from_onnx: {str(path)!r} is not a readable ONNX file ({type(exc).__name__}: "
                                    f"{str(exc)[:200]})") from exc
    raise InvalidInputError(f"from_onnx needs a path or an onnx.ModelProto; got {type(model).__name__}")


def _output_name(graph: Any, output: str | None) -> str:
    names = [o.name for o in graph.output]
    if output is None:
        if len(names) != 1:
            raise InvalidInputError(f"from_onnx: the graph has {len(names)} outputs {names}; choose one with output=")
        return names[0]
    if output not in names:
        raise InvalidInputError(f"from_onnx: no graph output {output!r}; the outputs are {names}")
    return output


def _dimension(x_info: Any, dim: int | None) -> int:
    """The state dimension: ``dim``, checked against the input's fixed last axis if it has one."""
    shape = x_info.type.tensor_type.shape.dim
    fixed = int(shape[-1].dim_value) if len(shape) and shape[-1].HasField("dim_value") else None
    if x_info.type.tensor_type.elem_type not in _FLOAT_TYPES:
        raise InvalidInputError(f"from_onnx: the input {x_info.name!r} must be a float tensor; got ONNX element type "
                                f"{x_info.type.tensor_type.elem_type}")
    if dim is None:
        if fixed is None:
            raise DimensionError(f"from_onnx: the input {x_info.name!r} has no fixed last axis; pass dim=")
        return fixed
    if isinstance(dim, bool) or not isinstance(dim, (int, np.integer)) or dim < 1:
        raise DimensionError(f"from_onnx needs the state dimension dim >= 1; got {dim!r}")
    if fixed is not None and fixed != dim:
        raise DimensionError(f"from_onnx: dim={dim}, but the input {x_info.name!r} has last axis {fixed}")
    return int(dim)


def _run(onnx: Any, node: Any, values: dict[str, Any], dim: int) -> None:
    """Evaluate one node into ``values`` (constants stay numpy; anything touching ``x`` is SX)."""
    attrs = {a.name: onnx.helper.get_attribute_value(a) for a in node.attribute}
    args = [values[i] if i else None for i in node.input]
    try:
        result = _evaluate(onnx, node.op_type, args, attrs)
    except UnsupportedOnnxError as exc:
        raise UnsupportedOnnxError(f"{exc} (node {node.name!r})") from None
    except (RuntimeError, IndexError, TypeError, ValueError) as exc:  # casadi's and numpy's shape checks
        raise DimensionError(f"from_onnx: cannot rebuild node {node.name!r} ({node.op_type}) on a (1, {dim}) input: "
                             f"{str(exc).splitlines()[0][:200]}") from exc
    values[node.output[0]] = result


def _evaluate(onnx: Any, op: str, args: list, attrs: dict) -> Any:
    if op == "Constant":
        return _constant_attribute(onnx, attrs)
    if op in ("Identity", "Dropout", "Flatten", "Cast"):
        if op == "Cast" and attrs.get("to") not in _FLOAT_TYPES:
            raise UnsupportedOnnxError(f"from_onnx: Cast to ONNX element type {attrs.get('to')} is not covered (floats only)")
        if op == "Flatten" and attrs.get("axis", 1) != 1:
            raise UnsupportedOnnxError(f"from_onnx: Flatten with axis={attrs.get('axis')} is not covered (only axis 1)")
        return args[0]
    if op in ELEMENTWISE:
        return _map(ELEMENTWISE[op], args[0])
    if op == "LeakyRelu":
        alpha = float(attrs.get("alpha", 0.01))
        return _map(lambda v: ca.fmax(v, 0) + alpha * ca.fmin(v, 0), args[0])
    if op == "Elu":
        alpha = float(attrs.get("alpha", 1.0))
        return _map(lambda v: ca.if_else(v > 0, v, alpha * ca.expm1(v)), args[0])
    if op == "Clip":
        lo = args[1] if len(args) > 1 and args[1] is not None else attrs.get("min", -np.inf)
        hi = args[2] if len(args) > 2 and args[2] is not None else attrs.get("max", np.inf)
        return _map(lambda v: ca.fmin(ca.fmax(v, float(_number(lo, "Clip min"))), float(_number(hi, "Clip max"))), args[0])
    if op in BINARY:
        return _binary(BINARY[op], args[0], args[1])
    if op == "Pow":
        p = float(_number(args[1], "the exponent of Pow"))
        return _map(lambda v: v * v if p == 2 else ca.power(v, p), args[0])
    if op in ("Gemm", "MatMul"):
        return _gemm(op, args, attrs)
    if op in ("ReduceSum", "ReduceMean"):
        return _reduce(op, args, attrs)
    if op == "Concat":
        return _concat(args, attrs)
    if op in ("Gather", "Slice"):
        return _columns(op, args, attrs)
    return _reshape(op, args, attrs)


def _symbolic(v: Any) -> bool:
    return isinstance(v, (ca.SX, ca.MX))


def _map(f: Callable[[Any], Any], v: Any) -> Any:
    """``f`` elementwise: on an SX row, or on a constant (through a DM, the same formula)."""
    if _symbolic(v):
        return f(v)
    a = np.asarray(v, dtype=float)
    return np.array(f(ca.DM(a.reshape(1, -1))), dtype=float).reshape(a.shape)


def _row(c: np.ndarray, width: int) -> Any:
    """A constant broadcast against a ``(1, width)`` row, as ONNX (numpy) broadcasting reads it."""
    c = np.asarray(c, dtype=float)
    if c.size == 1:
        return float(c.reshape(()))
    if c.ndim > 2 or (c.ndim == 2 and c.shape[0] != 1) or c.shape[-1] not in (1, width):
        raise UnsupportedOnnxError(f"from_onnx: a constant of shape {c.shape} against a (batch, {width}) tensor is not covered")
    return ca.DM(np.broadcast_to(c.reshape(1, -1), (1, width)))


def _binary(f: Callable[[Any, Any], Any], a: Any, b: Any) -> Any:
    if not _symbolic(a) and not _symbolic(b):
        return f(np.asarray(a, dtype=float), np.asarray(b, dtype=float))
    if _symbolic(a) and _symbolic(b):
        if a.shape != b.shape and a.numel() != 1 and b.numel() != 1:
            raise UnsupportedOnnxError(f"from_onnx: broadcasting a {a.shape} tensor against a {b.shape} one is not covered")
        return f(a, b)
    if _symbolic(a):
        return f(a, _row(b, a.shape[1]))
    return f(_row(a, b.shape[1]), b)


def _number(v: Any, what: str) -> float:
    if _symbolic(v) or np.asarray(v).size != 1:
        raise UnsupportedOnnxError(f"from_onnx: {what} must be a constant number")
    return float(np.asarray(v).reshape(()))


def _gemm(op: str, args: list, attrs: dict) -> Any:
    """``Gemm``: ``alpha A' B' + beta C``; ``MatMul``: ``A B`` -- a row times a constant, or constants."""
    a, b = args[0], args[1]
    if op == "Gemm":
        if attrs.get("transA", 0):
            if _symbolic(a):
                raise UnsupportedOnnxError("from_onnx: Gemm with transA=1 on the state is not covered")
            a = np.asarray(a).T
        b = np.asarray(b).T if attrs.get("transB", 0) and not _symbolic(b) else b
    if _symbolic(b):
        raise UnsupportedOnnxError(f"from_onnx: {op} with the state as its second operand is not covered (only x @ W)")
    b = np.asarray(b, dtype=float)
    y = ca.mtimes(a, ca.DM(b.reshape(b.shape[0], -1))) if _symbolic(a) else np.asarray(a, dtype=float) @ b
    if op == "Gemm":
        y = float(attrs.get("alpha", 1.0)) * y
        if len(args) > 2 and args[2] is not None:
            c = float(attrs.get("beta", 1.0)) * np.asarray(args[2], dtype=float)
            y = y + (_row(c, y.shape[1]) if _symbolic(y) else c)
    return y


def _axes(args: list, attrs: dict) -> Any:
    if len(args) > 1 and args[1] is not None:
        return [int(v) for v in np.asarray(args[1]).ravel()]
    return attrs.get("axes")


def _reduce(op: str, args: list, attrs: dict) -> Any:
    v, axes = args[0], _axes(args, attrs)
    if axes is not None and len(axes) and not set(axes) <= {1, -1}:
        raise UnsupportedOnnxError(f"from_onnx: {op} over axes {list(axes)} is not covered (only the feature axis)")
    if not _symbolic(v):
        raise UnsupportedOnnxError(f"from_onnx: {op} of a constant is not covered")
    s = ca.sum2(v)
    return s / v.shape[1] if op == "ReduceMean" else s


def _concat(args: list, attrs: dict) -> Any:
    if attrs.get("axis") not in (1, -1):
        raise UnsupportedOnnxError(f"from_onnx: Concat on axis {attrs.get('axis')} is not covered (only the feature axis)")
    parts = [a if _symbolic(a) else ca.DM(np.asarray(a, dtype=float).reshape(1, -1)) for a in args]
    return ca.horzcat(*parts)


def _columns(op: str, args: list, attrs: dict) -> Any:
    """``Gather`` (constant indices) and ``Slice`` (constant starts, ends, steps) on the feature
    axis of the state; on constants, as numpy."""
    v = args[0]
    if op == "Gather":
        axis, idx = int(attrs.get("axis", 0)), np.asarray(args[1]).astype(np.int64)
        if not _symbolic(v):
            return np.take(np.asarray(v, dtype=float), idx, axis=axis)
        if axis not in (1, -1) or _symbolic(args[1]):
            raise UnsupportedOnnxError(f"from_onnx: Gather on axis {axis} of the state is not covered (only constant "
                                       f"indices on the feature axis)")
        cols = [int(i) % v.shape[1] for i in idx.ravel()]
        return v[0, cols[0]] if idx.ndim == 0 else v[0, cols]
    starts, ends = (np.asarray(a).astype(np.int64).ravel() for a in args[1:3])
    axes = np.asarray(args[3]).astype(np.int64).ravel() if len(args) > 3 and args[3] is not None else np.arange(len(starts))
    steps = np.asarray(args[4]).astype(np.int64).ravel() if len(args) > 4 and args[4] is not None else np.ones(len(starts), int)
    if not _symbolic(v):
        a = np.asarray(v, dtype=float)
        index = [slice(None)] * a.ndim
        for st, en, ax, sp in zip(starts, ends, axes, steps):
            index[int(ax)] = slice(int(st), int(en), int(sp))
        return a[tuple(index)]
    if list(axes) not in ([1], [-1]):
        raise UnsupportedOnnxError(f"from_onnx: Slice over axes {axes.tolist()} of the state is not covered (only the "
                                   f"feature axis)")
    cols = list(range(v.shape[1]))[slice(int(starts[0]), int(min(ends[0], 2**62)), int(steps[0]))]
    return v[0, cols]


def _reshape(op: str, args: list, attrs: dict) -> Any:
    """``Reshape``, ``Squeeze``, ``Unsqueeze``: of a constant, as numpy; of the state, the
    identity on a single number (anything else is not covered)."""
    v = args[0]
    if _symbolic(v):
        if v.numel() == 1:
            return v
        raise UnsupportedOnnxError(f"from_onnx: {op} of a (batch, {v.shape[1]}) tensor is not covered (only of one number)")
    a = np.asarray(v, dtype=float)
    if op == "Reshape":
        shape = [int(s) for s in np.asarray(args[1]).ravel()]
        return a.reshape([a.shape[i] if s == 0 else s for i, s in enumerate(shape)])
    axes = _axes(args, attrs)
    if op == "Squeeze":
        return np.squeeze(a) if not axes else np.squeeze(a, axis=tuple(axes))
    return np.expand_dims(a, tuple(axes))


def _constant_attribute(onnx: Any, attrs: dict) -> np.ndarray:
    if "value" in attrs:
        return onnx.numpy_helper.to_array(attrs["value"]).astype(np.float64)
    for key in ("value_float", "value_int"):
        if key in attrs:
            return np.asarray(float(attrs[key]))
    for key in ("value_floats", "value_ints"):
        if key in attrs:
            return np.asarray(attrs[key], dtype=float)
    raise UnsupportedOnnxError(f"from_onnx: a Constant with attributes {sorted(attrs)} is not covered")


def _check(proto: Any, x_name: str, out_name: str, elem: int, fn: Any, dim: int, check_box: Any, n: int, seed: int) -> None:
    """Refuse the conversion where it differs from ONNX Runtime at random points of the box."""
    (ort,) = require("onnxruntime", purpose="checking an ONNX file's conversion against ONNX Runtime",
                     alternative="or pass check_points=0 to skip the check")
    session = ort.InferenceSession(proto.SerializeToString(), providers=["CPUExecutionProvider"])
    dtype = {1: np.float32, 10: np.float16, 11: np.float64}.get(elem, np.float32)
    X = sample_box(dim, check_box, n, seed).astype(dtype)
    ref = np.array([np.asarray(session.run([out_name], {x_name: X[i:i + 1]})[0], dtype=float).ravel() for i in range(len(X))])
    got = np.array(fn.map(len(X))(X.astype(np.float64).T), dtype=float).T
    if ref.shape != got.shape:
        raise InvalidInputError(f"from_onnx: ONNX Runtime gives {ref.shape[1]} numbers per row, the rebuilt function "
                                f"{got.shape[1]}")
    rtol = RTOL.get(elem, 1e-5)
    i = first_mismatch(ref, got, rtol)
    if i is not None:
        raise InvalidInputError(f"from_onnx: the rebuilt function differs from ONNX Runtime at x = {X[i].tolist()}: "
                                f"ONNX Runtime {ref[i].tolist()}, CasADi {got[i].tolist()} (tolerance {rtol:g} relative)")
