"""What :func:`~lyapcert.verify.from_onnx` does with each attribute and input of each op it covers.

A node is read against the ONNX schema of the model's opset (``onnx.defs.get_schema(op,
opset)``), never against defaults written here: an attribute the node leaves unset takes the
schema's default, an attribute that the schema does not define is refused, and every
attribute and input the schema does define is listed in :data:`SPEC` as *handled* (the op's
rebuild reads it; a value it does not cover is refused there, by name and value) or
*refused* (any value). ``tests/verify/convert/test_from_onnx.py`` walks every covered op's schema at every
opset from :data:`MIN_OPSET` on and fails when one of its attributes or inputs is missing from
this table, so that a newly covered op cannot be read without its attributes.
"""

from __future__ import annotations

from typing import Any

from ...errors import UnsupportedOnnxError

#: The oldest default-domain opset read (older ones carry ``broadcast``/``consumed_inputs``
#: semantics that ONNX Runtime no longer runs either).
MIN_OPSET = 7

HANDLED, REFUSED = "handled", "refused"
_ONE_INPUT = {"inputs": ("input", "X")}
_TWO_INPUTS = {"inputs": ("A", "B")}
_REDUCE = {
    "attributes": {"axes": HANDLED, "keepdims": HANDLED, "noop_with_empty_axes": HANDLED},
    "inputs": ("data", "axes"),
}

#: For each covered op type: its attributes (``handled`` or ``refused``) and the inputs it reads.
SPEC: dict[str, dict[str, Any]] = {
    **{
        op: _ONE_INPUT
        for op in (
            "Tanh",
            "Relu",
            "Sigmoid",
            "Softplus",
            "Softsign",
            "Exp",
            "Log",
            "Sqrt",
            "Abs",
            "Neg",
            "Sin",
            "Cos",
            "Reciprocal",
            "Identity",
        )
    },
    **{op: _TWO_INPUTS for op in ("Add", "Sub", "Mul", "Div")},
    "Pow": {"inputs": ("X", "Y")},
    "LeakyRelu": {"attributes": {"alpha": HANDLED}, "inputs": ("X",)},
    "Elu": {"attributes": {"alpha": HANDLED}, "inputs": ("X",)},
    "Clip": {"attributes": {"min": HANDLED, "max": HANDLED}, "inputs": ("input", "min", "max")},
    "Gemm": {
        "attributes": {"alpha": HANDLED, "beta": HANDLED, "transA": HANDLED, "transB": HANDLED},
        "inputs": ("A", "B", "C"),
    },
    "MatMul": _TWO_INPUTS,
    "ReduceSum": _REDUCE,
    "ReduceMean": _REDUCE,
    "Concat": {"attributes": {"axis": HANDLED}, "inputs": ("inputs",)},
    "Dropout": {"attributes": {"ratio": HANDLED, "seed": HANDLED}, "inputs": ("data", "ratio", "training_mode")},
    "Flatten": {"attributes": {"axis": HANDLED}, "inputs": ("input",)},
    # saturate and round_mode act on float8/float4 targets only, which Cast refuses.
    "Cast": {"attributes": {"to": HANDLED, "saturate": HANDLED, "round_mode": HANDLED}, "inputs": ("input",)},
    "Constant": {
        "attributes": {
            "value": HANDLED,
            "value_float": HANDLED,
            "value_floats": HANDLED,
            "value_int": HANDLED,
            "value_ints": HANDLED,
            "sparse_value": REFUSED,
            "value_string": REFUSED,
            "value_strings": REFUSED,
        },
        "inputs": (),
    },
    "Reshape": {"attributes": {"allowzero": HANDLED}, "inputs": ("data", "shape")},
    "Squeeze": {"attributes": {"axes": HANDLED}, "inputs": ("data", "axes")},
    "Unsqueeze": {"attributes": {"axes": HANDLED}, "inputs": ("data", "axes")},
    "Gather": {"attributes": {"axis": HANDLED}, "inputs": ("data", "indices")},
    # shape arithmetic (folded to constants: .onnx_shape_ops)
    "Shape": {"attributes": {"start": HANDLED, "end": HANDLED}, "inputs": ("data",)},
    "ConstantOfShape": {"attributes": {"value": HANDLED}, "inputs": ("input",)},
    "Expand": {"inputs": ("input", "shape")},
    "Equal": _TWO_INPUTS,
    "Where": {"inputs": ("condition", "X", "Y")},
    "Slice": {
        "attributes": {"starts": HANDLED, "ends": HANDLED, "axes": HANDLED},
        "inputs": ("data", "starts", "ends", "axes", "steps"),
    },
}
#: Every op type covered.
COVERED = tuple(sorted(SPEC))


def default_opset(onnx: Any, proto: Any) -> int:
    """The model's default-domain opset, refused below :data:`MIN_OPSET`."""
    versions = [int(o.version) for o in proto.opset_import if o.domain in ("", "ai.onnx")]
    opset = max(versions) if versions else onnx.defs.onnx_opset_version()
    if opset < MIN_OPSET:
        raise UnsupportedOnnxError(
            f"from_onnx: the model imports ONNX opset {opset}; opsets {MIN_OPSET} and later are "
            f"covered (upgrade it with onnx.version_converter.convert_version)"
        )
    return opset


def node_attributes(onnx: Any, node: Any, opset: int) -> dict[str, Any]:
    """The node's attributes over the schema's defaults, after refusing what is not handled.

    Also refuses inputs the schema does not define or :data:`SPEC` does not read, and any
    output but the first (Dropout's mask)."""
    if not onnx.defs.has(node.op_type, opset, ""):
        raise UnsupportedOnnxError(
            f"from_onnx: {node.op_type} does not exist at ONNX opset {opset} (the model's); "
            f"import the opset that introduced it"
        )
    schema = onnx.defs.get_schema(node.op_type, opset, "")
    spec, where = SPEC[node.op_type], f"{node.op_type}-{schema.since_version}"
    values = {
        name: onnx.helper.get_attribute_value(a.default_value)
        for name, a in schema.attributes.items()
        if a.default_value.name
    }
    for a in node.attribute:
        rule = spec.get("attributes", {}).get(a.name)
        if a.name not in schema.attributes:
            raise UnsupportedOnnxError(
                f"from_onnx: {where} has no attribute {a.name!r} in the ONNX spec "
                f"(it defines {sorted(schema.attributes) or 'none'}); remove it"
            )
        value = onnx.helper.get_attribute_value(a)
        if rule != HANDLED:
            raise UnsupportedOnnxError(f"from_onnx: {where} with {a.name}={_short(value)} is not covered")
        values[a.name] = value
    formal = [i.name for i in schema.inputs]
    variadic = bool(schema.inputs) and "Variadic" in str(schema.inputs[-1].option)
    for k, name in enumerate(node.input):
        if not name:
            continue
        which = formal[min(k, len(formal) - 1)] if formal and (k < len(formal) or variadic) else None
        if which is None or which not in spec["inputs"]:
            raise UnsupportedOnnxError(
                f"from_onnx: {where} input {k} ({which or 'beyond the spec'}: {name!r}) is not "
                f"covered; inputs read: {list(spec['inputs'])}"
            )
    extra = [o for o in node.output[1:] if o]
    if extra:
        raise UnsupportedOnnxError(f"from_onnx: {where} output(s) {extra} beyond the first are not covered")
    return values


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."
