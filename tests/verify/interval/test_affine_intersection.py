"""lyapcert.verify.interval, issue 27: affine results are never wider than plain intervals, and
parameters (inputs given as points) carry no noise symbol and stay exact.

* planted: a linear instruction after a nonlinear one on a wide box (``exp(x) + 1`` on
  ``[-20, 20]``): the form's range is ``+-9.7e9`` where the plain interval is ``[1, 4.9e8]``;
  before the fix the output kept only the form's range;
* property: on random graphs of the inclusion-isotone operations (``+ - *``, squares, scaling),
  every output interval with affine forms lies inside the plain one, and both enclose float64
  samples;
* parameters: refused unless ``lo == hi``; a parameter's result equals the same input's as a
  point; a rounded function of constants alone is not taken as an exact constant.
"""

from __future__ import annotations

from fractions import Fraction

import casadi as ca
import mpmath
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lyapcert.errors import InvalidInputError
from lyapcert.verify import IntervalFunction
from lyapcert.verify.interval.instructions import Binary, Constant, Input, Registers, Unary
from lyapcert.verify.interval.ops import i_exp, i_mul

N = 3


def test_a_linear_output_after_a_wide_nonlinear_op_is_the_plain_interval_or_tighter():
    x = ca.SX.sym("x", 1)
    F = ca.Function("f", [x], [ca.exp(x[0]) + 1.0, 3.0 * ca.exp(x[0]) - ca.tanh(x[0])])
    lo, hi = np.array([[-20.0]]), np.array([[20.0]])
    plain, aff = IntervalFunction(F)(lo, hi), IntervalFunction(F, affine=True)(lo, hi)
    for k in range(2):
        assert aff.lo[k][0, 0] >= plain.lo[k][0, 0] and aff.hi[k][0, 0] <= plain.hi[k][0, 0]
    assert aff.lo[0][0, 0] >= 1.0 - 1e-12  # exp(x) + 1 > 1: the old form's range went to -9.7e9


@st.composite
def isotone_graphs(draw, depth=0):
    """A random tree over x0..x2 of + - * square and scaling (inclusion-isotone operations)."""
    if depth >= 4 or draw(st.integers(0, 3)) == 0:
        if draw(st.booleans()):
            i = draw(st.integers(0, N - 1))
            return lambda x, i=i: x[i]
        c = draw(st.floats(-3, 3, allow_nan=False))
        return lambda x, c=c: ca.SX(c)
    op = draw(st.sampled_from(["add", "sub", "mul", "sq", "scale", "neg"]))
    f = draw(isotone_graphs(depth + 1))
    if op in ("sq", "scale", "neg"):
        c = draw(st.floats(-4, 4, allow_nan=False))
        return {
            "sq": lambda x, f=f: f(x) * f(x),
            "scale": lambda x, f=f, c=c: c * f(x),
            "neg": lambda x, f=f: -f(x),
        }[op]
    g = draw(isotone_graphs(depth + 1))
    return {
        "add": lambda x, f=f, g=g: f(x) + g(x),
        "sub": lambda x, f=f, g=g: f(x) - g(x),
        "mul": lambda x, f=f, g=g: f(x) * g(x),
    }[op]


@settings(max_examples=60)
@given(
    build=isotone_graphs(),
    c=st.lists(st.floats(-2, 2), min_size=N, max_size=N),
    w=st.lists(st.sampled_from([0.0, 1e-3, 0.1, 1.0, 4.0]), min_size=N, max_size=N),
    seed=st.integers(0, 2**16),
)
def test_affine_intervals_lie_inside_plain_ones(build, c, w, seed):
    x = ca.SX.sym("x", N)
    e = build(x)
    F = ca.Function("f", [x], [ca.vertcat(e, e * e - x[0], 2.0 * e + x[1])])
    lo = (np.array(c) - np.array(w) / 2)[:, None]
    hi = (np.array(c) + np.array(w) / 2)[:, None]
    plain, aff = IntervalFunction(F)(lo, hi), IntervalFunction(F, affine=True)(lo, hi)
    assert np.all(aff.lo[0] >= plain.lo[0]) and np.all(aff.hi[0] <= plain.hi[0])
    pts = np.random.default_rng(seed).uniform(lo, hi, size=(N, 32))
    vals = np.array(F(pts), dtype=float)
    assert np.all(vals >= aff.lo[0]) and np.all(vals <= aff.hi[0])


def test_parameters_must_be_points_and_cost_no_width():
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 2)
    F = ca.Function("f", [x, u], [ca.jtimes(ca.tanh(x[0] * x[1]) + x[0] ** 2, x, u)])
    lo, hi = np.array([[0.1], [0.2]]), np.array([[0.3], [0.5]])
    u0 = np.array([[0.7], [-1.3]])
    as_param = IntervalFunction(F, affine=True, parameters=(1,))
    with pytest.raises(InvalidInputError, match="parameter"):
        as_param([lo, u0], [hi, u0 + 1e-9])
    with pytest.raises(InvalidInputError, match="input indices"):
        IntervalFunction(F, parameters=(2,))
    r = as_param([lo, u0], [hi, u0])
    ref = IntervalFunction(F, affine=True)([lo, u0], [hi, u0])
    assert r.forms is not None and r.forms[0][0].shape[1] == 1 + 2  # centre and the two symbols of x only
    np.testing.assert_allclose([r.lo[0][0, 0], r.hi[0][0, 0]], [ref.lo[0][0, 0], ref.hi[0][0, 0]], rtol=1e-12)
    pts = np.random.default_rng(0).uniform(lo, hi, size=(2, 64))
    vals = np.array(F(pts, np.repeat(u0, 64, axis=1)), dtype=float)
    assert np.all(vals >= r.lo[0]) and np.all(vals <= r.hi[0])


def test_a_rounded_constant_is_not_taken_as_exact():
    """``exp(c)`` of a constant register is an interval ``[lo, hi]``, ``lo < hi``: using ``lo``
    as an exact constant in the next product's form would drop ``hi - lo``, and the form of
    ``exp(0.7) x`` at ``x = 2`` would end below the real value (planted through the register
    machine: CasADi folds such constants itself)."""
    regs = Registers(3, 0, [np.array([[2.0]])], [np.array([[2.0]])], 1, [1], 1, affine=True)
    Constant(0, 0.7).affine(regs)
    Unary(1, 0, i_exp, False, False).affine(regs)  # a function of constants alone, rounded
    assert np.all(regs.lo[1] < regs.hi[1])
    Input(2, 0, 0, 1).affine(regs)
    Binary(2, 1, 2, i_mul, False, False).affine(regs)
    Z, r = regs.form[2][:, 0], regs.radius[2][0]
    top = Fraction(float(Z[0])) + sum(Fraction(abs(float(z))) for z in Z[1:]) + Fraction(float(r))
    bottom = Fraction(float(Z[0])) - sum(Fraction(abs(float(z))) for z in Z[1:]) - Fraction(float(r))
    with mpmath.workdps(60):
        exact = Fraction(str(2 * mpmath.exp(mpmath.mpf(0.7))))
    assert bottom <= exact <= top
