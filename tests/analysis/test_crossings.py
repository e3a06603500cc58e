"""Self-crossings: found where planted, never on paths that cannot cross."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lyapcert.analysis.crossings import demo_crossings, self_crossings
from lyapcert.data import from_arrays
from lyapcert.errors import DimensionError


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(3, 60))
def test_a_path_monotone_in_x_never_crosses_itself(seed, n):
    rng = np.random.default_rng(seed)
    x = np.cumsum(rng.uniform(0.01, 1.0, n))
    y = rng.normal(size=n) * rng.uniform(0.1, 10)
    assert self_crossings(np.column_stack([x, y])) == []


@settings(max_examples=40, deadline=None)
@given(st.floats(0.2, 5.0), st.floats(1.5, 3.0), st.floats(-3.0, 3.0), st.integers(60, 400))
def test_a_planted_loop_is_found_once_where_it_closes(size, a, cx, n):
    # a prolate cycloid x = t - a sin t, y = -a cos t (a > 1) over t in [-pi, pi]: one loop,
    # which closes on the symmetry axis x = 0 (where t = a sin t)
    t = np.linspace(-np.pi, np.pi, n)
    path = np.column_stack([cx + size * (t - a * np.sin(t)), -size * a * np.cos(t)])
    found = self_crossings(path, target=(cx, 0.0))
    assert len(found) == 1
    c = found[0]
    assert c.i < c.j and abs(c.point[0] - cx) < 0.05 * size


def test_crossings_between_demonstrations_are_reported_separately():
    t = np.linspace(0, 1, 50)[:, None]
    a = (1 - t) * np.array([[4.0, 1.0]]) + t * np.array([[0.0, 0.0]])
    b = (1 - t) * np.array([[4.0, -1.0]]) + t * np.array([[0.0, 0.0]]) + np.column_stack([0 * t[:, 0], 2.5 * np.sin(np.pi * t[:, 0])])
    demos = from_arrays([a, b], dt=0.1, target=np.zeros(2))
    found = demo_crossings(demos)
    assert found.demos_with_self_crossing == []
    assert len(found.between) >= 1 and all((c.demo_a, c.demo_b) == (0, 1) for c in found.between)
    assert "no demonstration crosses itself" in found.summary()


def test_errors_name_the_shape():
    with pytest.raises(DimensionError, match=r"\(T >= 2, 2\)"):
        self_crossings(np.zeros((5, 3)))
