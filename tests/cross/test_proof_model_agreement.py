"""A box proof by Eq. 9 holds for the field as the certifier reads it; these tests plant a field
whose class computes something else and check that no "certified" verdict rests on the proof.

* a method of ``StableDynamics`` patched on the class (not on the instance, where
  ``field_modifications`` always looked) is seen as a modification, so Eq. 9 is not used;
* with that check disabled, the float64 samples of the proved leaves contradict Eq. 9
  (``Vdot + rho`` far above its rounding bound) and the verdict says so
  (:func:`lyapcert.verify.core.binding.eq9_contradiction`);
* an unmodified field is still certified by Eq. 9, with no contradiction;
* the sublevel search, with the twin check made blind too, is held to Eq. 9 the same way.
"""

from __future__ import annotations

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from lyapcert import energies
from lyapcert.dynamics import StableDynamics
from lyapcert.verify import Box, certify
from lyapcert.verify.core import binding

BOX = Box([-1.0, -1.0], [1.0, 1.0])


def _model(seed: int = 0) -> StableDynamics:
    torch.manual_seed(seed)
    return StableDynamics(energies.make("qf", 2), hidden=(8,))


@pytest.fixture
def lazy_denominator(monkeypatch):
    """StableDynamics.denominator patched on the class: the push of Eq. 5 a million times weaker."""
    original = StableDynamics.denominator
    monkeypatch.setattr(StableDynamics, "denominator", lambda self, x, v, g2: 1e6 * original(self, x, v, g2))


def test_a_method_patched_on_the_class_is_a_modification(lazy_denominator):
    m = _model()
    assert any("denominator" in what for what in binding.field_modifications(m))
    rep = certify(m.energy, m, BOX, max_boxes=5000)
    assert rep.settings["route_used"] != "eq9" and not rep.verdict.startswith("certified")


def test_the_float64_field_contradicting_eq9_is_the_verdict(lazy_denominator, monkeypatch):
    monkeypatch.setattr(binding, "_defined_by_lyapcert", lambda method, name: True)  # the class check misses it
    m = _model()
    assert binding.field_modifications(m) == []
    rep = certify(m.energy, m, BOX, max_boxes=5000)
    assert rep.settings["route_used"] == "eq9"
    assert rep.verdict.startswith("not certified: the proof contradicts the model"), rep.verdict


@settings(max_examples=4, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_an_unmodified_field_is_certified_by_eq9_without_contradiction(seed):
    m = _model(seed)
    assert binding.field_modifications(m) == []
    rep = certify(m.energy, m, BOX, max_boxes=5000, global_route=False)  # the engine's Eq. 9 route
    assert rep.settings["route_used"] == "eq9" and rep.verdict.startswith("certified"), rep.verdict
    X = torch.rand(512, 2, dtype=torch.float64).numpy() * 2 - 1
    from lyapcert.verify.core.problem import Problem

    assert binding.eq9_contradiction(Problem(m.energy, m), X[(X**2).sum(1) > 0.05]) is None


@pytest.mark.parametrize("guard_sos", [False, True])
def test_the_sublevel_search_holds_the_float64_field_to_eq9_too(lazy_denominator, monkeypatch, guard_sos):
    """The same planted field in ``largest_sublevel`` on the Eq. 9 route, with the twin check made
    blind as well: the float64 samples of the proved leaves still contradict Eq. 9, so no level is
    certified; with an SOS energy in 3-D also where one sum-of-squares certificate proved
    condition 1 on the whole box (``guard_sos``)."""
    from lyapcert.verify import largest_sublevel
    from lyapcert.verify.sublevel import proof as sublevel_proof

    monkeypatch.setattr(binding, "_defined_by_lyapcert", lambda method, name: True)
    monkeypatch.setattr(sublevel_proof, "twin_mismatch", lambda prob, X: None)  # the twin check misses it too
    torch.manual_seed(0)
    if guard_sos:
        m = StableDynamics(energies.make("sos", 3), hidden=(8,))
        box = ([-0.1] * 3, [0.1] * 3)
    else:
        m, box = _model(), ([-1.0, -1.0], [1.0, 1.0])
    rep = largest_sublevel(m.energy, m, box, global_route=False, time_limit=10, volume_boxes=1000)
    assert rep.settings["route"] == "eq9"
    assert ("guard_sos" in rep.route_counts) is guard_sos or not rep.route_counts
    assert not rep.certified and "the proof contradicts the model" in rep.verdict, rep.verdict
