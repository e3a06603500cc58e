"""Curated trajectory sets: deterministic, valid, and the diagnostic agrees with each label."""

from __future__ import annotations

import numpy as np
import pytest

from lyapcert.analysis import demo_contradictions
from lyapcert.analysis.crossings import demo_crossings
from lyapcert.analysis.curated import SELF_CROSSING, SETS, curated, hardest6, label
from lyapcert.errors import UnknownNameError


@pytest.mark.parametrize("name", sorted(SETS))
def test_set_is_deterministic_and_ends_at_the_target(name):
    a, b = curated(name), curated(name)
    assert a.n_demos >= 3 and a.dim in (2, 3)
    for p, q in zip(a.positions, b.positions):
        assert np.array_equal(p, q)
        assert np.linalg.norm(p[-1]) < 1e-9


@pytest.mark.parametrize("name", [n for n in SETS if label(n) is not None])
def test_radial_contradiction_diagnostic_matches_the_label(name):
    found = demo_contradictions(curated(name))
    if label(name):
        assert found.n_affected == found.results.__len__() and found.worst_ratio > 1.3
    else:
        assert found.n_affected == 0


def test_hardest_six_and_errors():
    shapes = hardest6(downsample=20)
    assert [d.name for d in shapes] == ["BendedLine", "DoubleBendedLine", "JShape_2", "Leaf_1", "Leaf_2", "Snake"]
    with pytest.raises(UnknownNameError, match="loop_out"):
        curated("loops")


@pytest.mark.parametrize("name", [n for n in SETS if curated(n).dim == 2])
def test_self_crossing_diagnostic_matches_the_label(name):
    found = demo_crossings(curated(name))
    if name in SELF_CROSSING:
        assert found.demos_with_self_crossing == list(range(curated(name).n_demos))
    else:
        assert found.demos_with_self_crossing == []
