"""The global certificate (lyapcert.verify.certify_global) and the relative guard of Eq. 5.

Each planted case below is a model that is *not* globally asymptotically stable (or whose
global stability lyapcert cannot know); each asserts which obligation stops it, so that the
test fails if that check is removed.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.helpers import random_energy
from lyapcert.dynamics import StableDynamics, load_model
from lyapcert.energies import Energy, EnergyProperties, make, names
from lyapcert.errors import InvalidInputError
from lyapcert.verify import certify
from lyapcert.verify.globally.proof import VERDICT_GLOBAL, certify_global
from lyapcert.verify.globally.families import prove_guard_inactive

FAMILIES = [n for n in names() if n != "ref_paper"]
PROVABLE = ("qf", "wsaqf", "icnn", "ref", "neum")
seeds = st.integers(0, 2**20)


def model_of(energy: Energy, seed: int = 0, **options) -> StableDynamics:
    torch.manual_seed(seed)
    return StableDynamics(energy, hidden=(16, 16), **options)


def log_points(dim: int, m: int, seed: int, lo: float = 1e-6, hi: float = 1e6) -> torch.Tensor:
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(m, dim))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return torch.as_tensor(d * np.exp(rng.uniform(math.log(lo), math.log(hi), size=(m, 1))))


# ------------------------------------------------------------------ the relative guard
@pytest.mark.parametrize("name", FAMILIES)
@settings(max_examples=8, deadline=None)
@given(seed=seeds)
def test_relative_guard_field_is_finite_continuous_and_zero_at_target(name, seed):
    model = model_of(random_energy(name, 2, seed), seed)
    assert model.guard_mode == "relative"
    x = log_points(2, 200, seed, 1e-9, 1e9)
    f = model(x)
    assert torch.isfinite(f).all()
    assert torch.all(model(torch.zeros(1, 2, dtype=torch.float64)) == 0)
    d = torch.tensor([[0.6, -0.8]], dtype=torch.float64)
    small = [model(t * d).norm().item() for t in (1e-3, 1e-6, 1e-9)]
    assert small[2] < 1e-5 * max(small[0], 1e-300) + 1e-12  # f -> 0 at the target: continuous


@pytest.mark.parametrize("name", FAMILIES)
@settings(max_examples=8, deadline=None)
@given(seed=seeds)
def test_where_the_relative_guard_is_inactive_vdot_is_at_most_minus_rho(name, seed):
    model = model_of(random_energy(name, 2, seed), seed)
    t = model.terms(log_points(2, 500, seed, 1e-4, 1e4))
    g2 = (t["gradV"] ** 2).sum(-1)
    inactive = g2 >= model.guard_term(log_points(2, 500, seed, 1e-4, 1e4), t["V"])
    assert inactive.any()
    slack = 1e-9 * (t["o"].norm(dim=-1) * t["gradV"].norm(dim=-1) + t["rho"])
    assert torch.all(t["Vdot"][inactive] <= -t["rho"][inactive] + slack[inactive])


def test_files_without_guard_mode_load_with_the_absolute_guard(tmp_path):
    model = model_of(make("qf", 2))
    d = model.to_file_dict()
    import json

    cfg = json.loads(d["config_json"])
    del cfg["guard_mode"], cfg["gamma"]
    d["config_json"] = json.dumps(cfg)
    torch.save(d, tmp_path / "model.pt")
    old, _ = load_model(tmp_path)
    assert old.guard_mode == "absolute"
    assert certify_global(old).obligation("guard").status == "refuted"


def test_bad_guard_options_are_refused():
    for kw in ({"guard_mode": "sometimes"}, {"gamma": 0.0}, {"gamma": 2.0}):
        with pytest.raises(Exception, match="guard_mode|gamma"):
            StableDynamics(make("qf", 2), **kw)


# ------------------------------------------------------------------ the family proofs, property-tested
@pytest.mark.parametrize("name", ["ref", "neum", "qf", "wsaqf", "icnn"])
@settings(max_examples=10, deadline=None)
@given(seed=seeds, scale=st.floats(0.5, 2.0))
def test_family_bound_holds_at_random_points_over_twelve_decades(name, seed, scale):
    energy = random_energy(name, 3 if seed % 2 else 2, seed, scale)
    proof = prove_guard_inactive(energy, 1e-4, time_limit=20)
    assert proof is not None
    if proof.status != "proved":
        return
    x = log_points(energy.dim, 2000, seed).requires_grad_(True)
    v, g = energy.value_and_grad(x)
    ratio = g.norm(dim=-1) * x.norm(dim=-1) / v
    ok = torch.isfinite(ratio)
    assert ok.float().mean() > 0.9
    assert torch.all(ratio[ok] >= proof.ratio_lower_bound * (1 - 1e-9))


# ------------------------------------------------------------------ proved families
@pytest.mark.parametrize("name", PROVABLE)
@pytest.mark.parametrize("dim", [2, pytest.param(3, marks=pytest.mark.slow)])  # the same arguments in 3-D: slow run
def test_default_families_are_proved_globally(name, dim):
    cert = certify_global(model_of(random_energy(name, dim, 7), 7), time_limit=20)
    assert cert.verdict == VERDICT_GLOBAL, cert.to_text()
    assert cert.proved and all(o.status == "proved" for o in cert.obligations)
    assert cert.seconds < 30


def test_sos_is_never_proved_globally():
    cert = certify_global(model_of(make("sos", 2)), time_limit=5)
    assert not cert.proved
    assert cert.obligation("guard_inactive").status in ("open", "refuted")
    assert "ends" in cert.obligation("guard_inactive").evidence


def test_sos_with_a_spurious_minimum_is_refuted():
    V = make("sos", 2)
    Q = np.eye(V.size)
    Q[0, 2] = Q[2, 0] = -1.95 / 2  # the planted SOS of tests/test_certify.py: a second minimum near x1 = 0.9
    with torch.no_grad():
        V.L.copy_(torch.as_tensor(np.linalg.cholesky(Q - V.eps * np.eye(V.size))))
    cert = certify_global(model_of(V), time_limit=10)
    assert cert.obligation("guard_inactive").status == "refuted"


def test_the_global_falsifier_finds_the_spurious_critical_points_by_ipopt():
    from lyapcert.verify.globally.falsifier import falsify_global
    from lyapcert.verify.core.problem import Problem

    V = make("sos", 2)
    Q = np.eye(V.size)
    Q[0, 2] = Q[2, 0] = -1.95 / 2
    with torch.no_grad():
        V.L.copy_(torch.as_tensor(np.linalg.cholesky(Q - V.eps * np.eye(V.size))))
    m = model_of(V)
    prob = Problem(V, m)
    few = falsify_global(prob, 1e-8, True, samples=200, top_k=0)  # sampling alone, 200 points
    found = falsify_global(prob, 1e-8, True, samples=200, top_k=4)  # the same, refined by IPOPT
    assert found.counts["guard_inactive"] > few.counts["guard_inactive"]
    x = np.array(found.counterexamples["guard_inactive"][0])
    assert 0.4 < abs(x[0]) < 1.0 and abs(x[1]) < 0.1  # at the saddle (x1 ~ 0.54) or the minimum (~0.92)


# ------------------------------------------------------------------ planted: never proved
class UserEnergy(Energy):
    """A user's energy given by one torch expression (its twin from the same expression)."""

    properties = EnergyProperties.convex_positive_definite()  # a false declaration must not be trusted

    def __init__(self, dim: int, expr) -> None:
        super().__init__(dim)
        self.expr = expr

    def _energy(self, x):
        return self.expr(x, torch)

    def _casadi(self, x):
        return self.expr(x, ca)


def sq(x, lib):
    return (x * x).sum(-1) if lib is torch else ca.dot(x, x)


def bump(x, lib):  # |x|^2 with a deep dent at (100, 0): a spurious minimum at 100x the data box
    c = (x[..., 0] - 100) ** 2 + x[..., 1] ** 2 if lib is torch else (x[0] - 100) ** 2 + x[1] ** 2
    return sq(x, lib) - 5000 * lib.exp(-c / 100)


PLANTED = {
    "spurious minimum at 100x the box": (bump, "guard_inactive", ("refuted",)),
    "bounded |x|^2 / (1 + |x|^2)": (lambda x, lib: sq(x, lib) / (1 + sq(x, lib)), "guard_inactive", ("refuted",)),
    "log growth: |gradV| |x| / V -> 0": (lambda x, lib: lib.log(1 + sq(x, lib)), "guard_inactive", ("open",)),
    # linear growth keeps |gradV| |x| / V -> 1: the scale-free guard stays inactive (proved on the
    # annulus), and only the ends and radial unboundedness stay open for a user energy
    "linear growth sqrt(1 + |x|^2) - 1": (lambda x, lib: lib.sqrt(1 + sq(x, lib)) - 1, "guard_inactive", ("open",)),
}


@pytest.mark.parametrize("case", sorted(PLANTED))
def test_planted_user_energies_are_never_proved(case):
    expr, obligation, statuses = PLANTED[case]
    cert = certify_global(model_of(UserEnergy(2, expr)), time_limit=10)
    assert not cert.proved
    assert cert.obligation(obligation).status in statuses, cert.to_text()
    assert cert.obligation("radially_unbounded").status == "open"  # no family proof for a user energy


def test_paper_ref_with_a_vanishing_lambda_sphere_is_never_proved():
    V = make("ref_paper", 2)
    with torch.no_grad():  # alpha = 1, beta = -0.5 in every direction: lambda = sum(omega) tanh(r - 0.5)
        for k, bias in ((1, 0.0), (2, -0.5)):
            V.direction_nets.weights[-1][k].zero_()
            V.direction_nets.biases[-1][k].fill_(bias)
    x = torch.tensor([[0.5, 0.0], [0.0, 0.5]], dtype=torch.float64)
    assert torch.all(V(x).abs() < 1e-20)  # V vanishes on the sphere |x| = 0.5
    cert = certify_global(model_of(V), time_limit=5)
    assert not cert.proved
    assert cert.obligation("positive_definite").status in ("open", "refuted")


def test_a_field_that_is_not_projected_is_refuted_far_outside_the_box():
    x = ca.SX.sym("x", 2)
    V = ca.Function("V", [x], [ca.dot(x, x)])
    f = ca.Function("f", [x], [-x + x * (ca.dot(x, x) / 1e4) ** 2])  # Vdot > 0 only for |x| > 100
    assert certify(V, f, domain=([-1, -1], [1, 1])).certified  # the box proof holds
    cert = certify_global((V, f), time_limit=10)
    assert cert.obligation("decrease").status == "refuted"
    assert "|x| = " in cert.obligation("decrease").evidence


def test_absolute_guard_is_refuted():
    cert = certify_global(model_of(make("ref", 2), guard_mode="absolute"))
    assert cert.obligation("guard").status == "refuted"
    assert not cert.proved


# ------------------------------------------------------------------ binding
def test_a_hook_that_changes_the_field_is_caught():
    model = model_of(make("qf", 2))
    handle = model.register_forward_hook(lambda m, inp, out: -out)
    try:
        cert = certify_global(model, time_limit=3)
        assert not cert.proved
        assert cert.obligation("guard").status == "open"  # Eq. 9 refused for a hooked field
        rep = certify(model.energy, model, domain=([-1, -1], [1, 1]), time_limit=3)
        assert rep.verdict.startswith("not certified: twin mismatch")
    finally:
        handle.remove()


def test_nonfinite_weights_are_refused():
    model = model_of(make("ref", 2))
    with torch.no_grad():
        model.net.layers[0].weight[0, 0] = float("nan")
    with pytest.raises(Exception, match="non-finite weights"):
        certify_global(model)
    with pytest.raises(Exception, match="non-finite weights"):
        certify(model.energy, model, domain=([0.5, 0.5], [1, 1]))


def test_by_construction_needs_the_family_as_built():
    neum = make("neum", 2)
    with pytest.raises(InvalidInputError, match="'alpha' of 'neum' is fixed at construction"):
        neum.alpha = 0.0  # would void radial unboundedness, after the options were validated
    object.__setattr__(neum, "alpha", 0.0)  # forced past the check: exact_family still sees it
    cert = certify_global(model_of(neum), time_limit=3)
    assert cert.obligation("radially_unbounded").status == "open"
    assert not cert.proved
    qf = make("qf", 2)  # a bounded energy put on the instance, consistently in torch and CasADi
    qf._energy = lambda x: (x * x).sum(-1) / (1 + (x * x).sum(-1))
    qf._energy_and_grad = lambda x: (qf._energy(x), 2 * x / (1 + (x * x).sum(-1, keepdim=True)) ** 2)
    qf._casadi = lambda x: ca.dot(x, x) / (1 + ca.dot(x, x))
    cert = certify_global(model_of(qf), time_limit=10)
    assert cert.obligation("radially_unbounded").status == "open"
    assert cert.obligation("guard_inactive").status == "refuted"
    del qf._energy_and_grad  # now the field's closed-form gradient is QF's, the twin's is not
    cert = certify_global(model_of(qf), time_limit=3)
    assert cert.obligation("binding").status == "refuted"
    assert "twin mismatch: f" in cert.obligation("binding").evidence


def test_the_compactified_search_proves_only_what_its_intervals_bound():
    """Without samples nothing can be refuted: the annulus must be proved for a quadratic bowl
    and stay unproved around the spurious minimum of ``bump`` (its guard is active there)."""
    from lyapcert.verify.globally.search import search
    from lyapcert.verify.core.problem import Problem

    bowl = search(Problem(UserEnergy(2, sq), None), ["positivity", "guard"], 1e-8, 1e-2, 1e3, samples=0, time_limit=10)
    assert bowl.status == {"positivity": "proved", "guard": "proved"}
    dent = search(Problem(UserEnergy(2, bump), None), ["guard"], 1e-8, 1e-2, 1e3, samples=0, time_limit=5,
                  max_depth=14)
    assert dent.status["guard"] == "open" and not dent.counterexamples
    assert all(c["rho_inf_norm"][1] >= 50 for c in dent.open_cells)  # only near the dent at (100, 0)


def test_a_global_certificate_in_2d_saves_its_figure_when_given_demonstrations(tmp_path):
    """Report.save passes ``demos=`` on to every report's plot; the global certificate's took
    no ``demos`` and raised TypeError (its figure has no state space: it ignores them)."""
    from lyapcert.verify.globally.proof import GlobalCertificate, Obligation

    cert = GlobalCertificate(energy="qf", field="none", seconds=0.0, timings={}, settings={}, verdict="open", dim=2,
                             obligations=[Obligation("growth", "V -> inf", "open", "not run")])
    paths = cert.save(tmp_path, demos=object())  # any demonstrations: this figure does not draw them
    assert paths["figure"].is_file() and paths["json"].is_file()
