"""The true region by simulation (lyapcert/given/truth.py): the integrators against scipy and the
matrix exponential, the areas against the registry and each other as the resolution grows, and
the independent check of a certified set on planted wrong sets."""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from lyapcert.errors import InvalidInputError
from lyapcert.given import systems, truth
from lyapcert.verify import largest_sublevel


def test_dormand_prince_matches_dop853():
    s = systems.get("two_machine")
    X = np.random.default_rng(0).uniform(s.lo, s.hi, (40, 2))
    sim = truth.simulate(s, X, t_max=3.0)
    und = sim.status == truth.UNDECIDED
    assert und.sum() > 20 and np.all(sim.time[und] == 3.0)
    for x0, xf in zip(X[und], sim.final[und], strict=True):
        ref = solve_ivp(lambda t, y: s.field_numpy(y[None])[0], (0, 3), x0, method="DOP853", rtol=1e-12, atol=1e-13)
        assert np.allclose(xf, ref.y[:, -1], rtol=0, atol=1e-7)


def test_stiff_system_is_integrated_implicitly_and_exactly():
    s = systems.get("hi_ord_4")
    X = np.random.default_rng(1).uniform(-2, 2, (5, 4))
    want = X @ expm(systems.HI_ORD_4_A * 0.5).T
    for method in ("radau", "explicit"):
        sim = truth.simulate(s, X, t_max=0.5, method=method)
        assert np.all(sim.status == truth.UNDECIDED)
        assert np.allclose(sim.final, want, rtol=1e-6, atol=1e-8)
    assert np.all(truth.simulate(s, X[:1], t_max=200.0).status == truth.CONVERGED)
    with pytest.raises(InvalidInputError, match="unknown method 'rk4'"):
        truth.simulate(s, X, method="rk4")


def test_simulate_refuses_the_wrong_shape():
    with pytest.raises(InvalidInputError, match=r"shape \(N, 2\) for van_der_pol_mu_1; got \(3, 3\)"):
        truth.simulate("van_der_pol_mu_1", np.zeros((3, 3)))


@pytest.mark.parametrize("mu, name", [(1.0, "van_der_pol_mu_1"), (3.0, "van_der_pol_mu_3")])
def test_cycle_area_is_the_registered_true_area(mu, name):
    s = systems.get(name)
    a = truth.cycle_area(mu, s.lo, s.hi, n_points=20_000)
    assert a == pytest.approx(truth.cycle_area(mu, n_points=20_000), abs=1e-12)  # the cycle is inside
    assert abs(a - s.known.true_area) <= s.known.true_area_error


def test_clipping_a_polygon_to_a_box():
    square = np.array([[-1.0, -1], [1, -1], [1, 1], [-1, 1]])
    assert truth.polygon_area(square) == 4.0
    assert truth.polygon_area(truth._clip(square, np.array([0.0, -5]), np.array([5.0, 0.5]))) == pytest.approx(1.5)


@pytest.mark.parametrize("name", ["van_der_pol_mu_1", "two_machine"])
def test_grid_area_converges_as_the_resolution_grows(name):
    """The estimates settle inside every bracket, the brackets shrink, and the finer estimate is
    within the registered error budget of the registered area (a grid that dropped the
    undecided points or mis-sized a cell would move the estimate by a cell row or more)."""
    s = systems.get(name)
    coarse, fine = truth.area_convergence(s, sizes=(41, 81))
    assert fine.bracket[1] - fine.bracket[0] < coarse.bracket[1] - coarse.bracket[0]
    for r in (coarse, fine):
        assert r.bracket[0] <= s.known.true_area <= r.bracket[1]
        assert r.bracket[0] <= fine.estimate <= r.bracket[1]
    assert abs(fine.estimate - s.known.true_area) < 0.05
    assert fine.cell * fine.m**2 == pytest.approx(s.box_volume)


def test_undecided_points_widen_the_bracket_and_count_half():
    r = truth.true_region("van_der_pol_mu_1", 21, t_max=0.05)
    assert r.undecided > 0
    conv = int((r.status == truth.CONVERGED).sum())
    assert r.estimate == pytest.approx((conv + 0.5 * r.undecided) * r.cell)
    assert r.bracket[1] >= (conv + r.undecided) * r.cell


@pytest.fixture(scope="module")
def vdp_region():
    return truth.true_region("van_der_pol_mu_1", 61)


def disc(c_radius2: float):
    x = ca.SX.sym("x", 2)
    return ca.Function("V", [x], [ca.dot(x, x)]), c_radius2


def test_the_check_passes_a_true_region_of_attraction(vdp_region):
    s = systems.get("van_der_pol_mu_1")
    out = truth.check_certified_set(s, s.quadratic_energy(), 1.0, vdp_region, n=300)
    assert out.ok and out.sampled == out.converged == 300 and out.escaped_checked > 1000
    assert out.text().startswith("ok: 300/300")


@pytest.mark.parametrize("c", [9.0, 2.5])
def test_the_check_flags_a_planted_wrong_set(vdp_region, c):
    """``|x|^2 <= c`` sticks out of the limit cycle (its inner radius is about 1.56): far (9) and
    barely (2.5). Both counts must see it."""
    V, c = disc(c)
    out = truth.check_certified_set("van_der_pol_mu_1", V, c, vdp_region, n=300)
    assert not out.ok and out.converged < out.sampled and out.escaped_in_set > 0
    assert "did not converge" in out.text() and "proved outside the region" in out.text()


def test_the_check_counts_an_unfinished_trajectory_as_a_failure(vdp_region):
    """A check that took 'not escaped' for 'converged' would pass anything near the target."""
    s = systems.get("van_der_pol_mu_1")
    out = truth.check_certified_set(s, s.quadratic_energy(), 1.0, None, n=50, t_max=0.01)
    assert not out.ok and out.converged < 50


def test_the_check_of_an_empty_set_is_no_pass():
    V, _ = disc(0.0)
    out = truth.check_certified_set("van_der_pol_mu_1", V, -1.0, None, n=20)
    assert not out.ok and "was not checked" in out.problems[0]


def test_the_check_takes_a_sublevel_report_and_its_leaves(vdp_region):
    s = systems.get("van_der_pol_mu_1")
    V = s.quadratic_energy()
    rep = largest_sublevel(V, s.field_casadi, s.domain, time_limit=30, volume_boxes=2000)
    assert rep.certified and rep.leaves is not None
    out = truth.check_certified_set(s, V, rep, vdp_region, n=200)
    assert out.ok and out.c == rep.c
    # a report lying about its level (3 c: the ellipse then leaves the cycle) is caught, leaves and all
    lie = dataclasses.replace(rep, c=rep.c * 3)
    assert not truth.check_certified_set(s, V, lie, vdp_region, n=200).ok
    with pytest.raises(InvalidInputError, match="takes a certified report"):
        truth.check_certified_set(s, V, dataclasses.replace(rep, certified=False, verdict="undecided: x"))


def test_energy_numpy_takes_every_kind():
    import torch

    X = np.random.default_rng(4).normal(size=(7, 2))
    want = (X**2).sum(-1)
    V, _ = disc(1.0)
    lin = torch.nn.Linear(2, 1, bias=False)

    class Sq(torch.nn.Module):
        def forward(self, x):
            return (x**2).sum(-1)

    for e in (V, lambda Y: (Y**2).sum(-1), Sq()):
        assert np.allclose(truth.energy_numpy(e, 2)(X), want, rtol=1e-15)
    assert truth.energy_numpy(lin, 2)(X).dtype == np.float64


def test_grid_inside_maps_points_to_their_cells(vdp_region):
    assert vdp_region.inside(np.array([[0.0, 0.0], [2.4, 3.4], [9.0, 0.0]])).tolist() == [True, False, False]
