"""certify's directional bound of ``|gradV|`` (issue 27 item 1): on the Eq. 9 route it only adds
proofs, the report names it, and ``directional=False`` leaves the engine as it was."""

from __future__ import annotations

import numpy as np
import torch

from lyapcert.dynamics import StableDynamics
from lyapcert.energies import make
from lyapcert.verify import certify


def test_the_directional_bound_only_adds_proofs_and_is_reported():
    torch.manual_seed(0)
    V = make("neum", 3)
    field = StableDynamics(V, hidden=[8, 8])
    kw = dict(domain=(-np.ones(3), np.ones(3)), r_min=0.1, max_boxes=4000, time_limit=60, global_route=False)
    with_bound = certify(V, field, **kw)
    without = certify(V, field, directional=False, **kw)
    assert with_bound.certified and without.certified
    assert with_bound.route_counts["decrease"].get("directional", 0) > 0
    assert "directional" not in without.route_counts["decrease"]
    assert with_bound.boxes["evaluated"] <= without.boxes["evaluated"]
    assert with_bound.n_counterexamples == without.n_counterexamples == 0
