"""lyapcert.verify.core.boxes: the leaves stored as bisection paths come back bit for bit, and
a box that is not a bisection of the domain is never given a path (it would come back as
another box); the memory a search holds per box."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from lyapcert.verify.core.boxes import Boxes, boxes_from_paths, held_bytes, path_codes


def random_tree(seed: int, n: int, rounds: int):
    rng = np.random.default_rng(seed)
    lo = rng.uniform(-1e3, 1e3, n) * 10.0 ** rng.integers(-8, 3, n)
    hi = lo + rng.uniform(1e-6, 1e3, n) * 10.0 ** rng.integers(-6, 4, n)
    boxes = Boxes.domain(lo, hi, 2)
    for _ in range(rounds):
        keep = rng.random(len(boxes)) < 0.7  # an uneven tree: some leaves stop early
        cut = boxes.take(keep)
        boxes = Boxes.concat([boxes.take(~keep), cut.bisect(rng.integers(0, n, len(cut)))]) if keep.any() else boxes
    return lo, hi, boxes


@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 8), rounds=st.integers(0, 12))
def test_bisection_paths_give_back_the_leaves_bit_for_bit(seed, n, rounds):
    lo, hi, boxes = random_tree(seed, n, rounds)
    codes = path_codes(boxes.lo, boxes.hi, lo, hi)
    assert codes is not None and codes.shape == boxes.lo.shape
    assert codes.dtype.itemsize <= 2  # at most 12 cuts along one axis here
    back_lo, back_hi = boxes_from_paths(codes, lo, hi)
    assert np.array_equal(back_lo, boxes.lo) and np.array_equal(back_hi, boxes.hi)


def test_a_box_one_ulp_off_a_bisection_gets_no_path():
    """Planted: a leaf whose corner is one ulp off the midpoint (a bisection that rounded the other
    way, a merged or foreign box). Its path would decode to the bisection's box, one ulp larger
    or smaller than the box proved; path_codes must refuse the whole set instead."""
    lo, hi, boxes = random_tree(3, 3, 8)
    for corner, toward in (("lo", -np.inf), ("hi", np.inf)):
        bad_lo, bad_hi = boxes.lo.copy(), boxes.hi.copy()
        arr = bad_lo if corner == "lo" else bad_hi
        inner = np.flatnonzero((boxes.lo[:, 1] > lo[1]) & (boxes.hi[:, 1] < hi[1]))
        arr[inner[0], 1] = np.nextafter(arr[inner[0], 1], toward)
        assert path_codes(bad_lo, bad_hi, lo, hi) is None
    # a box that is a union of two halves along one axis, and one spanning two slices unevenly
    assert path_codes(np.array([[0.0]]), np.array([[0.75]]), np.array([0.0]), np.array([1.0])) is None
    assert path_codes(np.array([[0.25]]), np.array([[0.75]]), np.array([0.0]), np.array([1.0])) is None
    assert path_codes(np.array([[0.5]]), np.array([[0.75]]), np.array([0.0]), np.array([1.0])).tolist() == [[6]]


def test_held_bytes_counts_both_copies_of_every_row():
    assert held_bytes(1, 8, 2) == 2 * (16 * 8 + 2 + 4 + 24) + 33
    assert held_bytes(10, 8, 2) == 10 * held_bytes(1, 8, 2)
    b = Boxes.domain(np.zeros(8), np.ones(8), 2)
    assert sum(
        getattr(b, f).nbytes for f in ("lo", "hi", "depth", "proved", "routes", "v_lo", "grad_sq_lo", "vdot_hi")
    ) == Boxes.row_bytes(8, 2)
