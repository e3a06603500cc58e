"""fit_certificate: the given field three ways, the refusals, the report bound to the energy and
the field, the saved result and its stale report (lyapcert.given.fit, .problem, .result)."""

from __future__ import annotations

import hashlib

import casadi as ca
import numpy as np
import pytest
import torch
from scipy.integrate import solve_ivp

import lyapcert
from lyapcert.errors import DimensionError, InvalidInputError, StaleReportError, UnknownNameError
from lyapcert.fingerprint import model_sha256
from lyapcert.given.fit import fit_certificate
from lyapcert.given.problem import ZERO_TOL, given_problem
from lyapcert.given.result import GivenFit
from lyapcert.given.training import PlainNetwork
from lyapcert.verify import SublevelReport, SublevelSet, certify_sublevel

VDP_BOX = ([-2.5, -3.5], [2.5, 3.5])
#: A budget of a few seconds: the verdict may well be "not certified", what is tested is its form.
TINY = {
    "samples": 800,
    "boundary_samples": 400,
    "horizon": 15.0,
    "steps": 60,
    "shape_steps": 20,
    "batch": 256,
    "refine": 0,
    "refine_steps": 20,
    "proof": {"time_limit": 4.0, "max_boxes": 20000, "volume_boxes": 2000},
}


def vdp_casadi() -> ca.Function:
    x = ca.SX.sym("x", 2)
    return ca.Function("vdp", [x], [ca.vertcat(-x[1], x[0] - (1 - x[0] ** 2) * x[1])])


def vdp_torch(x: torch.Tensor) -> torch.Tensor:
    x1, x2 = x[:, 0:1], x[:, 1:2]  # torch.cat, not torch.stack: what from_torch covers
    return torch.cat([-x2, x1 - (1 - x1**2) * x2], 1)


def field_of(expr) -> ca.Function:
    x = ca.SX.sym("x", 2)
    return ca.Function("f", [x], [expr(x)])


@pytest.fixture(scope="module")
def tiny_fit() -> GivenFit:
    return fit_certificate("van_der_pol_mu_1", **TINY)


def test_three_ways_give_the_same_problem():
    """A CasADi function, a torch callable and the registry's name: the same box, the same field
    (the proof's CasADi function and the simulation's evaluator) and the same linearisation."""
    probs = [given_problem(vdp_casadi(), VDP_BOX), given_problem(vdp_torch, VDP_BOX), given_problem("van_der_pol_mu_1")]
    X = np.random.default_rng(3).uniform(VDP_BOX[0], VDP_BOX[1], (200, 2))
    ref = probs[0].field_np(X)
    for p in probs:
        assert p.dim == 2 and p.lo.tolist() == VDP_BOX[0] and p.hi.tolist() == VDP_BOX[1]
        np.testing.assert_allclose(p.field_np(X), ref, rtol=0, atol=1e-12)
        np.testing.assert_allclose(np.asarray(p.field_casadi.map(len(X))(X.T)).T, ref, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(p.jacobian, [[0.0, -1.0], [1.0, -1.0]])
    assert [p.source for p in probs] == ["casadi", "torch", "name"]


@pytest.mark.parametrize(
    ("field", "domain", "error", "words"),
    [
        (vdp_casadi(), ([-1.0] * 3, [1.0] * 3), DimensionError, "dimension"),
        (vdp_casadi(), ([-1.0, -1.0], [1.0]), DimensionError, "lo of 2"),
        (vdp_casadi(), ([0.5, -1.0], [1.0, 1.0]), InvalidInputError, "equilibrium 0 strictly inside"),
        (vdp_casadi(), ([0.0, -1.0], [1.0, 1.0]), InvalidInputError, "equilibrium 0 strictly inside"),
        (field_of(lambda x: ca.vertcat(-x[1], x[0] - 1)), VDP_BOX, InvalidInputError, "not at rest"),
        # f(0) off by 1e-9 only: a tolerance dropped (or a relative one) would accept it
        (field_of(lambda x: ca.vertcat(-x[1] + 1e-9, -x[0])), VDP_BOX, InvalidInputError, "not at rest"),
        (field_of(lambda x: ca.vertcat(-x[0], -ca.sqrt(x[1] + 1) + 1)), VDP_BOX, InvalidInputError, "not finite"),
        # finite everywhere but at the lower corner of the box (log 0): the corners are checked
        (field_of(lambda x: ca.vertcat(-x[0] * ca.log(x[0] + x[1] + 6), -x[1])), VDP_BOX, InvalidInputError,
         "not finite"),
        ("no_such_system", None, UnknownNameError, "no_such_system"),
        (lambda x: x, None, InvalidInputError, "needs its box"),
        (lambda x: x[:, :1], VDP_BOX, DimensionError, "(batch, 2)"),
        (3.0, VDP_BOX, InvalidInputError, "casadi.Function"),
    ],
)  # fmt: skip
def test_bad_input_refused_in_one_line(field, domain, error, words):
    with pytest.raises(error) as exc:
        fit_certificate(field, domain, **TINY)
    msg = str(exc.value)
    assert words in msg and "\n" not in msg


def test_zero_tolerance_is_absolute_and_tiny():
    """The planted 1e-9 above is refused because the tolerance is 1e-12, not relative to |f|."""
    assert ZERO_TOL <= 1e-12
    tiny = field_of(lambda x: ca.vertcat(-x[1] + 1e-13, -x[0] - x[1]))
    assert given_problem(tiny, VDP_BOX).dim == 2


def test_inconsistent_shaping_refused():
    with pytest.raises(InvalidInputError, match="j_inner < j_clip"):
        fit_certificate("van_der_pol_mu_1", j_inner=30.0, j_clip=25.0)
    with pytest.raises(UnknownNameError, match="valid options"):
        fit_certificate("van_der_pol_mu_1", stepz=3)


def test_tiny_fit_report_is_bound_to_energy_and_field(tiny_fit):
    r = tiny_fit
    assert isinstance(r.report, SublevelReport) and isinstance(r.energy, PlainNetwork)
    assert next(r.energy.parameters()).dtype == torch.float64
    he = model_sha256(r.energy)
    hf = hashlib.sha256(r.field.serialize().encode("utf-8")).hexdigest()
    assert r.report.model_sha256 == hashlib.sha256(f"energy:{he};field:{hf}".encode()).hexdigest()
    if r.certified:
        v = r.area
        assert v is not None and v["lower"] <= v["estimate"] <= v["upper"] <= v["box"]
    else:
        assert r.report.verdict.startswith(("not certified", "undecided"))
    assert set(r.timings) >= {"simulation", "stage 1", "stage 2", "proof", "total"}


def test_saved_result_round_trips_and_a_stale_report_is_refused(tiny_fit, tmp_path):
    folder = tiny_fit.save(tmp_path / "fit")
    back = GivenFit.load(folder)
    assert model_sha256(back.energy) == model_sha256(tiny_fit.energy)
    assert back.report.verdict == tiny_fit.report.verdict and back.report.model_sha256 == tiny_fit.report.model_sha256
    with pytest.raises(InvalidInputError, match="overwrite=True"):
        tiny_fit.save(folder)
    # one weight changed in its last bit: the report is no longer about this energy
    d = tiny_fit.energy.to_file_dict()
    w = d["state_dict"]["net.0.weight"]
    w[0, 0] = torch.nextafter(w[0, 0], torch.tensor(np.inf, dtype=w.dtype))
    torch.save(d, folder / "energy.pt")
    with pytest.raises(StaleReportError, match="not the model at hand"):
        GivenFit.load(folder)
    # the energy restored, another field: stale too
    torch.save(tiny_fit.energy.to_file_dict(), folder / "energy.pt")
    GivenFit.load(folder)
    (folder / "field.casadi").write_text(field_of(lambda x: ca.vertcat(-x[1], x[0] - x[1])).serialize())
    with pytest.raises(StaleReportError):
        GivenFit.load(folder)


def test_a_family_is_fitted_saved_and_its_set_checked_by_integration(tmp_path):
    """QF on Van der Pol (certifies at this budget); every point sampled in the certified set,
    integrated by scipy's DOP853 (not the fit's RK4), converges to the target."""
    r = fit_certificate(vdp_casadi(), VDP_BOX, energy="qf", **TINY)
    assert r.energy.family == "qf" and r.report.model_sha256 is not None
    back = GivenFit.load(r.save(tmp_path / "qf"))
    assert back.energy.family == "qf" and model_sha256(back.energy) == model_sha256(r.energy)
    assert r.certified, r.report.verdict
    X = np.random.default_rng(1).uniform(VDP_BOX[0], VDP_BOX[1], (4000, 2))
    with torch.no_grad():
        inside = X[r.energy(torch.tensor(X)).numpy() <= r.report.c][:25]
    assert len(inside) >= 10
    for x0 in inside:
        sol = solve_ivp(lambda t, x: [-x[1], x[0] - (1 - x[0] ** 2) * x[1]], (0, 40), x0, method="DOP853", rtol=1e-10)
        assert np.linalg.norm(sol.y[:, -1]) < 1e-3


def test_a_set_holding_the_saddle_is_never_certified():
    """Two-machine: the saddle (pi/3, 0) is an equilibrium, so Vdot = 0 there; a quadratic level
    reaching past it must be refuted, whatever the fit (the verifier's decrease obligation)."""
    from lyapcert.given.systems import SADDLE, get

    s = get("two_machine")
    P = np.eye(2)
    x = ca.SX.sym("x", 2)
    V = ca.Function("V", [x], [ca.bilin(ca.DM(P), x, x)])
    c = 1.2 * SADDLE**2  # {|x|^2 <= c} holds the saddle
    rep = certify_sublevel(V, s.field_casadi, SublevelSet(c, within=s.domain), time_limit=20.0)
    assert not rep.certified and rep.verdict.startswith("not certified")


def test_public_name():
    assert lyapcert.fit_certificate is fit_certificate


@pytest.mark.parametrize("better", [False, True])
def test_a_refinement_round_is_kept_only_when_it_proves_more(monkeypatch, better):
    """The counterexample-guided round (``refine``): its weights are kept only if its proof is
    better (``_better``); otherwise the first round's energy and report come back unchanged."""
    import lyapcert.given.fit as fit_module
    from lyapcert.fingerprint import model_sha256

    small = {**TINY, "proof": {"time_limit": 1.0, "max_boxes": 3000, "volume_boxes": 500}}
    base = fit_certificate("van_der_pol_mu_1", **small)
    monkeypatch.setattr(fit_module, "_better", lambda new, old: better)
    refined = fit_certificate("van_der_pol_mu_1", **{**small, "refine": 1})
    assert "refine 1" in refined.timings
    same = model_sha256(refined.energy) == model_sha256(base.energy)
    assert same is (not better)
    assert (refined.report.model_sha256 == base.report.model_sha256) is (not better)  # the report is the energy's
