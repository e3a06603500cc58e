"""Soundness round three (issue 25): each false verdict planted, and the class behind it.

Every test below plants an input that got a false "proved" / "certified" (or a bad refusal)
before the fix it names; each fails on the code before that fix.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import torch

from lyapcert.dynamics import StableDynamics
from lyapcert.energies import make
from lyapcert.energies.ref import FREE_BETA
from lyapcert.errors import InvalidInputError, LyapcertError, UnknownNameError
from lyapcert.fingerprint import model_sha256
from lyapcert.verify import certify
from lyapcert.verify.globally.proof import certify_global
from lyapcert.verify.globally.falsifier import falsify_global
from lyapcert.verify.globally.families import exact_family, prove_guard_inactive
from lyapcert.verify.interval import IntervalFunction, smooth_softplus
from lyapcert.verify.core.problem import Guard, Problem, faithful_sx

BOX = ([-1.0, -1.0], [1.0, 1.0])


def small_model(energy, seed: int = 0, **options) -> StableDynamics:
    torch.manual_seed(seed)
    return StableDynamics(energy, hidden=(8,), **options)


# ------------------------------------------------------------------ 1. REF with an affine angle
def affine_angle_ref() -> StableDynamics:
    torch.manual_seed(0)
    return small_model(make("ref", 2, rotation_hidden=()))


def test_ref_without_a_rotation_hidden_layer_gets_no_family_bound():
    """``rotation_hidden=()``: theta is affine in r_s, sup rho |theta'| is infinite; the tail
    bound assumed a tanh layer and 'proved' guard_inactive (the guard is active far out)."""
    model = affine_angle_ref()
    proof = prove_guard_inactive(model.energy, 1e-4)
    assert proof.status == "open" and "no hidden layer" in proof.evidence
    cert = certify_global(model, time_limit=1, falsifier_samples=0)
    assert cert.obligation("guard_inactive").status != "proved"
    assert not cert.proved


def test_the_global_falsifier_finds_the_active_guard_of_an_affine_angle():
    model = affine_angle_ref()
    found = falsify_global(Problem(model.energy, model), 1e-8, True, samples=2000, seed=0)
    assert found.counts["guard_inactive"] > 0
    x = torch.tensor(found.counterexamples["guard_inactive"][:1], dtype=torch.float64)
    t = model.terms(x)
    assert float(t["gradV"].norm() * x.norm() / t["V"][0]) < 1e-4  # the guard is active there, in float64


# ------------------------------------------------------------------ 2. the interval compiler
def log_shift(x):
    return ca.log(x[0] + 0.5)  # NaN for x0 < -0.5


@pytest.mark.parametrize("rewrite", [
    lambda l, x: l - l,                                  # -> 0: must keep l's flag (the planted bug)
    lambda l, x: l * l,                                  # -> l^2
    lambda l, x: l + l,                                  # -> 2 l
    lambda l, x: 0 * l,                                  # scaling by the constant 0
    lambda l, x: l / 4,                                  # division by a constant
    lambda l, x: (l <= x[1]) + (x[1] <= l),              # the fmax derivative pair -> [1, 2]
    lambda l, x: ca.if_else(x[1] > 0, l, -l),            # (c ? p : 0) + (!c ? q : 0) -> selection
])
def test_every_compiler_refinement_keeps_the_undefined_flag(rewrite):
    with faithful_sx():
        x = ca.SX.sym("x", 2)
        F = IntervalFunction(ca.Function("F", [x], [rewrite(log_shift(x), x)]))
    lo, hi = np.array([-1.0, 0.25]), np.array([-0.6, 1.0])  # the log is NaN on the whole box
    for affine in (False, True):
        assert not F(lo, hi, affine=affine).defined[0].any()
    assert F(np.array([0.0, 0.25]), np.array([0.5, 1.0])).defined[0].all()  # defined where the log is


def test_a_torch_self_difference_is_not_certified_where_it_is_nan():
    """``V = |x|^2 + (l - l)``, ``l = log(x0 + 0.5)``, through from_torch (no simplification):
    NaN for x0 < -0.5, certified positive on [-1, 1]^2 before the fix."""
    from lyapcert.verify import from_torch

    class SelfDifference(torch.nn.Module):
        def forward(self, x):
            l = torch.log(x[:, 0] + 0.5)
            return (x * x).sum(-1) + (l - l)

    fn = from_torch(SelfDifference(), 2, check_box=([0.0, 0.0], [1.0, 1.0]))
    rep = certify(fn, domain=BOX, time_limit=6)  # |x|^2 alone is certified on BOX in well under a second
    assert not rep.certified


def test_smooth_softplus_rebuilds_without_simplification():
    """Rebuilt with CasADi's on-the-fly simplification on (the caller's default), ``l - l`` became 0."""
    with faithful_sx():
        x = ca.SX.sym("x", 2)
        l = log_shift(x)
        fn = ca.Function("V", [x], [ca.dot(x, x) + (l - l)])
    assert ca.GlobalOptions.getSimplificationOnTheFly()
    rebuilt, _ = smooth_softplus(fn)
    r = IntervalFunction(rebuilt)(np.array([-1.0, -1.0]), np.array([-0.6, 1.0]))
    assert not r.defined[0].any()


# ------------------------------------------------------------------ 5. options the proofs read
def test_a_misspelt_guard_mode_is_refused_where_it_is_set_and_where_it_is_read():
    model = small_model(make("qf", 2))
    with pytest.raises(UnknownNameError, match="guard_mode 'Relative'"):
        model.guard_mode = "Relative"
    assert model.config["guard_mode"] == "relative"
    model.config["guard_mode"] = "Relative"  # written past the property: refused where it is read
    for prove in (lambda: certify(model, domain=BOX, time_limit=5), lambda: certify_global(model, time_limit=1)):
        with pytest.raises(UnknownNameError, match="guard_mode"):
            prove()
    with pytest.raises(UnknownNameError, match="guard_mode"):
        Guard("Relative", 1e-8)


@pytest.mark.parametrize("gamma", [0.0, -1.0, float("nan"), float("inf"), 2.0])
def test_an_invalid_gamma_is_a_one_line_error_naming_gamma(gamma):
    model = small_model(make("qf", 2))
    with pytest.raises(InvalidInputError, match=r"gamma must be in \(0, 1\]"):
        model.gamma = gamma
    model.config["gamma"] = gamma
    with pytest.raises(InvalidInputError, match="gamma") as err:
        certify(model, domain=BOX, time_limit=5)  # was AttributeError: 'NoneType' ... 'describe'
    assert "\n" not in str(err.value)


def test_field_options_set_after_construction_stay_in_config_and_in_the_hash():
    model = small_model(make("qf", 2))
    before = model_sha256(model)
    model.gamma = 1e-6
    model.rho_scale = 0.5
    assert model.config["gamma"] == 1e-6 and model.config["rho_scale"] == 0.5
    assert model_sha256(model) != before
    for name, bad in (("rho_scale", 0.0), ("rho_mode", "Energy"), ("guard", -1.0), ("center", "yes"),
                      ("grad_method", "fast")):
        with pytest.raises(LyapcertError):
            setattr(model, name, bad)


def test_energy_options_are_fixed_after_construction():
    for name, option, value in (("neum", "alpha", 0.0), ("qf", "eps", 1.0), ("ref", "rotation_hidden", ()),
                                ("icnn", "hidden", (4,))):
        energy = make(name, 2)
        with pytest.raises(InvalidInputError, match="fixed at construction"):
            setattr(energy, option, value)
        assert energy.config == make(name, 2).config


def test_a_shadowed_class_attribute_voids_by_construction():
    ref = make("ref", 2)
    assert exact_family(ref) is not None
    object.__setattr__(ref, "beta", FREE_BETA)  # lambda > 0 no longer holds by construction
    assert exact_family(ref) is None


# ------------------------------------------------------------------ 6. the target as an equilibrium
def offset_model() -> StableDynamics:
    model = small_model(make("qf", 2), center=False)
    with torch.no_grad():
        for layer in model.net.layers:
            layer.weight.zero_()
            layer.bias.zero_()
        model.net.layers[-1].bias[0] = 1.0  # o = (1, 0): f(0) = (1, 0)
    return model


def test_a_target_that_is_not_an_equilibrium_is_not_proved():
    model = offset_model()
    cert = certify_global(model, time_limit=2, falsifier_samples=0)
    assert cert.obligation("equilibrium").status == "refuted"
    assert not cert.proved and "equilibrium" in cert.verdict
    rep = certify(model, domain=BOX, time_limit=10)  # the box holds the target
    assert not rep.certified and "not an equilibrium" in rep.verdict


def test_the_equilibrium_obligation_is_proved_for_a_centred_field_and_checked_for_any_field():
    cert = certify_global(small_model(make("qf", 2)), time_limit=5, falsifier_samples=0)
    assert cert.obligation("equilibrium").status == "proved" and cert.proved
    assert "[ proved] equilibrium" in cert.to_text()
    x = ca.SX.sym("x", 2)
    V = ca.Function("V", [x], [ca.dot(x, x)])
    moved = ca.Function("f", [x], [-x + ca.DM([1e-3, 0])])
    assert certify_global((V, moved), time_limit=1, falsifier_samples=0).obligation("equilibrium").status == "refuted"
    still = ca.Function("f", [x], [-x])
    assert certify_global((V, still), time_limit=1, falsifier_samples=0).obligation("equilibrium").status == "proved"


# ------------------------------------------------------------------ "by construction" on the float64 numbers
def test_a_qf_whose_matrix_rounds_to_singular_is_not_positive_definite_by_construction():
    energy = make("qf", 2)
    with torch.no_grad():
        energy.L.copy_(torch.tensor([[1e8, 0.0], [1e8, 0.0]], dtype=torch.float64))  # L L^T + 1e-3 I rounds to singular
    cert = certify_global(small_model(energy), time_limit=1, falsifier_samples=0)
    pd = cert.obligation("positive_definite")
    assert pd.status != "proved" and "not positive definite in float64" in pd.evidence
    assert cert.obligation("guard_inactive").status != "proved" and not cert.proved
    assert energy.float64_construction_issues()
    assert not make("qf", 2).float64_construction_issues()


# ------------------------------------------------------------------ 8. smoothness claims (follow-up)
def relu_ref_model() -> StableDynamics:
    torch.manual_seed(0)
    return small_model(make("ref", 2, activation="relu", hidden=(8,), rotation_hidden=(4,)))


def test_a_field_on_a_c0_energy_is_refused_where_the_proof_needs_c1():
    """REF with ReLU networks declared C-infinity, and certify's Eq. 9 (and the direct bound of
    gradV . f) read Vdot along solutions of a field that jumps with gradV. Now V's claim is
    derived from its options (C0), a decrease proof on such a field is refused before any
    proof, certify_global refutes ``smoothness``, and V > 0 alone (no C1 needed) still runs."""
    from lyapcert.errors import MissingCapabilityError

    model = relu_ref_model()
    assert model.energy.smoothness == "C0"
    for route in ("auto", "direct"):
        with pytest.raises(MissingCapabilityError, match=r"only C0 .*activation='tanh'"):
            certify(model.energy, model, domain=BOX, route=route, time_limit=5)
    from lyapcert.verify import SublevelSet, certify_sublevel, largest_sublevel

    for run in (lambda: largest_sublevel(model.energy, model, BOX, time_limit=5),
                lambda: certify_sublevel(model.energy, model, domain=SublevelSet(0.1, within=BOX), time_limit=5)):
        with pytest.raises(MissingCapabilityError, match="only C0"):
            run()
    rep = certify(model.energy, None, domain=BOX, time_limit=5, max_boxes=2000)
    assert rep.conditions == ["positivity"]
    cert = certify_global(model, time_limit=1, falsifier_samples=0)
    assert cert.obligation("smoothness").status == "refuted" and not cert.proved
    assert cert.verdict.startswith("not proved: smoothness refuted") and "activation = 'relu'" in cert.verdict
    other = certify_global((make("qf", 2), model), time_limit=1, falsifier_samples=0)  # Eq. 5 on the C0 energy
    assert other.obligation("smoothness").status == "refuted" and "the field jumps" in other.obligation("smoothness").evidence


def test_a_smooth_energy_s_claim_is_proved_and_reported():
    model = small_model(make("ref", 2, hidden=(8,), rotation_hidden=(4,)))
    cert = certify_global(model, time_limit=1, falsifier_samples=0)
    assert cert.obligation("smoothness").status == "proved" and "'Cinf'" in cert.obligation("smoothness").evidence
    rep = certify(model.energy, model, domain=BOX, time_limit=5, max_boxes=2000)
    assert any(n.startswith("smoothness: V in C1") for n in rep.notes)
