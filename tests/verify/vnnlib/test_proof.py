"""lyapcert.verify.vnnlib: VNN-LIB properties of ONNX networks, proved (unsat) or refuted (sat).

Planted at the rounding edges: a decimal constant, a decimal box bound and a decimal
coefficient that are no float64 numbers, each placed so that rounding it to the nearest float
would prove a false ``unsat``; a box that holds no float32 number; the issue's 6-D closed loop
(a decrease property proved, a false one refuted with a counterexample that ONNX Runtime
confirms), a timeout, and the bounds against sampled values of random networks.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

onnx = pytest.importorskip("onnx", reason="the export extra (onnx) is not installed")
ort = pytest.importorskip("onnxruntime", reason="the export extra (onnxruntime) is not installed")

import torch  # noqa: E402
from onnx import TensorProto, helper, numpy_helper  # noqa: E402

from lyapcert.errors import DimensionError  # noqa: E402
from lyapcert.verify import from_onnx  # noqa: E402
from lyapcert.verify.vnnlib.bounds import RowBounds, float_down, float_up  # noqa: E402
from lyapcert.verify.vnnlib.parse import Row, parse_property  # noqa: E402
from lyapcert.verify.vnnlib.proof import verify_onnx  # noqa: E402
from tests.verify.vnnlib.closed_loop import box_property, closed_loop_onnx  # noqa: E402

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def identity(n=1, elem=TensorProto.DOUBLE):
    """``y = x`` through an Identity node: no rounding anywhere, so a bound's rounding shows."""
    x = helper.make_tensor_value_info("x", elem, ["N", n])
    y = helper.make_tensor_value_info("y", elem, ["N", n])
    graph = helper.make_graph([helper.make_node("Identity", ["x"], ["y"])], "id", [x], [y])
    return helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])


def one_d(body):
    return parse_property("(declare-const X_0 Real)(declare-const Y_0 Real)" + body)


# --------------------------------------------------------------------- the rounding edges
FL01 = "0.1000000000000000055511151231257827021181583404541015625"  # fl(0.1), the float64 nearest 0.1, exactly


def test_a_box_bound_that_is_no_float_is_never_rounded_into_a_false_unsat():
    """x in [0.1, 0.2] (real), unsafe y < fl(0.1): the real point 0.1 is unsafe, so unsat is false, and
    rounding the box's bound 0.1 to its nearest float fl(0.1) would prove it. No float input is
    unsafe (every float >= 0.1 is >= fl(0.1)): the one right answer is unknown."""
    res = verify_onnx(identity(), one_d(f"(assert (>= X_0 0.1)) (assert (<= X_0 0.2)) (assert (< Y_0 {FL01}))"))
    assert res.status == "unknown", res
    assert res.open_boxes >= 1


def test_a_constant_that_is_no_float_is_never_rounded_into_a_false_unsat():
    """x in [fl(0.1), 0.2], unsafe y < c = fl(0.1) + 1e-30: x = fl(0.1) is unsafe; rounding c to its
    nearest float fl(0.1) would prove ``y - c >= 0`` everywhere."""
    prop = one_d(f"(assert (>= X_0 {FL01})) (assert (<= X_0 0.2)) (assert (< Y_0 (+ {FL01} 1e-30)))")
    res = verify_onnx(identity(), prop, attack_points=0)  # the proof first: the descent would find x = fl(0.1)
    assert res.status == "sat" and res.x == (0.1,)


def test_a_coefficient_that_is_no_float_is_corrected_and_the_corner_counterexample_found():
    """``a y < 10`` with ``a = 1 - 1e-20`` on ``x in [10, 20]``: ``fl(a) = 1``, so the row is bounded as
    ``y - 10 >= 0`` exactly (no product to round), which without the correction ``|a - fl(a)| |y|``
    proves the strict row violated everywhere; the real ``a * 10 < 10`` is unsafe."""
    body = "(assert (>= X_0 10)) (assert (<= X_0 20)) (assert (< (* 0.99999999999999999999 Y_0) 10))"
    res = verify_onnx(identity(), one_d(body), attack_points=0)  # the proof first (the descent finds x = 10)
    assert res.status == "sat" and res.x == (10.0,) and res.y == (10.0,)
    assert verify_onnx(identity(), one_d(body)).x == (10.0,)
    assert res.to_vnncomp() == "sat\n((X_0 10.0)\n (Y_0 10.0))\n"


def test_the_outward_rounding_of_the_bounds_is_one_sided():
    for q in (Fraction(1, 10), Fraction(-1, 3), Fraction(5), Fraction(10**20 + 1)):
        lo, hi = float_down(q, "q"), float_up(q, "q")
        assert Fraction(lo) <= q <= Fraction(hi) and math.nextafter(lo, math.inf) >= hi


def test_a_box_without_a_float32_number_is_never_sat_nor_unsat():
    """x = 0.1 exactly (real), unsafe y <= 1: true for the real input, but no float32 input is 0.1."""
    res = verify_onnx(
        identity(elem=TensorProto.FLOAT), one_d("(assert (>= X_0 0.1)) (assert (<= X_0 0.1)) (assert (<= Y_0 1))")
    )
    assert res.status == "unknown"


def test_a_disjunct_without_output_constraints_is_sat_and_an_empty_one_unsat():
    res = verify_onnx(
        identity(2),
        parse_property(
            "(declare-const X_0 Real)(declare-const X_1 Real)(declare-const Y_0 Real)(declare-const Y_1 Real)"
            "(assert (>= X_0 -1))(assert (<= X_0 1))(assert (>= X_1 2))(assert (<= X_1 3))"
        ),
    )
    assert res.status == "sat" and -1 <= res.x[0] <= 1 and 2 <= res.x[1] <= 3
    res = verify_onnx(identity(), one_d("(assert (>= X_0 1))(assert (<= X_0 0))"))
    assert res.status == "unsat" and res.boxes == 0


# --------------------------------------------------------------------- the 6-D closed loop
@pytest.fixture(scope="module")
def loop64():
    return onnx.load_from_string(closed_loop_onnx(torch.float64))


@pytest.fixture(scope="module")
def loop32():
    return onnx.load_from_string(closed_loop_onnx(torch.float32))


DECREASE = "(assert (or (and (>= Y_0 -0.001)) (and (<= Y_1 0.0))))"


def test_the_closed_loop_decreases_on_a_box_away_from_the_origin(loop64):
    """``V(x+) - V(x) >= -0.001`` or ``V(x) <= 0`` on ``[0.3, 0.6]^3 x [-0.3, 0.3]^3``: unsat (proved)."""
    res = verify_onnx(loop64, parse_property(box_property([0.3] * 3 + [-0.3] * 3, [0.6] * 3 + [0.3] * 3, DECREASE)))
    assert res.status == "unsat", res
    assert res.open_boxes == 0 and res.boxes > 1


@pytest.mark.parametrize("dtype", ["float64", "float32"])
def test_a_false_property_is_refuted_with_a_counterexample_onnx_runtime_confirms(dtype, loop64, loop32):
    """Near the origin the decrease is below 0.001: sat, and the reported X / Y check."""
    model = loop64 if dtype == "float64" else loop32
    lo, hi = [-0.05, 0.01, -1, -1, -1, -1], [1, 1, 1, 0.3, 1, 1]
    res = verify_onnx(model, parse_property(box_property(lo, hi, "(assert (>= Y_0 -0.001))")))
    assert res.status == "sat"
    x = np.array(res.x)
    assert np.all(x >= lo) and np.all(x <= hi)
    if dtype == "float32":
        assert np.all(x.astype(np.float32).astype(np.float64) == x)
    session = ort.InferenceSession(model.SerializeToString(), providers=["CPUExecutionProvider"])
    y = session.run(None, {"x": x[None].astype(getattr(np, dtype))})[0].ravel()
    assert tuple(float(v) for v in y) == res.y and y[0] >= -0.001
    lines = res.to_vnncomp().splitlines()
    assert lines[0] == "sat" and lines[1] == f"((X_0 {res.x[0]!r})" and lines[-1] == f" (Y_1 {res.y[1]!r}))"


def test_a_timeout_is_reported_as_timeout(loop64):
    lo, hi = [0.5] + [-1] * 5, [1] * 6
    res = verify_onnx(loop64, parse_property(box_property(lo, hi, "(assert (>= Y_0 -0.001))")), timeout=1.0)
    assert res.status == "timeout" and res.to_vnncomp() == "timeout\n"


def test_the_property_must_match_the_network(loop64):
    with pytest.raises(DimensionError, match=r"dim=5"):
        verify_onnx(loop64, parse_property(box_property([0] * 5, [1] * 5, "(assert (<= Y_0 0))")))
    text = box_property([0] * 6, [1] * 6, "(assert (<= Y_0 0))").replace(
        "(declare-const Y_1", "(declare-const Y_2 Real)(declare-const Y_1"
    )
    with pytest.raises(DimensionError, match=r"declares 3 outputs Y_j, the network computes 2"):
        verify_onnx(loop64, parse_property(text))


# --------------------------------------------------------------------- the bounds, sampled
def small_network(rng, n, width, act):
    W1, b1 = rng.normal(size=(width, n)), rng.normal(size=width)
    W2, b2 = rng.normal(size=(2, width)), rng.normal(size=2)
    nodes = [
        helper.make_node("Gemm", ["x", "W1", "b1"], ["h"], transB=1),
        helper.make_node(act, ["h"], ["a"]),
        helper.make_node("Gemm", ["a", "W2", "b2"], ["y"], transB=1),
    ]
    inits = [numpy_helper.from_array(v, k) for k, v in {"W1": W1, "b1": b1, "W2": W2, "b2": b2}.items()]
    graph = helper.make_graph(
        nodes,
        "g",
        [helper.make_tensor_value_info("x", TensorProto.DOUBLE, ["N", n])],
        [helper.make_tensor_value_info("y", TensorProto.DOUBLE, ["N", 2])],
        initializer=inits,
    )
    return helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])


@settings(deadline=None, max_examples=15)
@given(
    st.integers(0, 2**31),
    st.sampled_from(["Relu", "Tanh"]),
    st.floats(1e-3, 2.0),
    st.fractions(-3, 3, max_denominator=7),
    st.fractions(-3, 3, max_denominator=7),
    st.fractions(-3, 3, max_denominator=7),
)
def test_row_lower_bounds_lie_below_every_sampled_value(seed, act, width, a0, a1, c):
    """Each row's lower bound (intervals, affine forms, mean value, coefficient correction) is
    below the row's value at sampled points of random boxes of a random network."""
    rng = np.random.default_rng(seed)
    fn = from_onnx(small_network(rng, 3, 5, act), check_points=0)
    rows = [Row((a0, a1), c, False), Row((Fraction(1), Fraction(-1)), Fraction(0), True)]
    bounds = RowBounds(fn, rows)
    lo = rng.uniform(-2, 2, size=(8, 3))
    hi = lo + rng.uniform(0, width, size=(8, 3))
    L, ok, _ = bounds.lower(lo, hi)
    X = rng.uniform(lo[:, None, :], hi[:, None, :], size=(8, 200, 3))
    Y = np.array(fn.map(8 * 200)(X.reshape(-1, 3).T), dtype=float).T.reshape(8, 200, 2)
    for k, row in enumerate(rows):
        g = float(row.const) + Y @ np.array([float(a) for a in row.coeffs])
        slack = 1e-9 * (1 + np.abs(Y).sum(axis=2).max(axis=1))  # the float64 sampling's own rounding
        assert ok[k].all() and np.all(L[k] <= g.min(axis=1) + slack)


def test_a_network_undefined_on_part_of_the_box_is_never_proved_there():
    """``y = sqrt(x)`` on ``x in [-1, 0.25]``, unsafe ``y >= 1``: where it is defined, ``y <= 0.5``
    (the enclosure proves it), but for ``x < 0`` it is NaN (ONNX Runtime and CasADi). A box that
    holds such points is flagged undefined and never proved, so the answer is unknown, and no
    NaN output is taken for a counterexample of either row."""
    x = helper.make_tensor_value_info("x", TensorProto.DOUBLE, ["N", 1])
    y = helper.make_tensor_value_info("y", TensorProto.DOUBLE, ["N", 1])
    graph = helper.make_graph([helper.make_node("Sqrt", ["x"], ["y"])], "sqrt", [x], [y])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    for body in ("(assert (>= Y_0 1))", "(assert (<= Y_0 -1))"):
        res = verify_onnx(model, one_d("(assert (>= X_0 -1)) (assert (<= X_0 0.25))" + body), max_depth=6)
        assert res.status == "unknown" and res.open_boxes > 0, res
