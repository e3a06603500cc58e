"""Sum-of-squares bounds of ``V`` on the box's faces in the sublevel search
(:mod:`lyapcert.verify.sublevel.sos`).

* soundness: every face's proved floor, and the report's lower bound of ``V`` on the boundary,
  lie below ``V`` sampled on that face (an asymmetric box, whose faces differ: a floor given to
  the wrong face would exceed the samples of the low one);
* the search takes them by default for an SOS energy past 2-D and says so in the report;
* ``face_sos=True`` on an energy the certificate cannot be trusted for is refused.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lyapcert.dynamics import StableDynamics
from lyapcert.energies import make
from lyapcert.errors import InvalidInputError
from lyapcert.verify import largest_sublevel
from lyapcert.verify.sublevel.sos import sos_face_floors
from tests.helpers import random_energy

LO, HI = np.array([-0.4, -1.0, -1.2, -0.9]), np.array([1.5, 0.8, 1.0, 0.7])


def _field(seed: int = 0) -> StableDynamics:
    torch.manual_seed(seed)
    V = random_energy("sos", 4, seed, weight_scale=1.2, degree=2).double()
    return StableDynamics(V, hidden=[8]).double()


def _face_min(V, axis: int, value: float, k: int = 40_000) -> float:
    X = np.random.default_rng(axis).uniform(LO, HI, (k, LO.size))
    X[:, axis] = value
    with torch.no_grad():
        return float(V(torch.tensor(X)).min())


def test_each_face_floor_is_below_v_on_that_face():
    V = _field().energy
    floors = sos_face_floors(V, LO, HI)
    assert len(floors) == 2 * LO.size
    mins = [_face_min(V, f.axis, f.value) for f in floors]
    for f, m in zip(floors, mins, strict=True):
        assert np.isfinite(f.bound.lower) and f.bound.lower <= m
    assert max(mins) > 2 * min(mins)  # the faces differ, so a floor on the wrong face would show


def test_the_search_uses_them_soundly():
    field = _field()
    kw = dict(r_min=0.05, global_route=False, time_limit=4, max_boxes=3000, volume_boxes=0)
    with_sos = largest_sublevel(field.energy, field, (LO, HI), face_sos="auto", **kw)
    without = largest_sublevel(field.energy, field, (LO, HI), face_sos=False, **kw)
    assert "boundary" in with_sos.routes and "boundary" not in without.routes
    assert sum(n.startswith("face ") and "sum-of-squares certificate" in n for n in with_sos.notes) == 2 * LO.size
    low = min(_face_min(field.energy, i, v) for i in range(LO.size) for v in (LO[i], HI[i]))
    assert with_sos.boundary_min["lower"] <= low


def test_face_sos_true_needs_an_sos_energy():
    V = make("qf", 4).double()
    field = StableDynamics(V, hidden=[8]).double()
    with pytest.raises(InvalidInputError, match="face_sos=True"):
        largest_sublevel(V, field, (LO, HI), face_sos=True, time_limit=5)
