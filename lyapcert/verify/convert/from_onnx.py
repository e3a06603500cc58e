"""``from_onnx(path)``: a network stored as ONNX as a CasADi function, for the verifiers.

The peers' tools (alpha-beta-CROWN, VNN-COMP benchmarks, LyZNet's exports) exchange their
networks as ONNX files. This converter reads the file with ``onnx`` (the ``export`` extra) and
rebuilds its graph, node by node, as an SX expression of one input ``x`` (a batch of one row,
``(1, dim)``), with the stored weights cast exactly to float64, under
:func:`~lyapcert.verify.core.problem.faithful_sx` (no on-the-fly simplification). The result is a
``casadi.Function`` ``R^dim -> R^m`` (``m = 1``: an energy ``V``; ``m = dim``: a field ``f``)
that :func:`~lyapcert.verify.certify` and :func:`~lyapcert.verify.largest_sublevel` accept.

Covered (:data:`COVERED`), in the default ONNX domain, as far as they act on the feature axis of
a ``(batch, features)`` tensor: ``Gemm`` (``alpha``, ``beta``, ``transB``; ``transA`` on
constants), ``MatMul`` (a row times a constant matrix), ``Add Sub Mul Div Pow`` (constant
exponent), ``Tanh Relu Sigmoid Softplus Softsign LeakyRelu Elu Exp Log Sqrt Abs Neg
Reciprocal Sin Cos Clip``, ``ReduceSum ReduceMean`` over the feature axis, ``Concat`` on the
feature axis, ``Gather`` and ``Slice`` of columns (constant indices, the feature axis),
``Identity Dropout Flatten Cast`` (to a float type), ``Constant``, ``Reshape Squeeze
Unsqueeze`` of a single number, ``Reshape`` of the state to ``(batch, features)``, and the shape
arithmetic of a dynamic batch dimension (``Shape ConstantOfShape Expand Equal Where`` and the
integer ops above, folded to constants at batch one: :mod:`.onnx_shape_ops`). Softplus is
ONNX's, ``log(1 + exp(x))`` with no threshold (written ``max(x, 0) + log1p(exp(-|x|))``, the
same real number without overflow).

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
from typing import Any

import casadi as ca
import numpy as np

from ...errors import DimensionError, InvalidInputError, UnsupportedOnnxError
from ...optional import require
from ..core.conversion_check import attach_recheck, first_mismatch, sample_box
from ..core.problem import faithful_sx
from ..core.report_base import tag_source
from .onnx_ops import FLOAT_TYPES, as_constant, evaluate
from .onnx_spec import COVERED, default_opset, node_attributes

#: Relative tolerance of the check against ONNX Runtime, by element type (``onnx.TensorProto``
#: codes: 1 float32, 10 float16, 11 float64, 16 bfloat16); the narrowest float type anywhere in
#: the graph (its input, weights, constants, Cast targets) sets it.
RTOL = {code: rtol for code, (_, rtol) in FLOAT_TYPES.items()}


def from_onnx(
    model: Any,
    dim: int | None = None,
    output: str | None = None,
    name: str | None = None,
    check_box: Any = None,
    check_points: int = 256,
    seed: int = 0,
) -> Any:
    """The ``casadi.Function`` ``R^dim -> R^m`` that the ONNX graph computes on a batch of one row.

    Args:
        model: the path of an ``.onnx`` file, or an ``onnx.ModelProto``.
        dim: the state dimension; read from the graph input's last axis when that is fixed,
            and then it must agree.
        output: the graph output to convert (needed when there are several).
        name: the function's name (default: the graph's name).
        check_box: ``(lo, hi)`` in which the conversion is checked against ONNX Runtime
            (default ``[-1, 1]^dim``; pass the box you will certify on); check_points (256; 0
            skips the check, and then nothing vouches that the reading is the file's), seed
            (0): how many random points, drawn how.

    Raises:
        MissingDependencyError: ``onnx`` (or, for the check, ``onnxruntime``) is not installed.
        UnsupportedOnnxError: some nodes are not covered (every one is named in the message),
            or a node sets an attribute or input to a value that is not covered (named with
            its value), or the opset is older than :data:`MIN_OPSET`.
        DimensionError: ``dim`` is missing or disagrees with the graph input.
        InvalidInputError: not an ONNX model, several inputs or outputs, or the rebuilt function
            differs from ONNX Runtime at a checked point.
    """
    (onnx,) = require("onnx", purpose="reading an ONNX file into the verifiers")
    proto = _load(onnx, model)
    graph = proto.graph
    weights = {t.name: as_constant(onnx.numpy_helper.to_array(t)) for t in graph.initializer}
    inputs = [i for i in graph.input if i.name not in weights]
    if len(inputs) != 1:
        raise InvalidInputError(
            f"from_onnx needs a graph with one input (the state); got {len(inputs)}: {[i.name for i in inputs]}"
        )
    x_info, out_name = inputs[0], _output_name(graph, output)
    dim = _dimension(x_info, dim)
    uncovered = [
        f"{n.op_type} (node {n.name!r}{', domain ' + repr(n.domain) if n.domain not in ('', 'ai.onnx') else ''})"
        for n in graph.node
        if n.op_type not in COVERED or n.domain not in ("", "ai.onnx")
    ]
    if uncovered:
        raise UnsupportedOnnxError(
            f"from_onnx: {len(uncovered)} node{'s' if len(uncovered) > 1 else ''} not covered: "
            f"{', '.join(uncovered)}; covered op types: {', '.join(COVERED)}"
        )
    opset = default_opset(onnx, proto)
    with faithful_sx():
        x = ca.SX.sym("x", dim, 1)
        values: dict[str, Any] = {**weights, x_info.name: x.T}
        for node in graph.node:
            _run(onnx, node, values, dim, opset)
        out = values[out_name]
        out = ca.SX(ca.DM(np.asarray(out, dtype=float))) if isinstance(out, np.ndarray) else ca.SX(out)
        fn = ca.Function(name or graph.name or "onnx_model", [x], [ca.reshape(out, out.numel(), 1)])
    rtol = max(RTOL[t] for t in _float_types(onnx, proto, x_info))

    def check(box: Any, n: int = check_points, seed: int = seed) -> None:
        _check(proto, x_info.name, out_name, x_info.type.tensor_type.elem_type, fn, dim, box, n, seed, rtol)

    if check_points:
        check(check_box)
    if isinstance(model, (str, Path)):  # reports about fn are bound to these bytes (report_base.binding)
        return tag_source(attach_recheck(fn, check), Path(model).read_bytes(), "the ONNX file's bytes")
    return tag_source(attach_recheck(fn, check), proto.SerializeToString(), "the serialised ONNX ModelProto")


def onnx_runtime(model: Any) -> tuple[Any, str, str, Any]:
    """ONNX Runtime's session of ``model`` (a path or an ``onnx.ModelProto`` with one input and
    one output; axes written ``0`` or ``-1`` made symbolic), its input's and output's names, and
    the numpy type of its input: how the file's own runtime computes it, for checking a
    counterexample (:func:`lyapcert.verify.vnnlib.proof.verify_onnx`)."""
    onnx, ort = require("onnx", "onnxruntime", purpose="running an ONNX file with ONNX Runtime")
    proto = _load(onnx, model)
    weights = {t.name for t in proto.graph.initializer}
    inputs = [i for i in proto.graph.input if i.name not in weights]
    if len(inputs) != 1:
        raise InvalidInputError(f"from_onnx needs a graph with one input (the state); got {len(inputs)}")
    elem = inputs[0].type.tensor_type.elem_type
    if elem not in FLOAT_TYPES:
        raise InvalidInputError(f"from_onnx: the input {inputs[0].name!r} must be a float tensor; got type {elem}")
    session = ort.InferenceSession(_dynamic_batch(proto).SerializeToString(), providers=["CPUExecutionProvider"])
    dtype = FLOAT_TYPES[elem][0] if elem != 16 else np.float32
    return session, inputs[0].name, _output_name(proto.graph, None), dtype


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
            raise InvalidInputError(
                f"from_onnx: {str(path)!r} is not a readable ONNX file ({type(exc).__name__}: {str(exc)[:200]})"
            ) from exc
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
    # a dim_value of 0 or -1 is how some exporters write a dynamic axis: not fixed
    fixed = int(shape[-1].dim_value) if len(shape) and shape[-1].HasField("dim_value") else None
    fixed = fixed if fixed is None or fixed > 0 else None
    if x_info.type.tensor_type.elem_type not in FLOAT_TYPES:
        raise InvalidInputError(
            f"from_onnx: the input {x_info.name!r} must be a float tensor; got ONNX element type "
            f"{x_info.type.tensor_type.elem_type}"
        )
    rank_known = x_info.type.tensor_type.HasField("shape")
    if rank_known and len(shape) != 2:
        raise DimensionError(
            f"from_onnx: the input {x_info.name!r} has rank {len(shape)}; expected (batch, dim) (rank 2)"
        )
    if rank_known and shape[0].HasField("dim_value") and shape[0].dim_value > 1:
        raise DimensionError(
            f"from_onnx: the input {x_info.name!r} has a fixed batch of {shape[0].dim_value}; from_onnx reads "
            f"a batch of one row (export with batch 1 or a dynamic batch axis)"
        )
    if dim is None:
        if fixed is None:
            raise DimensionError(f"from_onnx: the input {x_info.name!r} has no fixed last axis; pass dim=")
        return fixed
    if isinstance(dim, bool) or not isinstance(dim, (int, np.integer)) or dim < 1:
        raise DimensionError(f"from_onnx needs the state dimension dim >= 1; got {dim!r}")
    if fixed is not None and fixed != dim:
        raise DimensionError(f"from_onnx: dim={dim}, but the input {x_info.name!r} has last axis {fixed}")
    return int(dim)


def _float_types(onnx: Any, proto: Any, x_info: Any) -> set[int]:
    """The float element types in the graph: its input's, its weights', its constants', its Casts'."""
    types = {x_info.type.tensor_type.elem_type} | {t.data_type for t in proto.graph.initializer}
    for node in proto.graph.node:
        for a in node.attribute:
            if node.op_type == "Cast" and a.name == "to":
                types.add(int(a.i))
            elif node.op_type in ("Constant", "ConstantOfShape") and a.name == "value":
                types.add(int(a.t.data_type))
    return {t for t in types if t in FLOAT_TYPES}


def _run(onnx: Any, node: Any, values: dict[str, Any], dim: int, opset: int) -> None:
    """Evaluate one node into ``values`` (constants stay numpy; anything touching ``x`` is SX)."""
    try:
        attrs = node_attributes(onnx, node, opset)
        args = [values[i] if i else None for i in node.input]
        result = evaluate(onnx, node.op_type, args, attrs)
    except UnsupportedOnnxError as exc:
        raise UnsupportedOnnxError(f"{exc} (node {node.name!r})") from None
    except (RuntimeError, IndexError, TypeError, ValueError, KeyError) as exc:  # casadi's and numpy's shape checks
        raise DimensionError(
            f"from_onnx: cannot rebuild node {node.name!r} ({node.op_type}) on a (1, {dim}) input: "
            f"{str(exc).splitlines()[0][:200] if str(exc) else type(exc).__name__}"
        ) from exc
    values[node.output[0]] = result


def _dynamic_batch(proto: Any) -> Any:
    """The model with every input and output axis written as ``0`` or ``-1`` made symbolic
    (ONNX Runtime reads a ``0`` literally, and would refuse the check's batch of one)."""
    if not any(d.HasField("dim_value") and d.dim_value <= 0 for d in _io_dims(proto)):
        return proto
    copy = type(proto)()
    copy.CopyFrom(proto)
    for d in _io_dims(copy):
        if d.HasField("dim_value") and d.dim_value <= 0:
            d.dim_param = "batch"
    return copy


def _io_dims(proto: Any) -> list[Any]:
    return [d for v in (*proto.graph.input, *proto.graph.output) for d in v.type.tensor_type.shape.dim]


def _check(
    proto: Any, x_name: str, out_name: str, elem: int, fn: Any, dim: int, check_box: Any, n: int, seed: int, rtol: float
) -> None:
    """Refuse the conversion where it differs from ONNX Runtime at random points of the box."""
    (ort,) = require(
        "onnxruntime",
        purpose="checking an ONNX file's conversion against ONNX Runtime",
        alternative="or pass check_points=0 to skip the check",
    )
    session = ort.InferenceSession(_dynamic_batch(proto).SerializeToString(), providers=["CPUExecutionProvider"])
    X = sample_box(dim, check_box, n, seed).astype(FLOAT_TYPES[elem][0] if elem != 16 else np.float32)
    ref = np.array(
        [np.asarray(session.run([out_name], {x_name: X[i : i + 1]})[0], dtype=float).ravel() for i in range(len(X))]
    )
    got = np.array(fn.map(len(X))(X.astype(np.float64).T), dtype=float).T
    if ref.shape != got.shape:
        raise InvalidInputError(
            f"from_onnx: ONNX Runtime gives {ref.shape[1]} numbers per row, the rebuilt function {got.shape[1]}"
        )
    i = first_mismatch(ref, got, rtol)
    if i is not None:
        raise InvalidInputError(
            f"from_onnx: the rebuilt function differs from ONNX Runtime at x = {X[i].tolist()}: "
            f"ONNX Runtime {ref[i].tolist()}, CasADi {got[i].tolist()} (tolerance {rtol:g} relative)"
        )
