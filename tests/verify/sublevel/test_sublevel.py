"""Sublevel-set certificates (lyapcert.verify.sublevel.proof) and the second-order form behind them.

Sound: a sublevel set that leaves the box, one that holds a needle of ``Vdot > 0``, and an
energy that is NaN on part of the set are never proved, and whatever is proved holds at random
points (hypothesis; scales from 1e-150 to 1e100). Complete where it should be: the reversed Van
der Pol oscillator with the quadratic V of its linearisation (the largest level within 1% of the
sampled one), fossil's stiff hi_ord_4 (cond(P) = 1.8e5) in a few hundred boxes. Plus the
report, its JSON and figure, and the options.
"""

from __future__ import annotations

import json

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.linalg import solve_continuous_lyapunov

from lyapcert.errors import InvalidInputError, UnknownNameError
from lyapcert.verify import (VERDICT_CERTIFIED, VERDICT_SUBLEVEL, SublevelReport, SublevelSet, certify, certify_sublevel,
                             largest_sublevel)
from lyapcert.verify.core.second_order import second_order_lower, second_order_upper
from lyapcert.verify.interval import IntervalFunction
from lyapcert.verify.core.problem import faithful_sx

BOX2 = ([-1.0, -1.0], [1.0, 1.0])


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def sx(n=2):
    return ca.SX.sym("x", n)


def quadratic(P):
    x = sx(len(P))
    return ca.Function("V", [x], [ca.bilin(ca.DM(P), x, x)])


def linear(A):
    x = sx(len(A))
    return ca.Function("f", [x], [ca.mtimes(ca.DM(A), x)])


def van_der_pol():
    """LyZNet's reversed Van der Pol (mu = 1) and the quadratic V of A^T P + P A = -I."""
    x = sx()
    f = ca.Function("f", [x], [ca.vertcat(-x[1], x[0] - (1 - x[0] ** 2) * x[1])])
    A = np.array([[0.0, -1.0], [1.0, -1.0]])
    return quadratic(solve_continuous_lyapunov(A.T, -np.eye(2))), f


def values(fn, P):
    out = fn.map(P.shape[0])(P.T)
    return np.array(out, dtype=float).T


def vdot(V, f, P):
    x = sx(P.shape[1])
    g = ca.gradient(V(x), x)
    return values(ca.Function("vd", [x], [ca.dot(g, f(x))]), P)[:, 0]


def assert_holds(rep, V, f, seed=0, m=20000):
    """Everything a certified report claims holds at random points: Vdot < 0 and V > 0 in
    {V <= c} outside the ball, V > c on the box's faces, V < c on the ball."""
    lo, hi, c, r = np.array(rep.lo), np.array(rep.hi), rep.c, rep.r_min
    rng = np.random.default_rng(seed)
    P = rng.uniform(lo, hi, size=(m, lo.size))
    v = values(V, P)[:, 0]
    inside = (v <= c) & (np.linalg.norm(P, axis=1) >= r)
    assert np.all(v[inside] > 0)
    assert np.all(vdot(V, f, P[inside]) < 0)
    F = rng.uniform(lo, hi, size=(2000, lo.size))
    axis = rng.integers(0, lo.size, 2000)
    F[np.arange(2000), axis] = np.where(rng.random(2000) < 0.5, lo[axis], hi[axis])
    assert np.all(values(V, F)[:, 0] > c)
    B = rng.normal(size=(2000, lo.size))
    B *= (r * rng.random((2000, 1)) ** (1 / lo.size)) / np.linalg.norm(B, axis=1, keepdims=True)
    assert np.all(values(V, B)[:, 0] < c)
    assert rep.boundary_min["lower"] > c > rep.ball_max


# =============================================================== planted: never proved
def test_a_sublevel_set_that_leaves_the_box_is_not_certified():
    V = quadratic(np.diag([1.0, 0.01]))  # {V <= 0.5} reaches x2 = +-7
    f = linear(-np.eye(2))
    rep = certify_sublevel(V, f, domain=SublevelSet(0.5, within=BOX2), time_limit=10)
    assert isinstance(rep, SublevelReport) and not rep.certified
    assert rep.verdict.startswith("not certified") and "boundary" in rep.verdict
    assert rep.boundary_min["sampled"] <= 0.5 and rep.c_refuted <= 0.5
    best = largest_sublevel(V, f, BOX2, time_limit=10)
    assert best.certified and best.c < 0.01 <= best.c_refuted + 1e-9
    assert_holds(best, V, f)


def needle_field(a=50.0, s=0.005, p=(0.3, 0.2)):
    """f = -x + a exp(-|x - p|^2 / s^2) x: Vdot = 2|x|^2 (a exp(...) - 1) > 0 on a disc of
    radius s sqrt(ln a) ~ 0.01 around p, where V = |x|^2 ~ 0.13."""
    x = sx()
    d = x - ca.DM(p)
    return ca.Function("f", [x], [-x + a * ca.exp(-ca.dot(d, d) / s**2) * x])


def test_a_needle_of_increasing_v_inside_the_set_is_never_proved():
    V, f = quadratic(np.eye(2)), needle_field()
    rep = certify_sublevel(V, f, domain=SublevelSet(0.5, within=BOX2), time_limit=8, max_boxes=40000)
    assert not rep.certified and rep.verdict.split(":")[0] in ("not certified", "undecided")
    # no proved leaf holds a point of the needle
    P = np.random.default_rng(1).normal([0.3, 0.2], 0.006, size=(4000, 2))
    bad = P[vdot(V, f, P) > 0]
    assert bad.shape[0] > 100
    L = rep.leaves
    proved = (np.asarray(L["status"]) == 0) & ~np.asarray(L["face"])
    for p in bad:
        assert not np.any(proved & np.all((L["lo"] <= p) & (p <= L["hi"]), axis=1))
    best = largest_sublevel(V, f, BOX2, time_limit=8)
    assert not best.certified or best.c < (values(V, bad)[:, 0]).min()
    if best.certified:
        assert_holds(best, V, f)


def test_an_energy_that_is_nan_on_part_of_the_set_is_not_certified():
    x = sx()
    with faithful_sx():  # log(x1 + 1.5) - log(x1 + 1.5): 0 where defined, NaN for x1 < -1.5
        expr = ca.dot(x, x) + (ca.log(x[0] + 1.5) - ca.log(x[0] + 1.5))
    V = ca.Function("V", [x], [expr])
    f = linear(-np.eye(2))
    box = ([-2.0, -2.0], [2.0, 2.0])
    rep = certify_sublevel(V, f, domain=SublevelSet(3.0, within=box), time_limit=8)
    assert not rep.certified
    best = largest_sublevel(V, f, box, time_limit=8)
    assert not best.certified or best.c < 1.5**2


def test_levels_below_float64_resolution_are_not_claimed():
    """At |x| ~ 1e-300 the squares underflow: V = |x|^2 is 0 in float64 and its bounds cannot
    separate it from 0, so nothing may be proved (although V > 0 holds in real arithmetic)."""
    V, f = quadratic(np.eye(2)), linear(-np.eye(2))
    box = ([-1e-300, -1e-300], [1e-300, 1e-300])
    assert not largest_sublevel(V, f, box, time_limit=5).certified
    assert not certify_sublevel(V, f, domain=SublevelSet(1e-305, within=box), time_limit=5).certified


# =============================================================== complete
def test_van_der_pol_quadratic_largest_level_matches_the_sampled_one():
    V, f = van_der_pol()
    box = ([-3.0, -3.0], [3.0, 3.0])
    rep = largest_sublevel(V, f, box, time_limit=30)
    assert rep.certified and rep.verdict == VERDICT_SUBLEVEL and rep.mode == "largest"
    # the sampled estimate: the smallest V where Vdot >= 0 on a fine grid (outside the ball)
    g = np.linspace(-3, 3, 801)
    P = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    P = P[np.linalg.norm(P, axis=1) > rep.r_min]
    sampled = values(V, P[vdot(V, f, P) >= 0])[:, 0].min()
    assert 0.99 * sampled <= rep.c <= sampled
    assert rep.c <= rep.c_refuted <= rep.c * (1 + 2e-3)
    vol = rep.volume
    assert vol["lower"] <= vol["estimate"] <= vol["upper"] and vol["upper"] - vol["lower"] < 0.02 * vol["estimate"]
    assert vol["lower"] > 6.4  # the brief's sampled area at c ~ 2.3 is 6.46
    assert_holds(rep, V, f)
    # the level itself, decided by certify; a larger one is refuted
    ok = certify_sublevel(V, f, domain=SublevelSet(0.98 * rep.c, within=box), time_limit=20)
    assert ok.certified and ok.mode == "level" and ok.c == pytest.approx(0.98 * rep.c)
    bad = certify_sublevel(V, f, domain=SublevelSet(1.02 * rep.c_refuted, within=box), time_limit=20)
    assert bad.verdict.startswith("not certified") and bad.counterexamples


def hi_ord_4():
    A = np.array([[0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1], [-576, -2400, -4180, -3980.0]])
    P = solve_continuous_lyapunov(A.T, -np.eye(4))
    return A, P


def test_fossil_hi_ord_4_ill_conditioned_quadratic_needs_few_boxes():
    A, P = hi_ord_4()
    assert np.linalg.cond(P) > 1e5
    V, f = quadratic(P), linear(A)
    rep = certify(V, f, domain=([-2.0] * 4, [2.0] * 4), time_limit=30)
    assert rep.certified and rep.verdict == VERDICT_CERTIFIED, rep.to_text()
    assert rep.settings["second_order"] is True and rep.boxes["evaluated"] < 5000
    assert rep.route_counts["positivity"].get("second_order", 0) > 0
    # an unstable twist is refuted, not proved
    A_bad = A.copy()
    A_bad[0, 0] = 0.2
    bad = certify(V, linear(A_bad), domain=([-2.0] * 4, [2.0] * 4), time_limit=5, max_boxes=5000)
    assert bad.verdict.startswith("not certified")


# =============================================================== the second-order form
@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000), rotate=st.booleans(), log_cond=st.floats(0.0, 6.0))
def test_second_order_bounds_enclose_random_quadratics_and_cubics(seed, rotate, log_cond):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 5))
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    P = Q @ np.diag(np.logspace(0, -log_cond, n) * rng.choice([-1, 1], n)) @ Q.T
    b, k = rng.normal(size=n), rng.normal(size=n) * 0.3
    with faithful_sx():
        x = sx(n)
        F = ca.bilin(ca.DM(P), x, x) + ca.dot(ca.DM(b), x) + ca.dot(ca.DM(k), x * x * x)
        H, g = ca.hessian(F, x)
        fn = IntervalFunction(ca.Function("F", [x], [F, g, ca.densify(H)]))
    B = 64
    c = rng.uniform(-2, 2, (B, n))
    w = 10 ** rng.uniform(-4, 0, (B, n))
    lo, hi = c - w, c + w
    cc = 0.5 * lo + 0.5 * hi
    r = fn(np.concatenate([lo, cc]).T, np.concatenate([hi, cc]).T)
    Hl, Hh = (a[:, :B].reshape(n, n, B, order="F") for a in (r.lo[2], r.hi[2]))
    d_lo, d_hi = (lo - cc).T, (hi - cc).T
    ub = second_order_upper(r.hi[0][0, B:], r.lo[1][:, B:], r.hi[1][:, B:], Hl, Hh, d_lo, d_hi, rotate)
    lb = second_order_lower(r.lo[0][0, B:], r.lo[1][:, B:], r.hi[1][:, B:], Hl, Hh, d_lo, d_hi, rotate)
    corners = np.array(np.meshgrid(*[[0.0, 1.0]] * n)).reshape(n, -1).T
    pts = np.concatenate([rng.uniform(size=(200, n)), corners])  # random points and the corners
    X = lo[:, None, :] + pts[None] * (hi - lo)[:, None, :]
    vals = values(ca.Function("f", [x], [F]), X.reshape(-1, n))[:, 0].reshape(B, -1)
    assert np.all(vals.max(axis=1) <= ub) and np.all(vals.min(axis=1) >= lb)


# =============================================================== property: proved means true
@settings(max_examples=6, deadline=None)
@given(seed=st.integers(0, 10_000), exponent=st.sampled_from([-150, -5, 0, 100]))
def test_whatever_is_proved_holds_at_random_points_at_every_scale(seed, exponent):
    rng = np.random.default_rng(seed)
    s = 10.0**exponent
    A = rng.normal(size=(2, 2)) - 2.2 * np.eye(2)
    A -= max(0.0, np.linalg.eigvals(A).real.max() + 0.3) * np.eye(2)
    P = solve_continuous_lyapunov(A.T, -np.eye(2)) / s**2  # V ~ |x / s|^2
    x = sx()
    # a cubic term that makes the largest level finite: f = A x + k |x / s|^2 x
    k = rng.uniform(0.2, 1.0)
    f = ca.Function("f", [x], [ca.mtimes(ca.DM(A), x) + k * ca.dot(x / s, x / s) * x])
    V = quadratic(P)
    box = (-2.0 * s * np.ones(2), 2.0 * s * np.ones(2))
    rep = largest_sublevel(V, f, box, time_limit=8, max_boxes=20000, volume_boxes=2000)
    if rep.certified:
        assert_holds(rep, V, f, seed=seed)
        level = certify_sublevel(V, f, domain=SublevelSet(0.9 * rep.c, within=box), time_limit=8, volume_boxes=2000)
        assert level.certified
        assert_holds(level, V, f, seed=seed + 1)
    else:
        assert np.isnan(rep.c) or not rep.verdict.startswith("certified")


# =============================================================== report and options
def test_report_text_json_and_plot(tmp_path):
    V, f = van_der_pol()
    rep = certify_sublevel(V, f, domain=SublevelSet(1.5, within=([-3.0, -3.0], [3.0, 3.0])), time_limit=10, volume_boxes=5000)
    assert rep.certified
    text = rep.to_text()
    assert "statement: S = {x in X : V(x) <= 1.5}" in text and rep.verdict in text and "volume" in text
    back = SublevelReport.from_json(json.loads(json.dumps(rep.to_json())))
    assert back.c == rep.c and back.volume == rep.volume and back.verdict == rep.verdict and back.leaves is None
    paths = rep.save(tmp_path)
    assert paths["json"].exists() and paths["figure"].exists()


def test_options_and_inputs_are_checked():
    V, f = van_der_pol()
    with pytest.raises(UnknownNameError, match="unknown sublevel option"):
        certify_sublevel(V, f, domain=SublevelSet(1.0, within=BOX2), bogus=1)
    with pytest.raises(InvalidInputError, match="second_order"):
        largest_sublevel(V, f, BOX2, second_order="yes")
    with pytest.raises(InvalidInputError, match="finite level"):
        certify_sublevel(V, f, domain=SublevelSet(float("nan"), within=BOX2))
    with pytest.raises(InvalidInputError, match="needs a field"):
        largest_sublevel(V, None, BOX2)
    with pytest.raises(InvalidInputError, match="takes the box itself"):
        largest_sublevel(V, f, SublevelSet(1.0, within=BOX2))
    with pytest.raises(InvalidInputError, match="must lie inside the box"):
        largest_sublevel(V, f, ([0.1, -1.0], [1.0, 1.0]))
    cut = largest_sublevel(V, f, ([-3.0, -3.0], [3.0, 3.0]), max_boxes=10)
    assert cut.verdict.startswith("undecided: the boxes budget") and cut.boxes["evaluated"] <= 10
    tiny_ball = certify_sublevel(V, f, domain=SublevelSet(1e-9, within=BOX2), r_min=0.5)
    assert tiny_ball.verdict.startswith("undecided") and "smaller r_min" in tiny_ball.verdict


def test_a_field_whose_target_is_not_an_equilibrium_has_no_region_of_attraction():
    """Follow-up of issue 25: ``f = -x + (1e-3, 0)`` has ``f(0) != 0`` (its equilibrium is at
    ``(1e-3, 0)``, inside the ball), and ``{|x|^2 <= c}`` was certified a region of attraction
    of the target by largest_sublevel and by certify on a SublevelSet. Now the equilibrium is
    an obligation there too: refuted, not certified; for ``f = -x`` it is proved and stated."""
    x = sx()
    V = quadratic(np.eye(2))
    shifted = ca.Function("f", [x], [-x + ca.DM([1e-3, 0.0])])
    for rep in (largest_sublevel(V, shifted, BOX2, time_limit=10),
                certify_sublevel(V, shifted, domain=SublevelSet(0.5, within=BOX2), time_limit=10)):
        assert not rep.certified and "the target is not an equilibrium (f(0) = [ 0.001" in rep.verdict
        assert any(n.startswith("equilibrium (refuted)") for n in rep.notes)
    good = largest_sublevel(V, linear(-np.eye(2)), BOX2, time_limit=10)
    assert good.certified and "The target is an equilibrium (f(0) = 0, f continuous at 0)" in good.statement
    assert any(n.startswith("equilibrium (proved)") for n in good.notes)


def test_certify_returns_one_report_type_and_names_certify_sublevel_for_a_sublevel_set():
    """certify(V, f, SublevelSet(...)) returned a SublevelReport; it is refused now, naming the
    entry point that proves a region of attraction (issue 26: one report type per entry point)."""
    V, f = quadratic(np.eye(2)), linear(-np.eye(2))
    with pytest.raises(InvalidInputError, match=r"certify_sublevel\(V, f, SublevelSet\(c, within=box\)\)"):
        certify(V, f, domain=SublevelSet(0.5, within=BOX2), time_limit=5)
    assert isinstance(certify_sublevel(V, f, domain=SublevelSet(0.5, within=BOX2), time_limit=5), SublevelReport)
