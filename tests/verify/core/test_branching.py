"""lyapcert.verify.core.branching: any bisection axis keeps the leaves a partition of the domain,
and the smear rule cuts the side along which the open condition's function varies."""

from __future__ import annotations

import types

import casadi as ca
import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from lyapcert.verify import IntervalFunction
from lyapcert.verify.core.boxes import Boxes
from lyapcert.verify.core.branching import bisection_axes, smear_axes, smear_scores, widest_axes


@given(
    n=st.integers(1, 4),
    seed=st.integers(0, 2**32 - 1),
    rounds=st.integers(1, 6),
    rule=st.sampled_from(["random", "smear", "widest"]),
)
def test_any_axis_choice_keeps_the_leaves_a_partition_of_the_domain(n, seed, rounds, rule):
    """Bisected by random axes (or by the rules' choices on random scores), the boxes' volumes sum
    to the domain's and every random point of the domain lies in exactly one of them."""
    rng = np.random.default_rng(seed)
    lo = rng.uniform(-10, 0, n) - 1e-3
    hi = lo + rng.uniform(1e-3, 20, n) * 10.0 ** rng.integers(-3, 4, n)
    boxes = Boxes.domain(lo, hi, 2)
    for _ in range(rounds):
        if rule == "random":
            axes = rng.integers(0, n, len(boxes))
        elif rule == "smear":  # scores with zeros, NaN, inf: the rule must still give an axis
            scores = rng.choice([0.0, 1.0, 1e-300, 1e300, np.inf, np.nan], size=(len(boxes), n))
            axes = smear_axes(scores, boxes.lo, boxes.hi)
        else:
            axes = widest_axes(boxes.lo, boxes.hi)
        assert axes.shape == (len(boxes),) and np.all((axes >= 0) & (axes < n))
        boxes = boxes.bisect(axes)
    assert np.isclose(boxes.volumes(relative_to=(lo, hi)).sum(), 1.0, rtol=1e-12)
    assert np.all(boxes.lo <= boxes.hi) and np.all(boxes.lo >= lo) and np.all(boxes.hi <= hi)
    P = rng.uniform(lo, hi, size=(200, n))
    inside = np.all((P[:, None, :] >= boxes.lo[None]) & (P[:, None, :] <= boxes.hi[None]), axis=2)
    assert np.all(inside.sum(axis=1) == 1)


def planted_bounders(n=2):
    """``V = x0^2 + 1e-6 x1^2`` and its gradient, as certify's Bounders hold them."""
    x = ca.SX.sym("x", n)
    V = x[0] * x[0] + 1e-6 * x[1] * x[1]
    energy = IntervalFunction(ca.Function("V", [x], [V, ca.gradient(V, x)]))
    return types.SimpleNamespace(energy=energy, grad_norm=None, vdot=None)


def test_smear_cuts_the_informative_axis_where_widest_cuts_the_wide_one():
    """On a box much wider in x1, V = x0^2 + 1e-6 x1^2 varies along x0: widest cuts x1, smear x0,
    and keeps cutting x0 as the box narrows (widest would cut x1 until it is narrower than x0)."""
    bounders = planted_bounders()
    boxes = Boxes.domain(np.array([1.0, -100.0]), np.array([2.0, 100.0]), 1)
    for _ in range(5):
        assert widest_axes(boxes.lo, boxes.hi)[0] == 1
        axes = bisection_axes("smear", boxes, bounders, None)
        assert np.all(axes == 0)
        boxes = boxes.bisect(axes)
    scores = smear_scores(bounders, boxes.lo, boxes.hi, np.ones(len(boxes), bool), np.zeros(len(boxes), bool), None)
    assert np.all(scores[:, 0] > scores[:, 1])


def test_smear_falls_back_to_the_widest_side_where_the_scores_say_nothing():
    """A constant function (scores all 0), or an enclosure that is not finite, cuts the widest side;
    a side of width 0 is never cut whatever its score."""
    lo, hi = np.array([[0.0, 0.0, 0.0]] * 3), np.array([[1.0, 5.0, 2.0]] * 3)
    scores = np.array([[0.0, 0.0, 0.0], [np.inf, 1.0, 0.0], [1.0, np.nan, 0.0]])
    assert np.all(smear_axes(scores, lo, hi) == 1)
    flat_hi = np.array([[1.0, 0.0, 2.0]])
    assert smear_axes(np.array([[0.0, 7.0, 1.0]]), lo[:1], flat_hi)[0] == 2
