"""Radial contradictions (lyapcert.analysis.radial): found where planted, none on paths that
cannot hold one, and the radial-increase check."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lyapcert.analysis.radial import is_radially_increasing, radial_contradictions, resolves
from lyapcert.energies import make


def loop_then_in(r0: float = 0.5, T: int = 400) -> np.ndarray:
    """Leave the ray at angle 0 at radius r0, turn once counterclockwise while the radius grows
    to 2 r0 (crossing the same ray again, twice as far out), go on a quarter turn, then go
    straight in to the target: a radial contradiction with ratio 2 on the ray at angle 0."""
    phi = np.linspace(0, 2.5 * np.pi, T)
    r = r0 * (1 + phi / (2 * np.pi))
    loop = np.stack([r * np.cos(phi), r * np.sin(phi)], 1)
    tail = np.linspace(1, 0, T // 4)[1:, None] * loop[-1]
    return np.concatenate([loop, tail])


def straight_in(T: int = 100) -> np.ndarray:
    s = np.linspace(0, 1, T)
    return np.stack([1 - s, 0.5 * (1 - s)], 1)


def test_contradiction_found_on_a_path_that_returns_farther_out():
    x = loop_then_in()
    res = radial_contradictions(x)
    assert res.found and res.worst_ratio == pytest.approx(2.0, rel=1e-3)
    w = res.witnesses[0]
    assert w.t1 < w.t2 and np.linalg.norm(w.point2) > np.linalg.norm(w.point1)
    # both points on one ray: same direction
    d1, d2 = w.point1 / np.linalg.norm(w.point1), w.point2 / np.linalg.norm(w.point2)
    assert d1 @ d2 > 1 - 1e-6


def test_no_contradiction_on_straight_lines_and_inward_spirals():
    assert not radial_contradictions(straight_in()).found
    s = np.linspace(0, 1, 500)
    spiral = np.stack([(1 - s) * np.cos(6 * np.pi * s), (1 - s) * np.sin(6 * np.pi * s)], 1)
    assert not radial_contradictions(spiral).found  # winds 3 times, always inward


def test_n_dimensional_search_agrees_on_a_lifted_path():
    x2 = loop_then_in()
    x3 = np.concatenate([x2, 0.0 * x2[:, :1]], 1)
    assert radial_contradictions(x3, angle_tol=np.deg2rad(1.0)).found
    assert not radial_contradictions(np.concatenate([straight_in(), np.zeros((100, 1))], 1)).found


def test_radially_increasing_energy_never_resolves_a_witness():
    x = loop_then_in()
    res = radial_contradictions(x)
    for name in ("qf", "neum", "icnn", "wsaqf"):
        V = make(name, 2)
        assert is_radially_increasing(V, 2.0)[0], name
        assert not resolves(V, res.witnesses).any(), name


def test_radial_increase_check_detects_a_bent_energy():
    """A REF with a fast-turning rotation is not increasing along straight rays of x."""
    torch.manual_seed(0)
    ref = make("ref", 2)
    with torch.no_grad():
        ref.rotation_nets[0].layers[-1].weight.mul_(40.0)
        ref.direction_nets.weights[-1][0].mul_(20.0)  # omega varies strongly with direction
    increasing, share = is_radially_increasing(ref, 2.0)
    assert not increasing and share > 0.05
