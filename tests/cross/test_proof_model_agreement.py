"""A box proof by Eq. 9 holds for the field as the certifier reads it; these tests plant a field
whose class computes something else and check that no "certified" verdict rests on the proof.

* a method of ``StableDynamics`` patched on the class (not on the instance, where
  ``field_modifications`` always looked) is seen as a modification, so Eq. 9 is not used;
* with that check disabled, the float64 samples of the proved leaves contradict Eq. 9
  (``Vdot + rho`` far above its rounding bound) and the verdict says so
  (:func:`lyapcert.verify.core.binding.eq9_contradiction`);
* an unmodified field is still certified by Eq. 9, with no contradiction.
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
