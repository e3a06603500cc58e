"""The global route of the sublevel sets (sublevel/proof.py, globally/implies.py).

On the route the global certificate discharges condition 1 (``V > 0``, ``Vdot < 0`` on ``S``
minus the ball); ``V > c`` on the box's boundary and ``V < c`` on the ball are still proved by
the search, so the level stays below the proved bound of ``V`` on ``dX``.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch

from lyapcert.dynamics import StableDynamics
from lyapcert.energies import make
from lyapcert.verify import SublevelReport, SublevelSet, certify_global, certify_sublevel, largest_sublevel

BOX3 = (-np.ones(3), np.ones(3))
OPTS = {"max_boxes": 20_000, "time_limit": 30.0, "initial_boxes": 64, "volume_boxes": 4000}


@pytest.fixture(scope="module")
def qf3():
    torch.manual_seed(0)
    return StableDynamics(make("qf", 3), hidden=(8,))


@pytest.fixture(scope="module")
def qf3_global(qf3):
    cert = certify_global(qf3, time_limit=10)
    assert cert.proved, cert.verdict
    return cert


def test_largest_sublevel_on_the_global_route_bounds_v_alone(qf3, qf3_global):
    engine = largest_sublevel(qf3.energy, qf3, BOX3, global_route=False, **OPTS)
    routed = largest_sublevel(qf3.energy, qf3, BOX3, global_certificate=qf3_global, **OPTS)
    assert engine.proof_route == "engine" and engine.global_route["taken"] is False
    assert routed.proof_route == "global" and routed.certified, routed.verdict
    # V > c on dX is still proved: c is below the faces' proved lower bound, above the ball's bound
    assert routed.ball_max < routed.c < routed.boundary_min["lower"]
    assert not engine.certified or routed.c >= engine.c * (1 - 2e-3)  # never weaker than the engine
    assert routed.route_counts.get("global", 0) > 0 and "globally asymptotically stable" in routed.statement
    v = routed.volume
    assert 0 < v["lower"] <= v["estimate"] <= v["upper"] <= v["box"]
    back = SublevelReport.from_json(json.loads(json.dumps(routed.to_json())))
    assert back.proof_route == "global" and back.global_route == routed.global_route
    assert back.model_sha256 == qf3_global.model_sha256
    assert "route: global" in routed.to_text()


def test_a_level_the_boundary_refutes_is_refuted_on_the_route_too(qf3, qf3_global):
    """The route proves condition 1 only: a level above V's minimum on dX still leaves the box."""
    routed = largest_sublevel(qf3.energy, qf3, BOX3, global_certificate=qf3_global, **OPTS)
    too_high = certify_sublevel(
        qf3.energy,
        qf3,
        SublevelSet(2 * routed.boundary_min["sampled"], within=BOX3),
        global_certificate=qf3_global,
        **OPTS,
    )
    assert not too_high.certified and "boundary" in too_high.verdict


def test_an_open_obligation_is_not_taken(qf3, qf3_global):
    obligations = [dataclasses.replace(o) for o in qf3_global.obligations]
    next(o for o in obligations if o.name == "decrease").status = "open"
    open_one = dataclasses.replace(qf3_global, obligations=obligations)
    rep = largest_sublevel(qf3.energy, qf3, BOX3, global_certificate=open_one, **OPTS)
    assert rep.proof_route == "engine" and "decrease" in rep.global_route["reason"]


def test_sos_is_not_taken():
    torch.manual_seed(0)
    model = StableDynamics(make("sos", 2), hidden=(8,))
    rep = largest_sublevel(model.energy, model, (-np.ones(2), np.ones(2)), max_boxes=5000, time_limit=20.0)
    assert rep.proof_route == "engine" and rep.global_route["taken"] is False
