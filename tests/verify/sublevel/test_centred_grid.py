"""The centred grid of the volume bounds (lyapcert.verify.sublevel.area.centred_grid).

Sound: the bounds of ``V`` on every part hold at random points of it (hypothesis, over random
non-convex energies, boxes from 1e-4 to 1 wide and up to three dimensions), the parts tile their
box, a box on which ``V`` jumps is never cut (a planted step that the form, blind to the
jump, would misjudge), and across a kink, a cone's tip or a ridge the parts' bounds hold and no
volume outside the set is counted inside (a gradient enclosure taken on one side of the kink
would). Worth it: on an ellipse the bounds still bracket the exact area, several
times closer than without the grid.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.linalg import solve_continuous_lyapunov

from lyapcert.verify import SublevelSet, certify_sublevel
from lyapcert.verify.core.bounds import Bounders
from lyapcert.verify.core.problem import faithful_sx
from lyapcert.verify.interval import IntervalFunction
from lyapcert.verify.sublevel.area import centred_grid, centred_parts

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def bounders_of(expr, x):
    """The Bounders of ``x -> V`` as the sublevel proof builds them for the volume (affine forms)."""
    with faithful_sx():
        energy = IntervalFunction(ca.Function("V", [x], [expr, ca.gradient(expr, x)]), affine=True)
    return Bounders(energy=energy, grad_norm=None, vdot=None, mean_value=True), ca.Function("v", [x], [expr])


def values(fn, P):
    return np.array(fn.map(P.shape[0])(P.T), dtype=float).ravel()


def random_energy(rng, n):
    """A non-convex smooth ``V``: a quadratic, a cubic and a sine term with random weights."""
    x = ca.SX.sym("x", n)
    M = rng.normal(size=(n, n))
    P = M @ M.T + 0.1 * np.eye(n)
    k, a = rng.normal(size=n), rng.normal(size=n)
    return x, ca.bilin(ca.DM(P), x, x) + ca.dot(ca.DM(k), x**3) + 0.5 * ca.sin(ca.dot(ca.DM(a), x))


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(1, 3), k=st.integers(2, 6))
def test_the_bounds_on_every_part_hold_at_random_points_of_it(seed, n, k):
    rng = np.random.default_rng(seed)
    x, expr = random_energy(rng, n)
    bounders, V = bounders_of(expr, x)
    B = 12
    centre = rng.uniform(-1.5, 1.5, (B, n))
    half = 10 ** rng.uniform(-4, 0, (B, n))
    lo, hi = centre - half, centre + half
    parts = centred_parts(bounders, lo, hi, k)
    assert not parts.whole.any()  # a smooth V: every box is cut
    assert parts.lo.shape == (B * k**n, n)
    # the parts tile their box: inside it, volumes adding up, and each random point in one part
    q_lo, q_hi = parts.lo.reshape(B, k**n, n), parts.hi.reshape(B, k**n, n)
    assert np.all(q_lo >= lo[:, None]) and np.all(q_hi <= hi[:, None]) and np.all(q_lo <= q_hi)
    np.testing.assert_allclose(np.prod(q_hi - q_lo, axis=2).sum(axis=1), np.prod(hi - lo, axis=1), rtol=1e-9)
    u = rng.uniform(size=(B, 50, n))
    X = lo[:, None] + u * (hi - lo)[:, None]
    holds = np.all((X[:, :, None] >= q_lo[:, None]) & (X[:, :, None] <= q_hi[:, None]), axis=3)  # (B, 50, k^n)
    assert np.all(holds.sum(axis=2) >= 1)
    # the bounds of V on each part hold at random points of it and at its corners
    corners = np.array(np.meshgrid(*[[0.0, 1.0]] * n)).reshape(n, -1).T
    pts = np.concatenate([rng.uniform(size=(6, n)), corners])
    Y = parts.lo[:, None] + pts[None] * (parts.hi - parts.lo)[:, None]
    vals = values(V, Y.reshape(-1, n)).reshape(len(parts.lo), -1)
    assert np.all(vals.min(axis=1) >= parts.v_lo) and np.all(vals.max(axis=1) <= parts.v_hi)


def test_a_box_on_which_v_jumps_stays_whole_and_nothing_false_is_counted():
    # V = |x|^2 + 1 for x_1 > 0, |x|^2 else: its graph's gradient is 2x on both sides of the jump,
    # so the centred form, blind to it, would put all of a box across x_1 = 0 below c = V(centre) + a little
    x = ca.SX.sym("x", 2)
    expr = ca.dot(x, x) + ca.if_else(x[1] > 0, 1.0, 0.0)
    bounders, V = bounders_of(expr, x)
    lo = np.array([[0.1, -0.01], [0.1, 0.02]])  # the first holds the jump, the second does not
    hi = np.array([[0.12, 0.01], [0.12, 0.04]])
    c = 0.02
    parts = centred_parts(bounders, lo, hi, 4)
    assert parts.whole.tolist() == [True, False]
    grid = centred_grid(bounders, lo[:1], hi[:1], c, budget=10_000)
    assert grid.inside == 0.0 and len(grid.lo) == 1  # the box across the jump, whole and undecided
    pts = np.random.default_rng(0).uniform(lo[0], hi[0], (2000, 2))
    assert (values(V, pts) > c).any() and (values(V, pts) <= c).any()


def test_the_grid_brackets_an_ellipse_s_area_more_closely():
    A = np.array([[0.0, -1.0], [1.0, -1.0]])
    P = solve_continuous_lyapunov(A.T, -np.eye(2))
    x = ca.SX.sym("x", 2)
    V = ca.Function("V", [x], [ca.bilin(ca.DM(P), x, x)])
    f = ca.Function("f", [x], [ca.mtimes(ca.DM(A), x)])
    c = 1.0
    exact = np.pi * c / np.sqrt(np.linalg.det(P))
    dom = SublevelSet(c, within=([-3.0, -3.0], [3.0, 3.0]))
    gaps = {}
    for parts in (0, 1_000_000):
        rep = certify_sublevel(V, f, domain=dom, time_limit=20, volume_boxes=3000, volume_parts=parts)
        assert rep.certified
        vol = rep.volume
        assert vol["lower"] <= exact <= vol["upper"], (parts, vol, exact)
        assert vol["lower"] <= vol["estimate"] <= vol["upper"]
        gaps[parts] = vol["upper"] - vol["lower"]
    assert gaps[1_000_000] < gaps[0] / 4, gaps


@pytest.mark.parametrize(
    "make",
    [
        lambda x: ca.fabs(x[0]) + 2 * ca.fabs(x[1]),  # a kink: gradV jumps, V stays Lipschitz
        lambda x: ca.sqrt(ca.dot(x, x)),  # a cone: gradV undefined at the tip
        lambda x: ca.fmax(x[0], x[1]) + 0.1 * ca.dot(x, x),  # a ridge along x_0 = x_1
    ],
    ids=["fabs", "cone", "fmax"],
)
def test_across_a_kink_the_parts_bounds_hold_and_nothing_outside_is_counted_inside(make):
    # boxes across the kink: the centred form needs an enclosure of every (Clarke) gradient on the
    # box; one taken at a side of the kink only would put parts on the other side wrongly inside
    x = ca.SX.sym("x", 2)
    expr = make(x)
    bounders, V = bounders_of(expr, x)
    rng = np.random.default_rng(3)
    lo = np.array([[-0.02, -0.01], [-0.3, -0.2], [-1e-4, -3e-4], [0.05, 0.04]])
    hi = np.array([[0.01, 0.03], [0.2, 0.1], [2e-4, 1e-4], [0.06, 0.07]])
    parts = centred_parts(bounders, lo, hi, 6)
    Y = parts.lo[:, None] + rng.uniform(size=(1, 40, 2)) * (parts.hi - parts.lo)[:, None]
    vals = values(V, Y.reshape(-1, 2)).reshape(len(parts.lo), -1)
    assert np.all(vals.min(axis=1) >= parts.v_lo) and np.all(vals.max(axis=1) <= parts.v_hi)
    for b in range(len(lo)):
        pts = rng.uniform(lo[b], hi[b], (20_000, 2))
        c = float(np.median(values(V, pts)))  # a level through the box's middle
        grid = centred_grid(bounders, lo[b : b + 1], hi[b : b + 1], c, budget=10_000)
        true_inside = np.mean(values(V, pts) <= c) * np.prod(hi[b] - lo[b])
        assert grid.inside <= true_inside + 4 * np.sqrt(true_inside * np.prod(hi[b] - lo[b]) / 20_000)
