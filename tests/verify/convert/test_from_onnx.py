"""lyapcert.verify.from_onnx: an ONNX file as a CasADi function for the verifiers.

Every covered op is rebuilt as ONNX Runtime computes it (beyond the box the conversion
checks itself on), uncovered nodes are all named in one error, a misread op is caught by the
check against ONNX Runtime, and an ONNX V goes through largest_sublevel to the same answer as
the torch module it was exported from.
"""

from __future__ import annotations

import io
import sys

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

onnx = pytest.importorskip("onnx", reason="the export extra (onnx) is not installed")
ort = pytest.importorskip("onnxruntime", reason="the export extra (onnxruntime) is not installed")

from onnx import TensorProto, helper, numpy_helper  # noqa: E402

from lyapcert.errors import DimensionError, InvalidInputError, MissingDependencyError, UnsupportedOnnxError  # noqa: E402
from lyapcert.verify import Box, from_onnx, from_torch, largest_sublevel  # noqa: E402

pytestmark = pytest.mark.usefixtures("one_torch_thread")
F64, F32 = TensorProto.DOUBLE, TensorProto.FLOAT


def graph_model(nodes, weights, dim=3, out_width=2, elem=F64, outputs=("y",), batch="N", opset=17):
    """A model ``x (batch, dim) -> outputs`` from ``nodes`` and numpy ``weights``."""
    np_type = np.float64 if elem == F64 else np.float32
    inits = [numpy_helper.from_array(np.asarray(w) if np.asarray(w).dtype == np.int64 else np.asarray(w, dtype=np_type), name)
             for name, w in weights.items()]
    x = helper.make_tensor_value_info("x", elem, [batch, dim])
    outs = [helper.make_tensor_value_info(o, elem, None) for o in outputs]
    graph = helper.make_graph(nodes, "g", [x], outs, initializer=inits)
    return helper.make_model(graph, opset_imports=[helper.make_opsetid("", opset)])


def run_ort(model, X, output="y"):
    session = ort.InferenceSession(model.SerializeToString(), providers=["CPUExecutionProvider"])
    elem = model.graph.input[0].type.tensor_type.elem_type
    X = X.astype(np.float64 if elem == F64 else np.float32)
    return np.array([np.asarray(session.run([output], {"x": X[i:i + 1]})[0], dtype=float).ravel() for i in range(len(X))])


def evaluate(fn, X):
    return np.array(fn.map(X.shape[0])(X.T), dtype=float).T


def mlp_around(op_nodes, rng, dim=3, width=5, elem=F64):
    """``x -> Gemm -> (op nodes: h -> a) -> MatMul -> Add``: an op between two affine layers."""
    nodes = [helper.make_node("Gemm", ["x", "W1", "b1"], ["h"], transB=1, alpha=0.9, beta=1.1)]
    nodes += op_nodes + [helper.make_node("MatMul", ["a", "W2"], ["m"]), helper.make_node("Add", ["m", "b2"], ["y"])]
    weights = {"W1": rng.normal(size=(width, dim)), "b1": rng.normal(size=width),
               "W2": rng.normal(size=(width, 2)), "b2": rng.normal(size=2)}
    return graph_model(nodes, weights, dim=dim, elem=elem)


UNARY_OPS = [("Tanh", {}, F64), ("Relu", {}, F64), ("Sigmoid", {}, F64), ("Softplus", {}, F32), ("Softsign", {}, F32),
             ("Exp", {}, F64), ("Abs", {}, F64), ("Neg", {}, F64), ("Sin", {}, F64), ("Cos", {}, F64),
             ("LeakyRelu", {"alpha": 0.2}, F32), ("Elu", {"alpha": 0.7}, F32), ("Identity", {}, F64)]


@pytest.mark.parametrize("op,attrs,elem", UNARY_OPS, ids=[o[0] for o in UNARY_OPS])
def test_elementwise_ops_are_rebuilt_as_onnx_runtime_computes_them(op, attrs, elem):
    rng = np.random.default_rng(len(op))
    model = mlp_around([helper.make_node(op, ["h"], ["a"], **attrs)], rng, elem=elem)
    fn = from_onnx(model)
    X = rng.uniform(-4, 4, size=(200, 3))  # beyond the [-1, 1]^3 box the conversion checked
    tol = 1e-9 if elem == F64 else 2e-5
    ref = run_ort(model, X)
    np.testing.assert_allclose(evaluate(fn, X), ref, rtol=tol, atol=tol * np.abs(ref).max())


def test_structural_ops_and_constants():
    """Concat with a constant, Clip with input bounds, Pow, Div, Sub from a constant, a
    Constant node, ReduceSum (axes as an input, opset 13+) and ReduceMean (axes attribute)."""
    rng = np.random.default_rng(1)
    nodes = [
        helper.make_node("Gemm", ["x", "W1"], ["h"]),
        helper.make_node("Constant", [], ["two"], value=numpy_helper.from_array(np.array(2.0))),
        helper.make_node("Clip", ["h", "lo", "hi"], ["c"]),
        helper.make_node("Pow", ["c", "two"], ["p"]),
        helper.make_node("Sub", ["one", "p"], ["s"]),
        helper.make_node("Div", ["s", "d"], ["q"]),
        helper.make_node("Concat", ["q", "k"], ["cat"], axis=1),
        helper.make_node("ReduceSum", ["cat", "axes"], ["r1"], keepdims=1),
        helper.make_node("Flatten", ["cat"], ["flat"], axis=1),
        helper.make_node("Mul", ["r1", "flat"], ["y"]),
    ]
    weights = {"W1": rng.normal(size=(3, 4)), "lo": np.array(-0.5), "hi": np.array(0.8), "one": np.array(1.0),
               "d": rng.uniform(1, 2, size=4), "k": rng.normal(size=(1, 2)), "axes": np.array([1], dtype=np.int64)}
    model = graph_model(nodes, weights)
    fn = from_onnx(model)
    X = rng.uniform(-3, 3, size=(100, 3))
    np.testing.assert_allclose(evaluate(fn, X), run_ort(model, X), rtol=1e-12, atol=1e-12)
    mean = graph_model([helper.make_node("ReduceMean", ["x"], ["y"], axes=[-1], keepdims=0)], {}, opset=13)
    np.testing.assert_allclose(evaluate(from_onnx(mean), X), X.mean(axis=1, keepdims=True), rtol=1e-14)


def test_softplus_is_finite_far_out():
    model = graph_model([helper.make_node("Softplus", ["x"], ["y"])], {}, dim=1, elem=F32)
    fn = from_onnx(model)
    got = evaluate(fn, np.array([[800.0], [-800.0], [30.0]]))
    np.testing.assert_allclose(got.ravel(), np.logaddexp(0.0, [800.0, -800.0, 30.0]), rtol=1e-15, atol=1e-300)


def test_every_uncovered_node_is_named_before_anything_is_built():
    nodes = [helper.make_node("Gemm", ["x", "W1"], ["h"]), helper.make_node("Erf", ["h"], ["e"], name="erf_1"),
             helper.make_node("Gelu", ["e"], ["g"], name="gelu_ms", domain="com.microsoft"),
             helper.make_node("Add", ["g", "h"], ["y"])]
    model = graph_model(nodes, {"W1": np.eye(3)})
    with pytest.raises(UnsupportedOnnxError) as info:
        from_onnx(model, check_points=0)
    msg = str(info.value)
    assert "2 nodes not covered" in msg and "Erf (node 'erf_1')" in msg and "'com.microsoft'" in msg and "Tanh" in msg


def test_shapes_that_are_not_covered_are_refused():
    transposed = graph_model([helper.make_node("Gemm", ["x", "W"], ["y"], transA=1)], {"W": np.eye(3)})
    with pytest.raises(UnsupportedOnnxError, match="transA=1 on the state"):
        from_onnx(transposed, dim=3, check_points=0)
    over_batch = graph_model([helper.make_node("ReduceSum", ["x"], ["y"], axes=[0])], {}, opset=11)
    with pytest.raises(UnsupportedOnnxError, match=r"axes \[0\]"):
        from_onnx(over_batch, check_points=0)


def test_a_misread_op_is_caught_by_the_check_against_onnx_runtime(monkeypatch):
    rng = np.random.default_rng(3)
    model = mlp_around([helper.make_node("Tanh", ["h"], ["a"])], rng)
    monkeypatch.setitem(sys.modules["lyapcert.verify.convert.onnx_ops"].ELEMENTWISE, "Tanh", lambda v: v - v ** 3 / 3)
    with pytest.raises(InvalidInputError, match="differs from ONNX Runtime"):
        from_onnx(model)


def test_dimension_inputs_and_outputs_are_checked():
    dynamic = graph_model([helper.make_node("Identity", ["x"], ["y"])], {}, dim="n")
    with pytest.raises(DimensionError, match="pass dim="):
        from_onnx(dynamic)
    assert from_onnx(dynamic, dim=4).size1_in(0) == 4
    fixed = graph_model([helper.make_node("Identity", ["x"], ["y"])], {}, dim=3)
    with pytest.raises(DimensionError, match="dim=2, but"):
        from_onnx(fixed, dim=2)
    two = graph_model([helper.make_node("Tanh", ["x"], ["y"]), helper.make_node("Sigmoid", ["x"], ["z"])], {},
                      outputs=("y", "z"))
    with pytest.raises(InvalidInputError, match="choose one with output="):
        from_onnx(two)
    X = np.random.default_rng(0).uniform(-1, 1, (20, 3))
    np.testing.assert_allclose(evaluate(from_onnx(two, output="z"), X), 1 / (1 + np.exp(-X)), rtol=1e-14)
    with pytest.raises(InvalidInputError, match="no graph output 'w'"):
        from_onnx(two, output="w")


def test_files_and_missing_dependencies(tmp_path, monkeypatch):
    with pytest.raises(InvalidInputError, match="no such file"):
        from_onnx(tmp_path / "absent.onnx")
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"\x00 not an onnx file \xff" * 8)
    with pytest.raises(InvalidInputError, match="not a readable ONNX file"):
        from_onnx(bad)
    with pytest.raises(InvalidInputError, match="path or an onnx.ModelProto"):
        from_onnx(42)
    good = tmp_path / "id.onnx"
    onnx.save(graph_model([helper.make_node("Identity", ["x"], ["y"])], {}, dim=2), str(good))
    assert from_onnx(good).size1_out(0) == 2
    monkeypatch.setitem(sys.modules, "onnxruntime", None)
    with pytest.raises(MissingDependencyError, match=r'lyapcert\[export\].*check_points=0'):
        from_onnx(good)
    assert from_onnx(good, check_points=0).size1_out(0) == 2
    monkeypatch.setitem(sys.modules, "onnx", None)
    with pytest.raises(MissingDependencyError, match="onnx"):
        from_onnx(good)


class QuadraticEnergy(torch.nn.Module):
    """``V = |L x|^2`` as a peer would write it."""

    def __init__(self, L):
        super().__init__()
        self.lin = torch.nn.Linear(L.shape[1], L.shape[0], bias=False)
        self.lin.weight.data = torch.as_tensor(L, dtype=torch.float32)

    def forward(self, x):
        return (self.lin(x) ** 2).sum(dim=1, keepdim=True)


def test_an_exported_torch_energy_certifies_as_the_module_does():
    """A torch V exported to ONNX (float32, torch's exporter) gives the largest sublevel set of
    the torch module itself, on a linear field, to the bisection's resolution."""
    import casadi as ca

    L = np.array([[1.0, 0.3], [0.0, 0.8]])
    module = QuadraticEnergy(L).eval()
    buf = io.BytesIO()
    torch.onnx.export(module, torch.zeros(1, 2), buf, dynamo=False, input_names=["x"], output_names=["V"],
                      dynamic_axes={"x": {0: "N"}})
    model = onnx.load_from_string(buf.getvalue())
    V_onnx, V_torch = from_onnx(model), from_torch(module, 2)
    x = ca.SX.sym("x", 2)
    f = ca.Function("f", [x], [ca.vertcat(-x[0] + 2 * x[1] ** 2, -x[1] - x[0] * x[1])])
    box = Box([-2, -2], [2, 2])
    a = largest_sublevel(V_onnx, f, box, r_min=0.05, time_limit=30)
    b = largest_sublevel(V_torch, f, box, r_min=0.05, time_limit=30)
    assert a.c > 0 and abs(a.c - b.c) <= 1e-3 * b.c


def test_columns_by_gather_and_slice():
    """``x[:, 1]`` (Gather, scalar index: one number), ``x[:, [2, 0]]`` (Gather), ``x[:, 1:]``
    (Slice with an end past the axis) and a negative step, rebuilt as ONNX Runtime computes them."""
    ints = {"i1": np.array(1, dtype=np.int64), "i20": np.array([2, 0], dtype=np.int64),
            "s": np.array([1], dtype=np.int64), "e": np.array([2**62], dtype=np.int64), "ax": np.array([1], dtype=np.int64),
            "s2": np.array([-1], dtype=np.int64), "e2": np.array([-4], dtype=np.int64), "st2": np.array([-2], dtype=np.int64)}
    X = np.random.default_rng(4).uniform(-2, 2, (30, 3))
    cases = {"gather1": ([helper.make_node("Gather", ["x", "i1"], ["y"], axis=1)], X[:, [1]]),
             "gather2": ([helper.make_node("Gather", ["x", "i20"], ["y"], axis=1)], X[:, [2, 0]]),
             "slice": ([helper.make_node("Slice", ["x", "s", "e", "ax"], ["y"])], X[:, 1:]),
             "reverse": ([helper.make_node("Slice", ["x", "s2", "e2", "ax", "st2"], ["y"])], X[:, ::-2])}
    for name, (nodes, expected) in cases.items():
        model = graph_model(nodes, ints)
        got = evaluate(from_onnx(model), X)
        np.testing.assert_array_equal(got, expected, err_msg=name)
        np.testing.assert_array_equal(run_ort(model, X), expected, err_msg=name)
    batch = graph_model([helper.make_node("Gather", ["x", "i1"], ["y"], axis=0)], ints)
    with pytest.raises(UnsupportedOnnxError, match="Gather with axis=0"):
        from_onnx(batch, check_points=0)


def test_reduce_sum_with_noop_and_no_axes_is_the_identity():
    """Issue 25, item 3. ``r = ReduceSum(u, noop_with_empty_axes=1)`` without axes is ``u``;
    read as the sum of ``u``'s columns, ``V = |x|^2 + 10 r[0] - 10 u[0] - 10 u[1]``
    (``u = relu(x - 1)``, zero on the check box) became ``|x|^2`` and was certified on
    ``[-2, 2]^2``, where the file's V is ``|x|^2 - 10 relu(x1 - 1)``, -2.75 at (0, 1.5). Now it is
    read as the file computes it, and not certified."""
    from lyapcert.verify import certify

    nodes = [helper.make_node("Sub", ["x", "one"], ["d"]), helper.make_node("Relu", ["d"], ["u"]),
             helper.make_node("ReduceSum", ["u"], ["r"], noop_with_empty_axes=1),
             helper.make_node("Gather", ["r", "i0"], ["r0"], axis=1), helper.make_node("Gather", ["u", "i0"], ["u0"], axis=1),
             helper.make_node("Gather", ["u", "i1"], ["u1"], axis=1),
             helper.make_node("Sub", ["r0", "u0"], ["a"]), helper.make_node("Sub", ["a", "u1"], ["b"]),
             helper.make_node("Mul", ["b", "ten"], ["pen"]),
             helper.make_node("Mul", ["x", "x"], ["sq"]), helper.make_node("ReduceSum", ["sq", "ax"], ["n2"], keepdims=0),
             helper.make_node("Add", ["n2", "pen"], ["y"])]
    weights = {"one": np.array(1.0), "i0": np.array(0, dtype=np.int64), "i1": np.array(1, dtype=np.int64),
               "ax": np.array([1], dtype=np.int64), "ten": np.array(10.0)}
    model = graph_model(nodes, weights, dim=2, opset=13)
    V = from_onnx(model)
    X = np.random.default_rng(0).uniform(-2, 2, (200, 2))
    np.testing.assert_allclose(evaluate(V, X), run_ort(model, X), rtol=1e-12, atol=1e-12)
    assert run_ort(model, np.array([[0.0, 1.5]]))[0, 0] < 0
    assert not certify(V, None, domain=([-2.0, -2.0], [2.0, 2.0]), time_limit=20).certified
    kept = graph_model([helper.make_node("ReduceSum", ["x", "empty"], ["y"], noop_with_empty_axes=1)],
                       {"empty": np.zeros(0, dtype=np.int64)}, dim=3, opset=13)
    np.testing.assert_array_equal(evaluate(from_onnx(kept), X[:, [0, 1, 0]]), X[:, [0, 1, 0]])


def _schemas(op):
    """Every distinct schema of ``op`` from MIN_OPSET to the newest opset onnx knows."""
    from lyapcert.verify.convert.onnx_spec import MIN_OPSET

    seen = {}
    for opset in range(MIN_OPSET, onnx.defs.onnx_opset_version() + 1):
        if not onnx.defs.has(op, opset, ""):  # ops introduced after MIN_OPSET (ConstantOfShape-9)
            continue
        schema = onnx.defs.get_schema(op, opset, "")
        seen[schema.since_version] = schema
    return list(seen.values())


def test_every_attribute_and_input_of_every_covered_op_is_handled_or_refused():
    """The converter's table against the ONNX spec: every attribute and every input that any
    covered op's schema defines (from MIN_OPSET on) is listed as handled or refused."""
    from lyapcert.verify.convert.onnx_spec import COVERED, SPEC

    missing = []
    for op in COVERED:
        for schema in _schemas(op):
            for name in schema.attributes:
                if SPEC[op].get("attributes", {}).get(name) not in ("handled", "refused"):
                    missing.append(f"{op}-{schema.since_version} attribute {name}")
            for formal in schema.inputs:
                if formal.name not in SPEC[op]["inputs"]:
                    missing.append(f"{op}-{schema.since_version} input {formal.name}")
    assert not missing, missing


def test_attributes_and_inputs_outside_the_spec_or_not_covered_are_refused_by_name():
    x3 = np.random.default_rng(1).uniform(-1, 1, (5, 3))
    cases = [
        (helper.make_node("Relu", ["x"], ["y"], alpha=0.5), {}, 17, "no attribute 'alpha'"),
        (helper.make_node("Constant", [], ["y"], value_string="a"), {}, 17, "value_string="),
        (helper.make_node("Dropout", ["x", "r", "t"], ["y"]), {"r": np.array(0.5), "t": np.array(True)}, 13,
         "training_mode"),
        (helper.make_node("Dropout", ["x"], ["y", "mask"]), {}, 13, r"output\(s\) \['mask'\]"),
        (helper.make_node("Cast", ["x"], ["y"], to=TensorProto.INT64), {}, 17, "to=7"),
        (helper.make_node("Div", ["a", "b"], ["y"]), {"a": np.array(7, dtype=np.int64), "b": np.array(2, dtype=np.int64)},
         17, "Div of integer"),
        (helper.make_node("Relu", ["x"], ["y"]), {}, 6, "opset 6"),
    ]
    for node, weights, opset, message in cases:
        model = graph_model([node], weights, opset=opset)
        with pytest.raises(UnsupportedOnnxError, match=message):
            from_onnx(model, check_points=0)
    assert from_onnx(graph_model([helper.make_node("Dropout", ["x"], ["y"])], {}, opset=13))(x3[0]).shape == (3, 1)


@pytest.mark.parametrize("opset", [10, 13, 18])
def test_attributes_and_optional_inputs_by_opset_match_onnx_runtime(opset):
    """Clip's bounds (attributes before opset 11, inputs after), the reductions' axes (attribute,
    then input: ReduceSum at 13, ReduceMean at 18), Squeeze/Unsqueeze axes likewise, Gemm's
    transA/transB/alpha/beta with a constant A, a MatMul by a 1-D constant, LeakyRelu's float32
    default alpha, Cast rounding a constant to float32."""
    rng = np.random.default_rng(opset)
    axes_in = opset >= 13
    mean_in = opset >= 18
    clip = (helper.make_node("Clip", ["h", "lo", "hi"], ["c"]) if opset >= 11
            else helper.make_node("Clip", ["h"], ["c"], min=-0.5, max=0.7))
    nodes = [helper.make_node("Gemm", ["x", "W1", "b1"], ["h"], transB=1, alpha=0.7, beta=-1.3), clip,
             helper.make_node("LeakyRelu" if opset >= 16 else "Elu", ["h"], ["lk"]),
             helper.make_node("ReduceSum", ["lk", "ax"] if axes_in else ["lk"], ["r"],
                              **({} if axes_in else {"axes": [1]}), keepdims=0),
             helper.make_node("Unsqueeze", ["r", "ax"] if axes_in else ["r"], ["ru"], **({} if axes_in else {"axes": [1]})),
             helper.make_node("ReduceMean", ["c", "ax"] if mean_in else ["c"], ["m"], **({} if mean_in else {"axes": [-1]})),
             helper.make_node("MatMul", ["c", "w1d"], ["v"]),
             helper.make_node("Gemm", ["A", "B"] + (["C"] if opset < 11 else []), ["AB"], transA=1, alpha=2.0),
             helper.make_node("Cast", ["k"], ["k32"], to=TensorProto.FLOAT), helper.make_node("Cast", ["k32"], ["k64"], to=F64 if opset >= 18 else F32),
             helper.make_node("Mul", ["m", "k64"], ["mk"]), helper.make_node("Add", ["mk", "ru"], ["s1"]),
             helper.make_node("Add", ["s1", "v"], ["s2"]),
             helper.make_node("ReduceSum", ["AB", "ax"] if axes_in else ["AB"], ["abs"], **({} if axes_in else {"axes": [1]})),
             helper.make_node("Squeeze", ["abs", "ax"] if axes_in else ["abs"], ["abq"], **({} if axes_in else {"axes": [1]})),
             helper.make_node("Add", ["s2", "abq"], ["y"])]
    weights = {"W1": rng.normal(size=(4, 3)), "b1": rng.normal(size=4), "lo": np.array(-0.5), "hi": np.array(0.7),
               "ax": np.array([1], dtype=np.int64), "w1d": rng.normal(size=4), "A": rng.normal(size=(2, 1)),
               "B": rng.normal(size=(2, 3)), "k": np.array(1.1), "C": rng.normal(size=3)}
    elem = F64 if opset >= 18 else F32  # ONNX Runtime has no float64 kernels for the older Clip and Elu
    model = graph_model(nodes, weights, opset=opset, elem=elem)
    X = rng.uniform(-3, 3, (100, 3)).astype(np.float32).astype(float)
    ref, tol = run_ort(model, X), 1e-13 if elem == F64 else 2e-6
    np.testing.assert_allclose(evaluate(from_onnx(model), X), ref, rtol=tol, atol=tol * np.abs(ref).max())
    leaky = graph_model([helper.make_node("LeakyRelu", ["x"], ["y"])], {}, opset=17)  # alpha: float32 0.01
    np.testing.assert_array_equal(evaluate(from_onnx(leaky), -X), run_ort(leaky, -X))


INT64_MAX, INT64_MIN = 2**63 - 1, -(2**63)


@given(st.lists(st.tuples(st.sampled_from([INT64_MIN, -7, -4, -3, -2, -1, 0, 1, 2, 3, 5, INT64_MAX]),
                          st.sampled_from([INT64_MIN, -7, -4, -3, -2, -1, 0, 1, 2, 3, 5, INT64_MAX]),
                          st.sampled_from([-3, -2, -1, 1, 2, 4])), min_size=1, max_size=1))
@settings(deadline=None)
def test_slice_of_the_state_follows_the_onnx_clamping_rules(params):
    """Slice's starts/ends/steps (INT64_MAX/INT64_MIN ends, negative steps, out-of-range
    starts) read as ONNX Runtime reads them, on the state's four columns."""
    (start, end, step), = params
    ints = {"s": np.array([start], dtype=np.int64), "e": np.array([end], dtype=np.int64),
            "a": np.array([1], dtype=np.int64), "p": np.array([step], dtype=np.int64)}
    model = graph_model([helper.make_node("Slice", ["x", "s", "e", "a", "p"], ["y"])], ints, dim=4)
    X = np.random.default_rng(0).uniform(-1, 1, (3, 4))
    if step < 0 and end == INT64_MAX:  # ONNX Runtime departs from the spec here: refused
        with pytest.raises(UnsupportedOnnxError, match="negative step and end INT64_MAX"):
            from_onnx(model, check_points=0)
        return
    ref = run_ort(model, X)
    if ref.shape[1] == 0:
        with pytest.raises(UnsupportedOnnxError, match="keeps no column"):
            from_onnx(model, check_points=0)
    else:
        np.testing.assert_array_equal(evaluate(from_onnx(model, check_points=0), X), ref)


def test_an_infinite_reference_value_does_not_widen_the_tolerance():
    """One infinite reference value used to make the scale (and so the tolerance) infinite for
    its whole column, letting any misread elsewhere through."""
    from lyapcert.verify.core.conversion_check import first_mismatch

    ref = np.array([[np.inf], [1.0], [-np.inf]])
    assert first_mismatch(ref, np.array([[np.inf], [2.0], [-np.inf]]), 1e-9) == 1
    assert first_mismatch(ref, ref.copy(), 1e-9) is None


@pytest.mark.parametrize(
    "op",
    # Log and Reciprocal take the path of Div (a pole at 0), 20 s each: in the slow run
    ["Sqrt", pytest.param("Log", marks=pytest.mark.slow), "Pow", "Div", pytest.param("Reciprocal", marks=pytest.mark.slow)],
)
def test_undefined_points_stay_undefined_in_the_certificate(op):
    """``V = |x|^2 + 1e-3 op(x0 + 0.5)``: NaN (or a pole) for ``x0 <= -0.5`` in ONNX Runtime;
    converted on a box where it is defined, it is not certified on ``[-1, 1]^2``."""
    from lyapcert.verify import certify

    nodes = [helper.make_node("Gather", ["x", "i0"], ["x0"], axis=1), helper.make_node("Add", ["x0", "half"], ["a"])]
    nodes += {"Sqrt": [helper.make_node("Sqrt", ["a"], ["u"])], "Log": [helper.make_node("Log", ["a"], ["u"])],
              "Pow": [helper.make_node("Pow", ["a", "half"], ["u"])], "Div": [helper.make_node("Div", ["half", "a"], ["u"])],
              "Reciprocal": [helper.make_node("Reciprocal", ["a"], ["u"])]}[op]
    nodes += [helper.make_node("Mul", ["x", "x"], ["sq"]), helper.make_node("ReduceSum", ["sq", "ax"], ["n2"], keepdims=0),
              helper.make_node("Mul", ["u", "eps"], ["e"]), helper.make_node("Add", ["n2", "e"], ["y"])]
    weights = {"i0": np.array(0, dtype=np.int64), "half": np.array(0.5), "ax": np.array([1], dtype=np.int64),
               "eps": np.array(1e-3)}
    model = graph_model(nodes, weights, dim=2, opset=13)
    V = from_onnx(model, check_box=([0.0, 0.0], [1.0, 1.0]))
    bad = run_ort(model, np.array([[-0.9, 0.0]]))[0, 0]
    assert not np.isfinite(bad) or op in ("Div", "Reciprocal")
    assert not certify(V, None, domain=([-1.0, -1.0], [1.0, 1.0]), time_limit=6).certified


def test_recheck_on_the_certification_box_catches_a_misread_that_vanishes_on_the_check_box(monkeypatch):
    """A misread Relu (read as ``max(v, 0) + max(v - 1, 0)``) agrees with the file where the
    pre-activations stay below 1 (the check box) but not on a larger box: :func:`recheck` on the
    box to be certified refuses it; a function built otherwise has nothing to recheck."""
    import casadi as ca

    from lyapcert.verify import certify
    from lyapcert.verify.core.conversion_check import recheck

    model = graph_model([helper.make_node("Relu", ["x"], ["y"])], {}, dim=2)
    monkeypatch.setitem(sys.modules["lyapcert.verify.convert.onnx_ops"].ELEMENTWISE, "Relu",
                        lambda v: ca.fmax(v, 0) + ca.fmax(v - 1, 0))
    V = from_onnx(model)
    with pytest.raises(InvalidInputError, match="differs from ONNX Runtime"):
        recheck(V, ([-3.0, -3.0], [3.0, 3.0]))
    x = ca.SX.sym("x", 2)
    quadratic = ca.Function("V", [x], [ca.dot(x, x)])
    with pytest.raises(InvalidInputError, match=r"certify: the converted field was re-checked .* before any proof: "
                                                r"from_onnx: .*differs from ONNX Runtime"):
        certify(quadratic, V, domain=([-3.0, -3.0], [3.0, 3.0]), time_limit=5)
    x = ca.SX.sym("x", 2)
    assert recheck(ca.Function("f", [x], [x]), ([-3.0, -3.0], [3.0, 3.0])) is False


class ClosedLoop(torch.nn.Module):
    """The peers' kind, 6-D: a ReLU controller ``u = W2 relu(W1 x)``, trigonometric dynamics,
    one Euler step ``x + dt f(x, u)``, and a quadratic Lyapunov ``V = x^T P x``."""

    def __init__(self):
        super().__init__()
        g = torch.Generator().manual_seed(0)
        self.l1, self.l2 = torch.nn.Linear(6, 8), torch.nn.Linear(8, 2, bias=False)
        A = torch.randn(6, 6, generator=g)
        self.register_buffer("P", A @ A.T + torch.eye(6))

    def forward(self, x):
        u = self.l2(torch.relu(self.l1(x)))
        f = torch.cat([x[:, 3:4], x[:, 4:5], x[:, 5:], torch.sin(x[:, 0:1]) + u[:, 0:1],
                       torch.cos(x[:, 1:2]) * u[:, 1:2], -x[:, 2:3] * torch.cos(x[:, 0:1])], dim=1)
        return x + 0.05 * f, ((x @ self.P) * x).sum(dim=1, keepdim=True)


class ShapeUser(torch.nn.Module):
    """``x.shape[0]``, ``reshape(x.shape[0], -1)``, ``torch.zeros(x.shape[0], 1)``: exported as
    Shape / Gather / Unsqueeze / Concat / Reshape / ConstantOfShape on the dynamic batch."""

    def __init__(self):
        super().__init__()
        self.lin = torch.nn.Linear(6, 6)

    def forward(self, x):
        h = torch.tanh(self.lin(x)).reshape(x.shape[0], -1)
        return torch.cat([h, torch.zeros(x.shape[0], 1) + 1.0, h[:, 2:].expand(x.shape[0], 4)], dim=1)


def exported(module, outputs=("y",)):
    buf = io.BytesIO()
    axes = {"x": {0: "batch"}, **{o: {0: "batch"} for o in outputs}}
    torch.onnx.export(module.eval(), torch.zeros(1, 6), buf, dynamo=False, input_names=["x"],
                      output_names=list(outputs), dynamic_axes=axes)
    return onnx.load_from_string(buf.getvalue())


def test_exported_closed_loop_and_shape_arithmetic_with_a_dynamic_batch_agree_with_onnx_runtime():
    """Torch exports with a symbolic batch (Slice to INT64_MAX, Shape / Gather / ConstantOfShape /
    Reshape / Expand on the batch) are read, at batch 1, as ONNX Runtime computes them."""
    X = np.random.default_rng(3).uniform(-2, 2, size=(40, 6))
    for model, output in ((exported(ClosedLoop(), ("y", "V")), "y"), (exported(ClosedLoop(), ("y", "V")), "V"),
                          (exported(ShapeUser()), "y")):
        assert model.graph.input[0].type.tensor_type.shape.dim[0].dim_param == "batch"
        fn = from_onnx(model, output=output, check_box=([-2] * 6, [2] * 6))
        ref = run_ort(model, X, output=output)
        np.testing.assert_allclose(evaluate(fn, X), ref, rtol=1e-5, atol=1e-5)
    ops = {n.op_type for n in exported(ShapeUser()).graph.node}
    assert {"Shape", "Gather", "ConstantOfShape", "Reshape", "Unsqueeze", "Concat", "Expand", "Equal", "Where"} <= ops


def test_a_misfolded_shape_is_refused_in_one_line():
    """A Gather out of range on a shape, and a Reshape of the state that moves its batch, are
    refused by name and value rather than folded into something ONNX Runtime does not compute."""
    for index in (2, -3):
        nodes = [helper.make_node("Shape", ["x"], ["s"]), helper.make_node("Gather", ["s", "i"], ["n"], axis=0),
                 helper.make_node("Unsqueeze", ["n", "zero"], ["n1"]),
                 helper.make_node("Concat", ["n1", "m1"], ["shape"], axis=0),
                 helper.make_node("Reshape", ["x", "shape"], ["y"])]
        model = graph_model(nodes, {"i": np.asarray(index, dtype=np.int64), "zero": np.asarray([0], dtype=np.int64),
                                    "m1": np.asarray([-1], dtype=np.int64)}, out_width=3)
        with pytest.raises(UnsupportedOnnxError, match=r"Gather indices \[-?\d\] on axis 0 out of range") as err:
            from_onnx(model)
        assert "\n" not in str(err.value)
    nodes = [helper.make_node("Reshape", ["x", "shape"], ["y"])]
    model = graph_model(nodes, {"shape": np.asarray([3, -1], dtype=np.int64)})
    with pytest.raises(UnsupportedOnnxError, match=r"Reshape of the state's \(batch, 3\) tensor to \[3, -1\]"):
        from_onnx(model)


@pytest.mark.parametrize("opset", [11, 13, 17])
def test_shape_subgraphs_fold_as_onnx_runtime_computes_them(opset):
    """Shape (start/end from 15), Cast to int, Mul/Add on shapes, Squeeze/Unsqueeze with axes as
    inputs (13+) or attributes, ConstantOfShape with a value, Expand: checked against ONNX Runtime."""
    axes_in = opset >= 13
    unsq = (helper.make_node("Unsqueeze", ["n", "zero"], ["n1"]) if axes_in
            else helper.make_node("Unsqueeze", ["n"], ["n1"], axes=[0]))
    sq = (helper.make_node("Squeeze", ["n1", "zero"], ["n2"]) if axes_in
          else helper.make_node("Squeeze", ["n1"], ["n2"], axes=[0]))
    nodes = [helper.make_node("Shape", ["x"], ["s"]),
             helper.make_node("Gather", ["s", "zero_s"], ["n"], axis=0), unsq, sq,
             helper.make_node("Cast", ["n2"], ["n3"], to=TensorProto.INT32),
             helper.make_node("Cast", ["n3"], ["n4"], to=TensorProto.INT64),
             helper.make_node("Mul", ["n4", "two"], ["n5"]), helper.make_node("Add", ["n5", "one"], ["w"]),
             helper.make_node("Unsqueeze", ["w", "zero"], ["w1"]) if axes_in
             else helper.make_node("Unsqueeze", ["w"], ["w1"], axes=[0]),
             helper.make_node("Concat", ["n1", "w1"], ["cshape"], axis=0),
             helper.make_node("ConstantOfShape", ["cshape"], ["c"],
                              value=helper.make_tensor("v", F64, [1], [0.5])),
             helper.make_node("Slice", ["x", "st", "en", "ax"], ["x2"]),
             helper.make_node("Expand", ["x2", "eshape"], ["x3"]),
             helper.make_node("Concat", ["x", "c", "x3"], ["y"], axis=1)]
    weights = {"zero": np.asarray([0], dtype=np.int64), "zero_s": np.asarray(0, dtype=np.int64),
               "two": np.asarray(2, dtype=np.int64), "one": np.asarray(1, dtype=np.int64),
               "st": np.asarray([2], dtype=np.int64), "en": np.asarray([2**63 - 1], dtype=np.int64),
               "ax": np.asarray([1], dtype=np.int64), "eshape": np.asarray([1, 4], dtype=np.int64)}
    model = graph_model(nodes, weights, out_width=10, opset=opset)
    X = np.random.default_rng(1).uniform(-1, 1, size=(10, 3))
    fn = from_onnx(model)
    np.testing.assert_allclose(evaluate(fn, X), run_ort(model, X), rtol=1e-12)
    assert fn.numel_out() == 3 + 3 + 4


def test_a_shape_op_older_than_its_opset_is_refused_by_name():
    """ConstantOfShape exists from opset 9: at opset 8 it is refused in one line, not a SchemaError."""
    nodes = [helper.make_node("Shape", ["x"], ["s"]), helper.make_node("ConstantOfShape", ["s"], ["c"]),
             helper.make_node("Add", ["x", "c"], ["y"])]
    with pytest.raises(UnsupportedOnnxError, match=r"ConstantOfShape does not exist at ONNX opset 8"):
        from_onnx(graph_model(nodes, {}, out_width=3, opset=8), check_points=0)


@pytest.mark.parametrize("batch", [0, -1, "batch", None])
@pytest.mark.parametrize("features", [0, -1])
def test_axes_written_as_zero_or_minus_one_are_dynamic(batch, features):
    """An axis stored as 0 or -1 (how some exporters write a dynamic one) is not a fixed size:
    the last axis then needs dim= (it was read as a state of 0 or -1 numbers), and a batch of 0
    is read as batch 1 (ONNX Runtime, which takes the 0 literally, is run with it symbolic)."""
    model = graph_model([helper.make_node("Add", ["x", "c"], ["y"])], {"c": np.arange(3.0)}, batch=batch)
    model.graph.input[0].type.tensor_type.shape.dim[1].dim_value = features
    model.graph.output[0].CopyFrom(helper.make_tensor_value_info("y", F64, [batch, 3]))
    with pytest.raises(DimensionError, match="has no fixed last axis; pass dim="):
        from_onnx(model)
    X = np.random.default_rng(0).uniform(-1, 1, (4, 3))
    np.testing.assert_allclose(evaluate(from_onnx(model, dim=3), X), X + np.arange(3.0))


@settings(max_examples=12, deadline=None)
@given(start=st.integers(-5, 5), end=st.one_of(st.none(), st.integers(-5, 5)), of_state=st.booleans())
def test_shape_start_and_end_are_clamped_as_onnx_runtime_clamps_them(start, end, of_state):
    """Shape-15's start/end (negative from the end, clamped to the rank) on a rank-3 constant
    and on the state, folded and then concatenated to the state: equal to ONNX Runtime."""
    ends = {} if end is None else {"end": end}
    nodes = [helper.make_node("Shape", ["x" if of_state else "c"], ["s"], start=start, **ends),
             helper.make_node("Cast", ["s"], ["sf"], to=F64), helper.make_node("Unsqueeze", ["sf", "zero"], ["s1"]),
             helper.make_node("Concat", ["x", "s1"], ["y"], axis=1)]
    model = graph_model(nodes, {"c": np.zeros((2, 4, 5)), "zero": np.asarray([0], dtype=np.int64)}, opset=15)
    X = np.random.default_rng(0).uniform(-1, 1, (3, 3))
    np.testing.assert_array_equal(evaluate(from_onnx(model), X), run_ort(model, X))


def test_a_slice_of_the_whole_batch_axis_is_the_identity_and_a_part_of_it_is_refused():
    """``x[0:, 1:]`` (exporters write the batch axis as start 0, end INT64_MAX) is read; a slice
    that keeps part of the batch (``x[:1]``) is a different function at batch > 1: refused."""
    big = 2**63 - 1
    for ax in ([0, 1], [-2, 1]):
        model = graph_model([helper.make_node("Slice", ["x", "st", "en", "ax"], ["y"])],
                            {"st": np.asarray([0, 1], dtype=np.int64), "en": np.asarray([big, big], dtype=np.int64),
                             "ax": np.asarray(ax, dtype=np.int64)})
        X = np.random.default_rng(0).uniform(-1, 1, (5, 3))
        np.testing.assert_array_equal(evaluate(from_onnx(model), X), X[:, 1:])
    model = graph_model([helper.make_node("Slice", ["x", "st", "en", "ax"], ["y"])],
                        {"st": np.asarray([0], dtype=np.int64), "en": np.asarray([1], dtype=np.int64),
                         "ax": np.asarray([0], dtype=np.int64)}, out_width=3)
    with pytest.raises(UnsupportedOnnxError, match=r"Slice over axes \[0\] of the state is not covered"):
        from_onnx(model)


@pytest.mark.parametrize("shape, match", [([3], "has rank 1; expected"), (["N", 1, 3], "has rank 3; expected"),
                                          ([4, 3], "has a fixed batch of 4")])
def test_inputs_that_are_not_a_batch_of_rows_are_refused_in_one_line(shape, match):
    """An input of rank other than 2, or with a fixed batch of several rows, is refused by
    name (it reached ONNX Runtime's own shape error during the check)."""
    model = graph_model([helper.make_node("Identity", ["x"], ["y"])], {})
    model.graph.input[0].CopyFrom(helper.make_tensor_value_info("x", F64, shape))
    with pytest.raises(DimensionError, match=match) as err:
        from_onnx(model)
    assert "\n" not in str(err.value)


def test_expand_of_the_state_along_the_features_and_not_the_batch():
    """``Expand`` of a ``(batch, 1)`` column to ``(batch, 3)`` repeats it as ONNX Runtime does; to
    two rows it would change the batch: refused by name."""
    def model(shape):
        nodes = [helper.make_node("Slice", ["x", "st", "en", "ax"], ["c"]), helper.make_node("Expand", ["c", "s"], ["y"])]
        return graph_model(nodes, {"st": np.asarray([1], dtype=np.int64), "en": np.asarray([2], dtype=np.int64),
                                   "ax": np.asarray([1], dtype=np.int64), "s": np.asarray(shape, dtype=np.int64)},
                           out_width=3)
    X = np.random.default_rng(0).uniform(-1, 1, (6, 3))
    np.testing.assert_array_equal(evaluate(from_onnx(model([1, 3])), X), run_ort(model([1, 3]), X))
    np.testing.assert_array_equal(evaluate(from_onnx(model([3])), X), np.repeat(X[:, 1:2], 3, axis=1))
    with pytest.raises(UnsupportedOnnxError, match=r"Expand of the state's \(1, 1\) row to \[2, 3\] is not covered"):
        from_onnx(model([2, 3]))


def test_a_gather_of_no_column_of_the_state_is_refused():
    """Empty indices made a (1, 0) tensor that failed later as an obscure broadcasting error."""
    nodes = [helper.make_node("Gather", ["x", "i"], ["g"], axis=1), helper.make_node("Add", ["x", "g"], ["y"])]
    model = graph_model(nodes, {"i": np.zeros(0, dtype=np.int64)}, out_width=3)
    with pytest.raises(UnsupportedOnnxError, match="a Gather of the state that keeps no column"):
        from_onnx(model, check_points=0)
