"""Each energy family declares its global argument (``global_argument``, issue 26): the
declaration is checked when a family registers and again when the global proof uses it, and
the proof re-evaluates the claimed inequality on the object before accepting it."""

from __future__ import annotations

import pytest
import torch

from lyapcert import energies
from lyapcert.energies import registry
from lyapcert.energies.base import GLOBAL_ARGUMENTS, Energy, EnergyProperties
from lyapcert.energies.qf import QuadraticEnergy
from lyapcert.energies.sos import SOSEnergy
from lyapcert.verify.globally.families import ARGUMENTS, prove_guard_inactive


def test_every_registered_family_declares_an_argument_the_proof_knows():
    for name in energies.names():
        cls = energies.family(name)
        assert "global_argument" in {k for c in cls.__mro__ for k in vars(c)}, name
        assert cls.global_argument is None or cls.global_argument in ARGUMENTS, name
    assert set(ARGUMENTS) == set(GLOBAL_ARGUMENTS)


def test_a_family_without_a_declaration_is_refused_at_registration():
    class Undeclared(Energy):  # a family added tomorrow that forgot the global argument
        properties = EnergyProperties.convex_positive_definite()

    with pytest.raises(TypeError, match="must declare class-level `global_argument`"):
        registry.register("never_undeclared")(Undeclared)
    assert "never_undeclared" not in energies.names()


@pytest.mark.parametrize("argument, match", [("convex", "not declare itself convex"), ("magic", "expected one of")])
def test_a_family_that_claims_an_argument_it_does_not_have_is_refused_at_registration(argument, match):
    class Claims(SOSEnergy):  # SOS is not convex: the convex argument is not its to make
        global_argument = argument

    with pytest.raises(TypeError, match=match):
        registry.register(f"never_claims_{argument}")(Claims)


def test_the_proof_refuses_a_convex_claim_the_family_does_not_have(monkeypatch):
    """SOS declares ``convex`` (planted on the class after registration): the proof checks the
    declaration again and leaves (G) open, where before the switch on classes it had no say."""
    torch.manual_seed(0)
    V = energies.make("sos", 2)
    assert prove_guard_inactive(V, 0.5) is None  # honest: the general search
    monkeypatch.setattr(SOSEnergy, "global_argument", "convex")
    proof = prove_guard_inactive(V, 0.5)
    assert proof is not None and proof.status == "open" and "convex" in proof.evidence


def test_the_proof_refuses_a_declared_argument_the_object_violates(monkeypatch):
    """QF's convex argument with a V that is not convex (planted: ``P`` indefinite on the
    instance's class, declared properties untouched): the sampled check of (G) finds a point
    where ``|gradV| |x| < c V`` and the obligation stays open."""
    torch.manual_seed(0)
    V = energies.make("qf", 2)
    assert prove_guard_inactive(V, 0.5).status == "proved"
    honest_forward = QuadraticEnergy.forward

    def not_quadratic(self, x):  # V = |x|^2 (2 + sin(5 |x|^2)) / 2: positive, not convex, not a QF
        r2 = (x * x).sum(-1)
        return r2 * (2 + torch.sin(5 * r2)) / 2 + 0 * honest_forward(self, x)

    monkeypatch.setattr(QuadraticEnergy, "forward", not_quadratic)
    proof = prove_guard_inactive(V, 0.5)
    assert proof is not None and proof.status == "open" and "fails on the object" in proof.evidence
