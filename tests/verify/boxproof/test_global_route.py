"""The global route of certify (boxproof/route.py, globally/implies.py); the sublevel sets' in
tests/verify/sublevel/test_global_route.py.

A box or sublevel verdict must never be weaker than what lyapcert proves about the same model,
and never "certified" by the route when the global proof does not hold for *this* energy and
*this* field. Each planted case below says which check of the route stops it.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch

from lyapcert.dynamics import StableDynamics
from lyapcert.energies import make
from lyapcert.errors import InvalidInputError, StaleReportError
from lyapcert.verify import CertificateReport, certify, certify_global
from lyapcert.verify.boxproof.report import VERDICT_CERTIFIED
from lyapcert.verify.globally.implies import REQUIRED, obligations_sha256

BOX4 = (-np.ones(4), np.ones(4))
#: An engine budget far too small for a 4-D REF: the engine leaves it open. (The search for
#: proved critical points near the open boxes, 20 s here, is not what these tests are about.)
SMALL = {"max_boxes": 600, "time_limit": 20.0, "initial_boxes": 64, "batch": 256, "critical_points": False}


@pytest.fixture(scope="module")
def ref4():
    torch.manual_seed(0)
    return StableDynamics(make("ref", 4), hidden=(16, 16))


@pytest.fixture(scope="module")
def ref4_global(ref4):
    cert = certify_global(ref4, time_limit=10)
    assert cert.proved, cert.verdict
    return cert


def test_the_global_route_certifies_what_the_engine_leaves_open(ref4, ref4_global):
    engine = certify(ref4.energy, ref4, domain=BOX4, global_route=False, **SMALL)
    assert not engine.certified and engine.verdict.startswith("undecided")
    assert engine.proof_route == "engine" and engine.global_route["taken"] is False
    routed = certify(ref4.energy, ref4, domain=BOX4, **SMALL)
    assert routed.certified and routed.verdict == VERDICT_CERTIFIED
    assert routed.proof_route == "global" and routed.global_route["taken"] is True
    assert routed.boxes["evaluated"] == 0  # no box search
    assert routed.route_counts == {"positivity": {"global": 1}, "decrease": {"global": 1}}
    assert routed.global_route["obligations_sha256"] == obligations_sha256(ref4_global)
    assert {o["name"] for o in routed.global_route["obligations"]} >= set(REQUIRED)
    assert "route: global" in routed.to_text()


def test_a_given_certificate_is_reused_and_must_be_about_these_weights(ref4, ref4_global):
    routed = certify(ref4.energy, ref4, domain=BOX4, global_certificate=ref4_global, **SMALL)
    assert routed.certified and routed.global_route["reused"] is True
    torch.manual_seed(1)
    other = StableDynamics(ref4.energy, hidden=(16, 16))  # same energy, another network o
    with pytest.raises(StaleReportError):
        certify(ref4.energy, other, domain=BOX4, global_certificate=ref4_global, **SMALL)
    with pytest.raises(InvalidInputError, match="GlobalCertificate"):
        certify(ref4.energy, ref4, domain=BOX4, global_certificate=ref4_global.to_json(), **SMALL)


def test_an_unproved_given_certificate_is_not_taken(ref4, ref4_global):
    """A certificate of these weights with one obligation open: the engine decides."""
    obligations = [dataclasses.replace(o) for o in ref4_global.obligations]
    obligations[-1].status = "open"
    open_one = dataclasses.replace(ref4_global, obligations=obligations)  # verdict still says proved
    rep = certify(ref4.energy, ref4, domain=BOX4, global_certificate=open_one, **SMALL)
    assert rep.proof_route == "engine" and not rep.certified
    assert "does not prove" in rep.global_route["reason"]


def test_a_forged_gamma_is_not_taken(ref4, ref4_global):
    """The certificate's guard must be the field's own: a gamma of another field is refused."""
    forged = dataclasses.replace(ref4_global, gamma=ref4_global.gamma * 10)
    rep = certify(ref4.energy, ref4, domain=BOX4, global_certificate=forged, **SMALL)
    assert rep.proof_route == "engine" and "gamma" in rep.global_route["reason"]


def test_another_energy_is_never_certified_by_the_route(ref4):
    """certify(W, field on V): the global proof is about V, never W's box statement."""
    W = make("qf", 4)
    rep = certify(W, ref4, domain=BOX4, max_boxes=50, time_limit=5.0, initial_boxes=16)
    assert rep.proof_route == "engine" and rep.global_route["taken"] is False
    assert "different energy" in rep.global_route["reason"]


def test_sos_is_not_taken_when_the_global_proof_fails():
    """SOS declares no global argument: certify_global never proves it (its ends stay open), so
    the route is not even tried; given its (unproved) certificate, the route is not taken either."""
    torch.manual_seed(0)
    model = StableDynamics(make("sos", 2), hidden=(8,))
    box = (-np.ones(2), np.ones(2))
    opts = {"max_boxes": 2000, "time_limit": 20.0}
    engine = certify(model.energy, model, domain=box, global_route=False, **opts)
    rep = certify(model.energy, model, domain=box, **opts)
    assert rep.proof_route == "engine" and "global argument" in rep.global_route["reason"]
    assert rep.verdict == engine.verdict and rep.fractions == engine.fractions  # the engine's own verdict
    cert = certify_global(model, time_limit=2, falsifier_samples=0)
    assert not cert.proved
    given = certify(model.energy, model, domain=box, global_certificate=cert, **opts)
    assert given.proof_route == "engine" and given.global_route["verdict"].startswith("not proved")
    assert given.verdict == engine.verdict and given.fractions == engine.fractions


def test_the_absolute_guard_is_not_taken():
    """The absolute guard lapses at the target: certify_global refutes ``guard``; no route."""
    torch.manual_seed(0)
    model = StableDynamics(make("qf", 2), hidden=(8,), guard_mode="absolute")
    rep = certify(model.energy, model, domain=(-np.ones(2), np.ones(2)), max_boxes=3000, time_limit=20.0)
    assert rep.proof_route == "engine" and rep.global_route["taken"] is False
    assert rep.global_route["verdict"].startswith("not proved: guard refuted")  # certify_global ran, and failed


def test_a_patched_field_is_not_taken(ref4):
    """A field with an instance override is not Eq. 5 as its class defines it: no route."""
    torch.manual_seed(0)
    model = StableDynamics(make("qf", 2), hidden=(8,))
    model.forward = lambda x: -x  # the instance computes something else than the class
    rep = certify(model.energy, model, domain=(-np.ones(2), np.ones(2)), max_boxes=200, time_limit=10.0)
    assert rep.proof_route == "engine" and rep.global_route["taken"] is False


def test_the_report_json_round_trips_the_route_bound_to_the_model(ref4, ref4_global, tmp_path):
    routed = certify(ref4.energy, ref4, domain=BOX4, global_certificate=ref4_global, **SMALL)
    back = CertificateReport.from_json(json.loads(json.dumps(routed.to_json())))
    assert back.proof_route == "global" and back.global_route == routed.global_route
    assert back.model_sha256 == routed.model_sha256 == ref4_global.model_sha256
    routed.save(tmp_path)
    loaded = CertificateReport.load(tmp_path / "certificate.json", model=ref4)
    assert loaded.proof_route == "global" and loaded.certified
    torch.manual_seed(2)
    with pytest.raises(StaleReportError):
        CertificateReport.load(tmp_path / "certificate.json", model=StableDynamics(ref4.energy, hidden=(16, 16)))
    old = routed.to_json()
    del old["proof_route"], old["global_route"]  # a report written before the route
    assert CertificateReport.from_json(old).proof_route == "engine"


def test_the_route_needs_r_min_positive_which_certify_guarantees(ref4, ref4_global):
    """The implication uses |x| >= r_min > 0 on D minus the ball: r_min = 0 is refused first."""
    with pytest.raises(InvalidInputError):
        certify(ref4.energy, ref4, domain=BOX4, r_min=0.0, global_certificate=ref4_global)


def test_a_reused_certificate_does_not_hide_an_energy_patched_afterwards(monkeypatch):
    """The energy's class patched after the global proof: the same weights (the same hash), the
    field unmodified, so the route is taken with the reused certificate; the model held to its
    twin at samples of D must catch it (boxproof/route.py, domain_binding)."""
    torch.manual_seed(0)
    model = StableDynamics(make("qf", 2), hidden=(8,))
    cert = certify_global(model, time_limit=5)
    assert cert.proved
    cls = type(model.energy)
    original = cls._energy
    monkeypatch.setattr(cls, "_energy", lambda self, x: 2 * original(self, x))
    rep = certify(model.energy, model, domain=(-np.ones(2), np.ones(2)), global_certificate=cert, max_boxes=100)
    assert rep.proof_route == "global" and not rep.certified
    assert rep.verdict.startswith("not certified") and "differ" in " ".join(rep.notes)
