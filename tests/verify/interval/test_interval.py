"""lyapcert.verify.interval: interval (and affine) bounds of CasADi graphs are sound.

* property test: random expressions built from the covered operations, random boxes; every
  sampled point's float64 value lies inside the bounds, in plain interval mode and with affine
  forms;
* outward rounding against exact rational arithmetic (``fractions``) for ``+ - * / sqrt`` and
  against 60-digit ``mpmath`` for the libm functions;
* tricky operations one by one, the decorations, and the loud failure on an uncovered op.
"""

from __future__ import annotations

import math
import sys
from fractions import Fraction

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lyapcert.verify import COVERED_OPS, IntervalFunction, UnsupportedOpError, interval_eval
from lyapcert.verify.interval import fpu_check

N_IN = 3
#: examples per property test: more than the CI profile's 25, scaled up with HYPOTHESIS_PROFILE=thorough
MANY = max(60, 2 * settings.default.max_examples)


# ------------------------------------------------------------------------------ random graphs
def _unary(name, e):
    return {
        "neg": lambda: -e,
        "sq": lambda: e * e,
        "twice": lambda: e + e,
        "sqrt": lambda: ca.sqrt(e),
        "exp": lambda: ca.exp(e),
        "log": lambda: ca.log(e),
        "log1p": lambda: ca.log1p(e),
        "expm1": lambda: ca.expm1(e),
        "tanh": lambda: ca.tanh(e),
        "sin": lambda: ca.sin(e),
        "cos": lambda: ca.cos(e),
        "atan": lambda: ca.atan(e),
        "sinh": lambda: ca.sinh(e),
        "cosh": lambda: ca.cosh(e),
        "asinh": lambda: ca.asinh(e),
        "fabs": lambda: ca.fabs(e),
        "inv": lambda: 1 / e,
        "sign": lambda: ca.sign(e),
        "floor": lambda: ca.floor(e),
        "cube": lambda: e**3,
        "pow_half": lambda: e**0.5,
        "pow_m2": lambda: e ** (-2),
        "pow_2_5": lambda: e**2.5,
    }[name]()


UNARY = ("neg", "sq", "twice", "sqrt", "exp", "log", "log1p", "expm1", "tanh", "sin", "cos", "atan", "sinh",
         "cosh", "asinh", "fabs", "inv", "sign", "floor", "cube", "pow_half", "pow_m2", "pow_2_5")
BINARY = ("add", "sub", "mul", "div", "fmax", "fmin", "pow", "hypot", "if_lt", "if_le", "if_eq", "and_or")


def _binary(name, a, b):
    return {
        "add": lambda: a + b,
        "sub": lambda: a - b,
        "mul": lambda: a * b,
        "div": lambda: a / b,
        "fmax": lambda: ca.fmax(a, b),
        "fmin": lambda: ca.fmin(a, b),
        "pow": lambda: a**b,
        "hypot": lambda: ca.hypot(a, b),
        "if_lt": lambda: ca.if_else(a < b, a * b, a - b),
        "if_le": lambda: ca.if_else(a <= 0.5, b, a),
        "if_eq": lambda: ca.if_else(a == b, a, 2 * b),
        "and_or": lambda: ca.if_else(ca.logic_and(a > 0, b < 0), a, ca.if_else(ca.logic_or(a > 1, b > 1), b, -a)),
    }[name]()


@st.composite
def expressions(draw, depth=0):
    """A random tree over the inputs x0..x2 (SX), as (builder, description)."""
    if depth >= 4 or draw(st.integers(0, 3)) == 0:
        if draw(st.booleans()):
            i = draw(st.integers(0, N_IN - 1))
            return (lambda x, i=i: x[i]), f"x{i}"
        c = draw(st.floats(-3, 3, allow_nan=False).map(lambda v: round(v, 3)))
        return (lambda x, c=c: ca.SX(c)), repr(c)
    if draw(st.booleans()):
        op = draw(st.sampled_from(UNARY))
        f, d = draw(expressions(depth + 1))
        return (lambda x, f=f, op=op: _unary(op, f(x))), f"{op}({d})"
    op = draw(st.sampled_from(BINARY))
    f, d = draw(expressions(depth + 1))
    g, e = draw(expressions(depth + 1))
    return (lambda x, f=f, g=g, op=op: _binary(op, f(x), g(x))), f"{op}({d}, {e})"


@st.composite
def boxes(draw, count=6):
    lo, hi = [], []
    for _ in range(count):
        c = np.array(draw(st.lists(st.floats(-2.5, 2.5), min_size=N_IN, max_size=N_IN)))
        w = np.array(draw(st.lists(st.sampled_from([0.0, 1e-6, 1e-3, 0.05, 0.3, 1.0, 3.0]), min_size=N_IN, max_size=N_IN)))
        lo.append(c - w / 2)
        hi.append(c + w / 2)
    return np.array(lo).T, np.array(hi).T


def _samples(lo, hi, rng, m=24):
    """Corners, the centre and random points of each box: (n, B, m)."""
    n, B = lo.shape
    pts = [lo, hi, 0.5 * (lo + hi), np.where(np.arange(n)[:, None] % 2 == 0, lo, hi)]
    pts += [rng.uniform(lo, hi) for _ in range(m - len(pts))]
    return np.stack(pts, axis=2)


def _overflows(fn, X):
    """Where some intermediate value of ``fn`` at the points ``X`` (columns) overflows: its
    interval at the point box reaches beyond ``1e300`` (or is unbounded). Every instruction's
    value but the inputs and outputs becomes an output of one function, bounded at once."""
    nodes = fn.instructions_sx()
    skip = (ca.OP_INPUT, ca.OP_OUTPUT)
    inner = [nodes[k] for k in range(fn.n_instructions()) if fn.instruction_id(k) not in skip]
    res = IntervalFunction(ca.Function("nodes", fn.sx_in(), [ca.vertcat(*inner) if inner else ca.SX(0, 1)]))(X, X)
    return (~(np.abs(res.lo[0]) < 1e300) | ~(np.abs(res.hi[0]) < 1e300)).any(axis=0)


def _check_enclosure(fn, res, lo, hi, rng, what):
    """Every sample where the function is defined (its point box is flagged defined) has its
    float64 value inside the box's bounds; a NaN in a box flagged defined is an error."""
    P = _samples(lo, hi, rng)
    n, B, m = P.shape
    flat = P.reshape(n, -1)
    vals = np.array(fn.map(B * m)(flat), dtype=float).reshape(-1, B, m)
    at_points = IntervalFunction(fn)(flat, flat)
    # float64 overflows somewhere on the way (1/x^2 at x = 1e-160): a NaN there is no domain error
    big = _overflows(fn, flat).reshape(B, m)
    for k in range(vals.shape[0]):
        l, h = res.lo[0][k][:, None], res.hi[0][k][:, None]
        v = vals[k]
        defined_here = at_points.defined[0][k].reshape(B, m)
        assert not np.isnan(res.lo[0][k]).any() and not np.isnan(res.hi[0][k]).any(), f"NaN bound ({what})"
        assert np.all(res.lo[0][k] <= res.hi[0][k]), f"empty interval ({what})"
        ok = ~defined_here | np.isnan(v) | ((v >= l) & (v <= h))
        if not ok.all():
            b, j = np.argwhere(~ok)[0]
            raise AssertionError(
                f"{what}: value {v[b, j]!r} at {P[:, b, j].tolist()} outside [{l[b, 0]!r}, {h[b, 0]!r}] "
                f"(box {lo[:, b].tolist()} .. {hi[:, b].tolist()})"
            )
        # a NaN where nothing overflowed (so the real function is undefined there): the box must be flagged
        fin = np.isfinite(res.lo[0][k]) & np.isfinite(res.hi[0][k])
        nan_box = (np.isnan(v) & ~big).any(axis=1) & fin
        assert not np.any(nan_box & res.defined[0][k]), f"{what}: NaN in a box flagged defined"


@settings(max_examples=MANY)
@given(expr=expressions(), bx=boxes(), seed=st.integers(0, 2**16))
def test_random_expressions_are_enclosed(expr, bx, seed):
    build, desc = expr
    x = ca.SX.sym("x", N_IN)
    e = build(x)
    fn = ca.Function("f", [x], [ca.vertcat(e, 2 * e - x[0])])
    lo, hi = bx
    F = IntervalFunction(fn)
    for affine in (False, True):
        res = F(lo, hi, affine=affine)
        _check_enclosure(fn, res, lo, hi, np.random.default_rng(seed), f"{desc} (affine={affine})")


@settings(max_examples=MANY // 2)
@given(expr=expressions(), bx=boxes(count=3), seed=st.integers(0, 2**16))
def test_gradients_of_random_expressions_are_enclosed(expr, bx, seed):
    """The graphs casadi.gradient writes (the ones certify bounds) hold their values too."""
    build, desc = expr
    x = ca.SX.sym("x", N_IN)
    e = build(x)
    fn = ca.Function("g", [x], [ca.gradient(e, x)])
    lo, hi = bx
    for affine in (False, True):
        res = IntervalFunction(fn, affine=affine)(lo, hi)
        _check_enclosure(fn, res, lo, hi, np.random.default_rng(seed), f"grad {desc} (affine={affine})")


def _family_names() -> list[str]:
    from lyapcert.energies import names

    return list(names())


@pytest.mark.parametrize(
    "name",
    # every family; WSAQF, NEUM and the paper's REF (graphs of the same operations as QF, ICNN
    # and REF) in the slow run
    [n if n in ("qf", "sos", "icnn", "ref") else pytest.param(n, marks=pytest.mark.slow) for n in _family_names()],
)
def test_energy_and_field_graphs_are_enclosed(name):
    """Every energy family's V, gradV and the projected field of Eq. 5, on random boxes."""
    import torch

    from lyapcert.dynamics import StableDynamics
    from lyapcert.energies import make
    from lyapcert.verify.core.problem import Problem

    rng = np.random.default_rng(0)
    torch.manual_seed(1)
    V = make(name, 2)
    model = StableDynamics(V, hidden=[6, 6])
    p = Problem(V, model)
    fn = ca.Function("t", [p.x], [ca.vertcat(p.V, p.gradV, p.f, p.Vdot)])
    c = rng.uniform(-1.5, 1.5, size=(2, 8))
    w = np.array([0.2, 0.02, 0.002, 0.0])[rng.integers(0, 4, size=(2, 8))]
    lo, hi = c - w, c + w
    F = IntervalFunction(fn)
    assert set(F.op_counts) <= set(COVERED_OPS)
    for affine in (False, True):
        _check_enclosure(fn, F(lo, hi, affine=affine), lo, hi, rng, f"{name} (affine={affine})")


# ------------------------------------------------------------------------------ rounding
def _one(fn_expr, a, b=None):
    x = ca.SX.sym("x", 2)
    f = ca.Function("f", [x], [fn_expr(x)])
    pt = np.array([a, 0.0 if b is None else b])
    (lo, hi), = interval_eval(f, pt, pt)
    return float(lo[0, 0]), float(hi[0, 0])


finite = st.floats(-1e300, 1e300, allow_nan=False, allow_infinity=False).filter(lambda v: v == 0 or abs(v) > 1e-300)


@settings(max_examples=MANY)
@given(a=finite, b=finite)
def test_arithmetic_is_rounded_outward_exactly(a, b):
    """Point boxes: the exact rational result lies in the bounds (IEEE 754 correctly rounded ops)."""
    A, Bf = Fraction(a), Fraction(b)
    cases = [(lambda x: x[0] + x[1], A + Bf), (lambda x: x[0] - x[1], A - Bf), (lambda x: x[0] * x[1], A * Bf)]
    if b != 0:
        cases.append((lambda x: x[0] / x[1], A / Bf))
    for expr, exact in cases:
        lo, hi = _one(expr, a, b)
        if math.isfinite(lo):
            assert Fraction(lo) <= exact
        if math.isfinite(hi):
            assert exact <= Fraction(hi)
    if a >= 0:
        lo, hi = _one(lambda x: ca.sqrt(x[0]), a)
        assert lo >= 0 and Fraction(lo) ** 2 <= A <= Fraction(hi) ** 2


@settings(max_examples=MANY)
@given(a=st.floats(-30, 30, allow_nan=False))
def test_libm_functions_are_rounded_outward(a):
    mp = pytest.importorskip("mpmath")
    mp.mp.dps = 60
    A = mp.mpf(a)
    cases = [(ca.exp, mp.exp(A)), (ca.tanh, mp.tanh(A)), (ca.sin, mp.sin(A)), (ca.cos, mp.cos(A)),
             (ca.atan, mp.atan(A)), (ca.sinh, mp.sinh(A)), (ca.asinh, mp.asinh(A)), (ca.expm1, mp.expm1(A))]
    if a > 0:
        cases += [(ca.log, mp.log(A)), (ca.log1p, mp.log1p(A)), (lambda v: v**2.5, A ** mp.mpf(2.5))]
    for f, exact in cases:
        lo, hi = _one(lambda x: f(x[0]), a)
        assert mp.mpf(lo) <= exact <= mp.mpf(hi), (f, a, lo, hi, exact)
        assert lo < hi or lo == hi == float(exact)  # widened, unless exact


def _ulps_from(x, n, toward):
    for _ in range(n):
        x = np.nextafter(x, toward)
    return x


@settings(max_examples=MANY)
@given(x=st.floats(allow_nan=False))
def test_rounding_helpers_move_bounds_outward(x):
    """The rounding contract on its own, for every float (subnormals, 0, +-MAX, +-inf): at least
    1 ulp outward (7 for libm results); a sum is not pushed past 0; never NaN, never +inf as a
    lower bound nor -inf as an upper one."""
    from lyapcert.verify.interval.rounding import (
        round_down, round_down_libm, round_down_sum, round_up, round_up_libm, round_up_sum,
    )

    a = np.array([x])
    for down, up, ulps in ((round_down, round_up, 1), (round_down_libm, round_up_libm, 7), (round_down_sum, round_up_sum, 1)):
        with np.errstate(over="ignore"):  # near +-MAX the widening overflows to +-inf, soundly
            lo, hi = float(down(a)[0]), float(up(a)[0])
            ulps_down, ulps_up = _ulps_from(x, ulps, -math.inf), _ulps_from(x, ulps, math.inf)
        assert not (math.isnan(lo) or math.isnan(hi)) and lo < math.inf and hi > -math.inf
        assert lo <= x <= hi or not math.isfinite(x)
        if down is round_down_sum and abs(x) < 2.0**-1022:  # subnormal or 0: exact, never past 0
            assert (lo >= 0) == (x >= 0) and (hi <= 0) == (x <= 0) and (x != 0 or lo == hi == 0)
        elif math.isfinite(x):
            assert lo <= ulps_down and hi >= ulps_up
        else:
            assert (lo, hi) == ((-math.inf, -sys.float_info.max) if x < 0 else (sys.float_info.max, math.inf))


def test_widening_is_a_few_ulps():
    lo, hi = _one(lambda x: x[0] + x[1], 0.1, 0.2)
    s = 0.1 + 0.2
    assert np.nextafter(s, -1) >= lo >= np.nextafter(np.nextafter(s, -1), -1) and s < hi <= np.nextafter(np.nextafter(s, 2), 2)
    lo, hi = _one(lambda x: ca.exp(x[0]), 1.0)
    assert (math.e - lo) / math.ulp(math.e) < 12 and (hi - math.e) / math.ulp(math.e) < 12


# ------------------------------------------------------------------------------ tricky ops
def bounds(expr, lo, hi, n=1, affine=False):
    x = ca.SX.sym("x", n)
    f = ca.Function("f", [x], [expr(x)])
    res = IntervalFunction(f, affine=affine)(np.atleast_1d(np.asarray(lo, float)), np.atleast_1d(np.asarray(hi, float)))
    return res.lo[0][0, 0], res.hi[0][0, 0], bool(res.defined[0][0, 0]), bool(res.continuous[0][0, 0])


def test_sq_and_powers_over_intervals_holding_zero():
    lo, hi, d, _ = bounds(lambda x: x[0] * x[0], -2.0, 1.0)
    assert lo == 0.0 and 4.0 <= hi < 4.0 + 1e-14 and d
    lo, hi, _, _ = bounds(lambda x: x[0] ** 4, -2.0, 1.0)
    assert lo == 0.0 and 16.0 <= hi < 16.0 + 1e-12
    # casadi writes x**3 as x * sq(x): sound, with the dependency loss of a product ([-8, 4])
    lo, hi, _, _ = bounds(lambda x: x[0] ** 3, -2.0, 1.0)
    assert -8.0 - 1e-12 < lo <= -8.0 and 1.0 <= hi < 4.0 + 1e-12
    # integer exponents that reach OP_CONSTPOW (through the op itself): odd, even, negative
    from lyapcert.verify.interval import i_constpow

    lo, hi, _ = i_constpow(np.array([-2.0]), np.array([1.0]), 3.0)
    assert -8.0 - 1e-12 < lo[0] <= -8.0 and 1.0 <= hi[0] < 1.0 + 1e-14
    lo, hi, _ = i_constpow(np.array([-2.0]), np.array([1.0]), 6.0)
    assert lo[0] == 0.0 and 64.0 <= hi[0] < 64.0 + 1e-12
    lo, hi, d = i_constpow(np.array([-2.0, -2.0]), np.array([-0.5, 1.0]), -3.0)
    assert -8.0 - 1e-12 < lo[0] <= -8.0 and -0.125 <= hi[0] < -0.125 + 1e-15
    assert lo[1] == -np.inf and hi[1] == np.inf and d is not None and d.tolist() == [True, False]
    lo, hi, d, _ = bounds(lambda x: x[0] ** (-2), -1.0, 2.0)
    assert lo == -np.inf and hi == np.inf and not d
    lo, hi, d, _ = bounds(lambda x: x[0] ** (-2), 0.5, 2.0)
    assert 0.25 - 1e-14 < lo <= 0.25 and 4.0 <= hi < 4.0 + 1e-13 and d
    # non-integer exponent: defined for x >= 0 only; the hull is taken there and the box flagged
    lo, hi, d, _ = bounds(lambda x: x[0] ** 0.5, -1.0, 4.0)
    assert lo == 0.0 and 2.0 <= hi < 2.0 + 1e-13 and not d
    lo, hi, d, _ = bounds(lambda x: x[0] ** 2.5, 1.0, 4.0)
    assert 1.0 - 1e-14 < lo <= 1.0 and 32.0 <= hi < 32.0 + 1e-12 and d
    lo, hi, d, _ = bounds(lambda x: x[0] ** x[1], [-1.0, 1.0], [2.0, 2.0], n=2)
    assert lo == 0.0 and hi >= 4.0 and not d


def test_division_by_an_interval_holding_zero_is_unbounded_never_nan():
    for den in ((-1.0, 1.0), (0.0, 1.0), (-1.0, 0.0), (0.0, 0.0)):
        lo, hi, d, _ = bounds(lambda x: x[0] / x[1], [1.0, den[0]], [2.0, den[1]], n=2)
        assert lo == -np.inf and hi == np.inf and not d
    lo, hi, d, _ = bounds(lambda x: 1 / x[0], 0.5, 2.0)
    assert 0.5 - 1e-15 < lo <= 0.5 and 2.0 <= hi < 2.0 + 1e-14 and d
    # 0 * [-inf, inf] is 0, not NaN
    lo, hi, _, _ = bounds(lambda x: x[0] * (1 / x[1]), [0.0, -1.0], [0.0, 1.0], n=2)
    assert lo == 0.0 == hi or (lo <= 0.0 <= hi and not (np.isnan(lo) or np.isnan(hi)))
    # inf - inf cannot appear: exp overflow on both sides
    lo, hi, _, _ = bounds(lambda x: ca.exp(x[0]) - ca.exp(2 * x[0]), 400.0, 800.0)
    assert not (np.isnan(lo) or np.isnan(hi)) and lo == -np.inf


def _close_below(lo, v):
    return lo <= v < lo + 20 * math.ulp(v)  # libm results are widened by 7-16 ulps


def _close_above(hi, v):
    return hi - 20 * math.ulp(v) < v <= hi


def test_sin_cos_over_wide_and_narrow_intervals():
    assert bounds(lambda x: ca.sin(x[0]), 0.0, 10.0)[:2] == (-1.0, 1.0)
    assert bounds(lambda x: ca.cos(x[0]), 1e7, 1e7 + 1.0)[:2] == (-1.0, 1.0)
    lo, hi, _, _ = bounds(lambda x: ca.sin(x[0]), 0.1, 1.0)
    assert _close_below(lo, math.sin(0.1)) and _close_above(hi, math.sin(1.0))
    lo, hi, _, _ = bounds(lambda x: ca.sin(x[0]), 1.0, 2.0)  # holds pi/2
    assert hi == 1.0 and _close_below(lo, math.sin(1.0))
    lo, hi, _, _ = bounds(lambda x: ca.cos(x[0]), -0.5, 0.5)
    assert hi == 1.0 and _close_below(lo, math.cos(0.5))
    lo, hi, _, _ = bounds(lambda x: ca.cos(x[0]), 3.0, 3.2)  # holds pi
    assert lo == -1.0 and _close_above(hi, math.cos(3.0))
    lo, hi, _, _ = bounds(lambda x: ca.sin(x[0]), -4.0, -3.5)  # decreasing there: no extremum
    assert _close_below(lo, math.sin(-3.5)) and _close_above(hi, math.sin(-4.0))


def test_if_else_fmax_and_decorations():
    expr = lambda x: ca.if_else(x[0] > 0, x[0], -2 * x[0])  # noqa: E731
    lo, hi, d, c = bounds(expr, 0.5, 2.0)
    assert 0.5 - 1e-15 < lo <= 0.5 and 2.0 <= hi < 2.0 + 1e-15 and d and c
    lo, hi, d, c = bounds(expr, -1.0, 2.0)
    assert lo <= 0.0 and hi >= 2.0 and d and not c  # undecided switch: not continuous on the box
    # a branch that is provably not taken does not make the box undefined
    lo, hi, d, c = bounds(lambda x: ca.if_else(x[0] > 0, ca.sqrt(x[0]), 0), -2.0, -1.0)
    assert lo == hi == 0.0 and d and c
    lo, hi, d, _ = bounds(lambda x: ca.sqrt(x[0]), -2.0, -1.0)
    assert not d
    lo, hi, d, c = bounds(lambda x: ca.fmax(x[0], x[1]), [-1.0, 0.0], [1.0, 0.5], n=2)
    assert (lo, hi) == (0.0, 1.0) and d and c  # fmax is continuous
    lo, hi, _, _ = bounds(lambda x: ca.fmin(x[0], 0.25), -1.0, 1.0)
    assert (lo, hi) == (-1.0, 0.25)
    lo, hi, _, c = bounds(lambda x: ca.sign(x[0]), -1.0, 1.0)
    assert (lo, hi) == (-1.0, 1.0) and not c
    lo, hi, _, _ = bounds(lambda x: ca.fabs(x[0]), -3.0, 1.0)
    assert (lo, hi) == (0.0, 3.0)


def test_derivative_of_fmax_stays_bounded():
    """casadi writes d fmax(a, b)/da as (b <= a) / ((a <= b) + (b <= a)); the sum is >= 1."""
    x = ca.SX.sym("x", 2)
    g = ca.Function("g", [x], [ca.gradient(ca.fmax(x[0], x[1]) + ca.log1p(ca.exp(-ca.fabs(x[0]))), x)])
    res = IntervalFunction(g)(np.array([-1.0, -1.0]), np.array([1.0, 1.0]))
    assert np.all(np.isfinite(res.lo[0])) and np.all(np.isfinite(res.hi[0]))
    assert res.lo[0][1, 0] >= -1e-200 and res.hi[0][1, 0] <= 1 + 1e-15


def test_affine_forms_remove_the_dependency_problem():
    x = ca.SX.sym("x", 2)
    expr = (x[0] + x[1]) * (x[0] - x[1]) - (x[0] * x[0] - x[1] * x[1]) + ca.tanh(x[0]) - ca.tanh(x[0])
    f = ca.Function("f", [x], [expr, ca.exp(x[0]) * ca.exp(-x[0])])
    lo, hi = np.array([0.9, 0.4]), np.array([1.1, 0.6])
    plain = IntervalFunction(f)(lo, hi)
    aff = IntervalFunction(f, affine=True)(lo, hi)
    w_plain = plain.hi[0][0, 0] - plain.lo[0][0, 0]
    w_aff = aff.hi[0][0, 0] - aff.lo[0][0, 0]
    assert w_plain > 0.5 and w_aff < 0.1 * w_plain and aff.lo[0][0, 0] <= 0.0 <= aff.hi[0][0, 0]
    assert aff.hi[1][0, 0] - aff.lo[1][0, 0] < 0.1 < plain.hi[1][0, 0] - plain.lo[1][0, 0]


# ------------------------------------------------------------------------------ interface
def test_uncovered_op_fails_loudly_naming_it():
    x = ca.SX.sym("x", 2)
    with pytest.raises(UnsupportedOpError, match="OP_ERF"):
        IntervalFunction(ca.Function("f", [x], [ca.erf(x[0]) + x[1]]))
    with pytest.raises(UnsupportedOpError, match="OP_ATAN2"):
        IntervalFunction(ca.Function("f", [x], [ca.atan2(x[0], x[1])]))
    assert "OP_TANH" in COVERED_OPS and "OP_ERF" not in COVERED_OPS


def test_mx_functions_are_expanded_and_match_sx():
    xm = ca.MX.sym("x", 2)
    W = np.array([[1.0, -2.0], [0.5, 3.0]])
    fm = ca.Function("f", [xm], [ca.tanh(ca.mtimes(W, xm)) + ca.sumsqr(xm)])
    xs = ca.SX.sym("x", 2)
    fs = ca.Function("f", [xs], [ca.tanh(ca.mtimes(W, xs)) + ca.sumsqr(xs)])
    lo, hi = np.array([[-1.0, 0.0], [0.2, 0.4]]), np.array([[-0.5, 0.1], [0.3, 1.0]])
    a, b = IntervalFunction(fm)(lo, hi), IntervalFunction(fs)(lo, hi)
    np.testing.assert_array_equal(a.lo[0], b.lo[0])
    np.testing.assert_array_equal(a.hi[0], b.hi[0])


def test_bad_inputs_are_rejected():
    x = ca.SX.sym("x", 2)
    F = IntervalFunction(ca.Function("f", [x], [x[0] * x[1]]))
    with pytest.raises(ValueError, match="shape"):
        F(np.zeros(3), np.ones(3))
    with pytest.raises(ValueError, match="lo <= hi"):
        F(np.ones(2), np.zeros(2))
    with pytest.raises(ValueError, match="finite"):
        F(np.array([0.0, -np.inf]), np.ones(2))
    with pytest.raises(ValueError, match="casadi.Function"):
        IntervalFunction(lambda v: v)


def test_fpu_mode_is_checked():
    torch = pytest.importorskip("torch")
    fpu_check()
    if not torch.set_flush_denormal(True):
        pytest.skip("this CPU cannot flush denormals")
    try:
        with pytest.raises(RuntimeError, match="subnormals"):
            fpu_check()
    finally:
        torch.set_flush_denormal(False)
    fpu_check()
