"""One box convention for audit and certify: (lo, hi), with the unambiguous ecosystem forms."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import Bounds

from lyapcert.errors import DimensionError, InvalidInputError
from lyapcert.verify import Box
from lyapcert.verify.core.domain import resolve_domain


def corners(domain, n):
    lo, hi, _ = resolve_domain(domain, n, None, None)
    return lo.tolist(), hi.tolist()


def test_the_forms_that_cannot_be_misread_give_the_same_box():
    want = ([-1.0, 0.5], [1.0, 2.0])
    assert corners((np.array([-1, 0.5]), np.array([1, 2])), 2) == want  # two arrays: (lo, hi)
    assert corners(([-1, -2], [1, 2]), 2) == ([-1.0, -2.0], [1.0, 2.0])  # as pairs, axis 0 would be empty
    assert corners(Box(lo=[-1, 0.5], hi=[1, 2]), 2) == want
    assert corners(Box.from_axes([(-1, 1), (0.5, 2)]), 2) == want
    assert corners(Bounds([-1, 0.5], [1, 2]), 2) == want
    assert corners(Bounds(-3, 3), 3) == ([-3.0] * 3, [3.0] * 3)


def test_per_axis_pairs_that_also_read_as_lo_hi_are_refused_with_both_spellings():
    with pytest.raises(InvalidInputError, match=r"ambiguous.*Box\(lo=\[-1.0, 1.0\].*Box.from_axes"):
        corners([(-1, 1), (0.5, 2)], 2)


def test_unnamed_per_axis_pairs_in_3d_are_refused_with_the_fix():
    with pytest.raises(InvalidInputError, match=r"per-axis.*Box.from_axes\(\[\[-1.0, 1.0\]"):
        corners([(-1, 1), (0, 2), (-3, 3)], 3)
    with pytest.raises(DimensionError, match="shape"):
        corners([[0, 0, 0, 0], [1, 1, 1, 1]], 3)


@settings(max_examples=60, deadline=None)
@given(st.integers(2, 5), st.integers(0, 2**31 - 1))
def test_lo_hi_and_named_pairs_agree_on_random_boxes(n, seed):
    rng = np.random.default_rng(seed)
    lo = rng.uniform(-10, 0, n)
    hi = lo + rng.uniform(0.1, 10, n)
    assert corners(Box.from_axes(np.column_stack([lo, hi])), n) == (lo.tolist(), hi.tolist())
    assert corners(Bounds(lo, hi), n) == (lo.tolist(), hi.tolist())
    try:
        got = corners((lo, hi), n)
    except InvalidInputError as e:  # only the 2-D reading that is also a valid per-axis box
        assert n == 2 and "ambiguous" in str(e)
    else:
        assert got == (lo.tolist(), hi.tolist())
