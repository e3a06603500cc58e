"""E1/E2 alignment of an energy with demonstrations (lyapcert.analysis.alignment)."""

from __future__ import annotations

import numpy as np
import pytest

from lyapcert.analysis.alignment import energy_alignment
from lyapcert.energies import make
from lyapcert.errors import UnknownNameError


def straight_in(T: int = 100) -> np.ndarray:
    s = np.linspace(0, 1, T)
    return np.stack([1 - s, 0.5 * (1 - s)], 1)


def test_alignment_of_the_fixed_quadratic_on_a_straight_inward_path():
    x = straight_in()
    v = np.gradient(x, axis=0)
    al = energy_alignment(None, x[:-1], v[:-1])
    assert al.e1 == pytest.approx(0.0, abs=1e-12) and al.e2 == pytest.approx(1 + np.tanh(-10), abs=1e-12)
    assert al.violating_share == 0.0
    al_up = energy_alignment(None, x[:-1], -v[:-1])
    assert al_up.e1 == pytest.approx(2.0) and al_up.violating_share == 1.0


def test_alignment_excludes_zero_velocities_and_offers_the_printed_form():
    x = np.array([[1.0, 0.0], [0.0, 2.0], [1.0, 1.0]])
    v = np.array([[-1.0, 0.0], [0.0, 0.0], [0.0, -3.0]])
    al = energy_alignment(make("qf", 2), x, v)
    assert al.n_excluded == 1 and al.used.tolist() == [True, False, True]
    paper = energy_alignment(None, x, v, form="paper")
    # gradV . v / (|x| |gradV|) = -|v| cos-like: scale-dependent, here -3/sqrt(2) * ... for sample 3
    assert paper.cosine[1] == pytest.approx((2 * 1 * 0 + 2 * 1 * -3) / (np.sqrt(2) * np.sqrt(8)))
    with pytest.raises(UnknownNameError):
        energy_alignment(None, x, v, form="other")
