"""The bound of ``V`` on the ball of a sublevel-set certificate (lyapcert.verify.sublevel.area).

REF's and NEUM's enclosures are undefined on every box that holds the target, so the cube's
bound is ``inf`` for them; the families declare ``properties.ball_max_on_sphere`` and the bound
is taken on boxes covering the sphere instead. Tested: the declaration itself on random weights
(a point of the sphere at least as high as any point inside, hypothesis); the cover (exact
rounding of the inner cube, every sphere point in a kept box); the bound above ``V`` sampled in
the ball, near the target and on the sphere, and finite (hypothesis); energies that do not
declare keep the cube's bound; and the planted lie: ``ref_paper`` with ``lambda < 0`` inside the
ball, declared anyway, gets a bound below ``V`` sampled inside, which is why it does not declare.
End to end, ``largest_sublevel`` proves a level for NEUM (and REF, slow) on ``f = -x``.
"""

from __future__ import annotations

import dataclasses
from fractions import Fraction

import casadi as ca
import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from lyapcert.energies import EnergyProperties, family, make, names
from lyapcert.energies.ref import PaperReshapedEnergy
from lyapcert.verify import VERDICT_SUBLEVEL, largest_sublevel
from lyapcert.verify.core.bounds import Bounders
from lyapcert.verify.core.problem import Problem
from lyapcert.verify.sublevel import area
from tests.helpers import random_energy

pytestmark = pytest.mark.usefixtures("one_torch_thread")

DECLARING = ("neum", "ref")
RADII = st.floats(-3.0, 0.3).map(lambda e: float(10.0**e))  # 1e-3 .. 2


def bounders(energy, affine=False):
    """The value bounder of a certify run, without affine forms by default (a call of the 2-D
    REF's costs 0.04 s instead of 0.17 s; the bound is sound either way)."""
    b, _ = Bounders.build(
        Problem(energy), None, direct=False, affine=affine, mean_value=False, smooth=False, value=True
    )
    return b


def ball_points(dim, r, seed, count=2000):
    """Points of the closed ball: uniform, near the target (down to 1e-12 r), on the sphere
    (shrunk by 1e-12 so that rounding keeps them inside) and on the inner cube's corners
    ``r (+-1, ..., +-1) / sqrt(n)`` where the slabs meet."""
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(count, dim))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    uniform = d * (r * rng.uniform(size=(count, 1)) ** (1.0 / dim))
    near = d[:24] * (r * 10.0 ** -np.arange(1, 13).repeat(2))[:, None]
    sphere = d * r * (1 - 1e-12)
    corners = rng.choice([-1.0, 1.0], size=(64, dim)) * r * (1 - 1e-12) / np.sqrt(dim)
    return torch.as_tensor(np.concatenate([uniform, near, sphere, corners]), dtype=torch.float64)


def values(energy, x):
    with torch.no_grad():
        return energy(x)


def witness(energy, x, r):
    """The point of ``|z| = r`` with ``V(z) >= V(x)`` that the family's declaration promises."""
    norm = x.norm(dim=1, keepdim=True)
    if energy.family == "neum":  # radially increasing: the straight ray
        return r * x / norm
    y = energy.rotation(x)  # REF: the ray of y = f_R(x), |y| = |x|, mapped back
    return energy.inverse_rotation(r * y / norm)


def test_the_declaring_families_are_those_with_a_witness():
    """A family that declares ``ball_max_on_sphere`` must bring its argument (``witness``)."""
    assert tuple(sorted(n for n in names() if family(n).properties.ball_max_on_sphere)) == DECLARING
    assert not family("ref_paper").properties.ball_max_on_sphere


def test_the_declaration_needs_positive_definiteness():
    with pytest.raises(TypeError, match="ball_max_on_sphere needs positive_definite"):
        EnergyProperties(False, True, False, False, ball_max_on_sphere=True)


@settings(deadline=None)
@given(
    name=st.sampled_from(DECLARING),
    dim=st.integers(2, 4),
    seed=st.integers(0, 2**16),
    scale=st.sampled_from([0.3, 1.0, 3.0]),
    r=RADII,
)
def test_declaration_holds_on_random_weights(name, dim, seed, scale, r):
    """``V(x) <= V(z)`` for the promised ``z`` on the sphere, at every sampled ``x`` of the ball."""
    E = random_energy(name, dim, seed, scale)
    x = ball_points(dim, r, seed, count=500)
    z = witness(E, x, r)
    assert torch.allclose(z.norm(dim=1), torch.full((len(z),), r, dtype=torch.float64), rtol=1e-12)
    v, vz = values(E, x), values(E, z)
    assert bool((v <= vz * (1 + 1e-9) + 1e-300).all()), float((v - vz).max())


@settings(deadline=None)
@given(n=st.integers(2, 60), r=st.floats(1e-300, 1e300))
def test_inner_cube_is_rounded_down_and_no_slab_holds_the_target(n, r):
    lo, hi = area.sphere_cover(r, n)
    h = Fraction(float(lo[0, 0]))
    assert 0 < h and n * h * h <= Fraction(r) ** 2  # h <= r / sqrt(n), exactly
    assert lo.shape == hi.shape == (2 * n, n) and (lo < hi).all()
    assert ((lo > 0) | (hi < 0)).any(axis=1).all()
    assert (lo >= -r).all() and (hi <= r).all()


@settings(deadline=None)
@given(n=st.integers(2, 4), r=RADII, levels=st.integers(1, 5), seed=st.integers(0, 2**16))
def test_every_sphere_point_stays_in_a_kept_box(n, r, levels, seed):
    """The slabs, bisected and pruned of the boxes that miss the sphere, still cover it (points
    on the sphere, at its diagonals and axes, and a hair inside)."""
    lo, hi = area._split_on_sphere(*area.sphere_cover(r, n), r, levels)
    rng = np.random.default_rng(seed)
    d = np.concatenate([rng.normal(size=(400, n)), rng.choice([-1.0, 1.0], size=(40, n)), np.eye(n), -np.eye(n)])
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    for s in (1 - 1e-15, 1.0):
        P = d * r * s
        inside = ((P[:, None, :] >= lo[None]) & (P[:, None, :] <= hi[None])).all(axis=2)
        assert inside.any(axis=1).all(), P[~inside.any(axis=1)][:3]


@settings(max_examples=15, deadline=None)  # ~0.5 s each
@given(
    name=st.sampled_from(DECLARING),
    dim=st.integers(2, 3),
    seed=st.integers(0, 2**16),
    scale=st.sampled_from([0.5, 1.0, 2.0]),
    r=RADII,
)
def test_ball_bound_is_finite_and_above_v_in_the_ball(name, dim, seed, scale, r):
    E = random_energy(name, dim, seed, scale)
    b = bounders(E)
    assert area.cube_upper_bound(b, r, dim) == np.inf  # what the cube gives: undefined at the target
    ub = area.ball_upper_bound(b, r, dim, E, budget=2000)
    assert np.isfinite(ub)
    v = values(E, ball_points(dim, r, seed))
    assert bool((v <= ub * (1 + 1e-9)).all()), (float(v.max()), ub)


def paper_ref_negative_lambda():
    """``ref_paper`` with ``lambda = tanh(s - 2)`` in every direction (``f_R`` the identity):
    ``V = tanh(s - 2)^2 s^2`` rises to 0.64 at ``s = 1.2`` and falls to 0 at the sphere ``s = 2``."""
    E = make("ref_paper", 2, terms=1)
    with torch.no_grad():
        for p in E.parameters():
            p.zero_()
        E.direction_nets.biases[2][2] = -2.0  # beta = -2; omega = alpha = exp(0) = 1
    return E


def test_ref_paper_can_decrease_along_a_ray_inside_the_ball():
    """Why ``ref_paper`` must not declare: its maximum on the ball ``|x| <= 2`` lies inside."""
    E = paper_ref_negative_lambda()
    d = torch.tensor([[0.6, 0.8]], dtype=torch.float64)
    assert float(values(E, 1.2 * d)) > 0.6 and float(values(E, 2.0 * d)) == 0.0


def test_planted_lie_a_declaration_for_ref_paper_bounds_v_below_its_values(monkeypatch):
    """Declared for the ``ref_paper`` above, the sphere's bound falls below ``V`` inside the
    ball: the bound rests on the declaration. Undeclared, the bound holds (the cube's)."""
    E, r = paper_ref_negative_lambda(), 2.0
    b = bounders(E, affine=True)
    inside = float(values(E, ball_points(2, r, 0)).max())
    honest = area.ball_upper_bound(b, r, 2, E)
    assert honest == area.cube_upper_bound(b, r, 2) and honest >= inside
    monkeypatch.setattr(area, "declares_ball_max_on_sphere", lambda energy: True)
    lie = area.ball_upper_bound(b, r, 2, E)
    assert lie < 0.5 * inside, (lie, inside)


def test_a_declaration_on_a_family_outside_the_trusted_ones_is_not_taken(monkeypatch):
    """Even declared on its class, ``ref_paper`` is not an exact family whose argument holds by
    construction (:func:`~lyapcert.verify.globally.families.exact_family`): the cube's bound."""
    props = dataclasses.replace(PaperReshapedEnergy.properties, positive_definite=True, ball_max_on_sphere=True)
    monkeypatch.setattr(PaperReshapedEnergy, "properties", props)
    E = paper_ref_negative_lambda()
    assert not area.declares_ball_max_on_sphere(E)
    b = bounders(E)
    assert area.ball_upper_bound(b, 2.0, 2, E) == area.cube_upper_bound(b, 2.0, 2)


def test_energies_that_do_not_declare_keep_the_cube_bound():
    x = ca.SX.sym("x", 2)
    quad = ca.Function("V", [x], [x[0] ** 2 + 3 * x[1] ** 2])
    neum = random_energy("neum", 2, 1)
    patched = random_energy("neum", 2, 1)
    patched._casadi = lambda x: neum._casadi(x)  # a method replaced on the instance: not an exact family
    for energy in (random_energy("qf", 2, 0), random_energy("ref_paper", 2, 0), quad, patched):
        assert not area.declares_ball_max_on_sphere(energy)
        b = bounders(energy)
        assert area.ball_upper_bound(b, 0.3, 2, energy) == area.cube_upper_bound(b, 0.3, 2)
    b = bounders(random_energy("qf", 2, 0))
    assert np.isfinite(area.ball_upper_bound(b, 0.3, 2, None))


def minus_x(n):
    x = ca.SX.sym("x", n)
    return ca.Function("f", [x], [-x])


def test_largest_sublevel_proves_a_level_for_neum():
    """NEUM on ``f = -x`` (``Vdot = -gradV . x < 0``: radially increasing): before the sphere's
    bound the ball's was ``inf`` and no level could be proved."""
    E = random_energy("neum", 2, 3)
    rep = largest_sublevel(E, minus_x(2), ([-1.0, -1.0], [1.0, 1.0]), time_limit=20)
    assert rep.verdict == VERDICT_SUBLEVEL, rep.verdict
    assert np.isfinite(rep.ball_max) and rep.ball_max < rep.c
    assert float(values(E, ball_points(2, rep.r_min, 0)).max()) <= rep.ball_max


@pytest.mark.slow
def test_largest_sublevel_proves_a_level_for_ref():
    """REF with ``f_R`` the identity (so radially increasing in ``x``, and ``Vdot < 0`` on ``f =
    -x``), whose enclosure is still undefined at the target."""
    E = random_energy("ref", 2, 3)
    with torch.no_grad():
        for p in E.rotation_nets.parameters():
            p.zero_()
    rep = largest_sublevel(E, minus_x(2), ([-1.0, -1.0], [1.0, 1.0]), time_limit=60)
    assert rep.verdict == VERDICT_SUBLEVEL, rep.verdict
    assert np.isfinite(rep.ball_max) and rep.ball_max < rep.c
    assert float(values(E, ball_points(2, rep.r_min, 0)).max()) <= rep.ball_max
