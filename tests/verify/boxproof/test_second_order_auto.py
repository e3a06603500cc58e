"""``second_order="auto"`` past 6-D: on for a quadratic ``V`` (its second-order form is exact up to
rounding, the constant Hessian enclosed once), off otherwise; up to 6-D the rule is unchanged."""

from __future__ import annotations

import numpy as np
import torch

from lyapcert.dynamics import StableDynamics
from lyapcert.energies import make
from lyapcert.verify import certify


def _report(name: str, dim: int, **options):
    torch.manual_seed(0)
    V = make(name, dim)
    field = StableDynamics(V, hidden=[8])
    box = (-np.ones(dim), np.ones(dim))
    return certify(V, field, domain=box, r_min=0.2, max_boxes=4096, global_route=False, **options)


def test_a_quadratic_energy_past_six_dimensions_gets_the_second_order_form():
    rep = _report("qf", 7)
    assert rep.settings["second_order"] is True and rep.n_counterexamples == 0


def test_a_non_quadratic_energy_past_six_dimensions_does_not():
    assert _report("neum", 7).settings["second_order"] is False


def test_up_to_six_dimensions_a_well_conditioned_quadratic_keeps_the_first_order_forms():
    assert _report("qf", 3).settings["second_order"] is False
