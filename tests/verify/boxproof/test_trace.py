"""certify's progress trace (issue 27: proved volume against time, per dimension): after each
batch, the seconds from the start and the fraction of D's volume in leaves proved for every
condition; monotone, ending at the report's proved fraction, thinned to at most 512 points,
kept in the JSON."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lyapcert.dynamics import StableDynamics
from lyapcert.energies import make
from lyapcert.verify import CertificateReport, certify
from lyapcert.verify.boxproof.search import TRACE_POINTS


@pytest.fixture(scope="module")
def field():
    torch.manual_seed(0)
    return StableDynamics(make("qf", 2), hidden=[8, 8])


def test_the_trace_rises_to_the_proved_fraction_and_survives_the_file(field, tmp_path):
    rep = certify(field.energy, field, domain=(-np.ones(2), np.ones(2)), r_min=0.05, batch=16, global_route=False)
    assert rep.certified and len(rep.trace) > 3
    t, v = np.array(rep.trace).T
    assert np.all(np.diff(t) >= 0) and np.all(np.diff(v) >= 0) and 0 <= v[0] and v[-1] <= 1
    assert v[-1] == pytest.approx(rep.fractions["proved"], rel=1e-9)
    back = CertificateReport.load(rep.save_json(tmp_path / "certificate.json"))
    assert back.trace == rep.trace


def test_a_long_search_keeps_at_most_the_trace_points_and_its_last_point(field):
    rep = certify(
        field.energy, field, domain=(-np.ones(2), np.ones(2)), r_min=0.01, batch=1, max_boxes=3 * TRACE_POINTS,
        global_route=False,
    )  # fmt: skip
    assert TRACE_POINTS // 2 <= len(rep.trace) <= TRACE_POINTS
    assert rep.trace[-1][1] == pytest.approx(rep.fractions["proved"], rel=1e-9)
    assert rep.trace[-1][0] <= rep.seconds
