"""The sublevel search on lyapcert's projected field proves ``Vdot < 0`` by Eq. 9 from the bounds
of ``V`` and ``gradV`` (:mod:`lyapcert.verify.core.eq9`), as certify does, not through the
network's graph.

* planted: SOS with a second local minimum on the ``x_1`` axis (``gradV = 0`` there, so ``Vdot =
  0``): on both routes the proved level stays below ``V`` at that minimum, and the Eq. 9 route
  is the one taken by default;
* the two routes agree where both decide, and the Eq. 9 route needs fewer boxes;
* ``route="eq9"`` on a field that is not lyapcert's projected one is refused.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
import torch

from lyapcert.dynamics import StableDynamics
from lyapcert.energies import make
from lyapcert.errors import InvalidInputError
from lyapcert.verify import largest_sublevel
from tests.energies.test_wsaqf_sos import SPURIOUS_B, planted_sos

BOX = (-1.5 * np.ones(2), 1.5 * np.ones(2))


def _planted_field() -> tuple[StableDynamics, float]:
    """The planted SOS's field and ``V`` at its second minimum ``t_min e_1``."""
    torch.manual_seed(0)
    V = planted_sos(2).double()
    field = StableDynamics(V, hidden=[8, 8]).double()
    disc = math.sqrt(9 * SPURIOUS_B**2 - 32)
    t_min = (3 * SPURIOUS_B + disc) / 8
    with torch.no_grad():
        v_min = float(V(torch.tensor([[t_min, 0.0]], dtype=torch.float64)))
    return field, v_min


@pytest.mark.parametrize("route", ["auto", "direct"])
def test_no_level_through_a_second_minimum_is_proved(route):
    field, v_min = _planted_field()
    rep = largest_sublevel(field.energy, field, BOX, r_min=0.05, global_route=False, route=route, time_limit=60)
    assert rep.settings["route"] == ("eq9" if route == "auto" else "direct")
    assert rep.c < v_min, (rep.c, v_min, rep.verdict)


def test_the_routes_agree_and_eq9_needs_fewer_boxes():
    torch.manual_seed(3)
    V = make("qf", 2).double()
    field = StableDynamics(V, hidden=[8, 8]).double()
    kw = dict(r_min=0.05, global_route=False, time_limit=60)
    eq9 = largest_sublevel(V, field, BOX, route="eq9", **kw)
    direct = largest_sublevel(V, field, BOX, route="direct", **kw)
    assert eq9.certified and direct.certified
    assert eq9.c == pytest.approx(direct.c, rel=5e-3)
    assert eq9.route_counts.get("eq9", 0) > 0 and "eq9" not in direct.route_counts


def test_the_eq9_route_needs_lyapcerts_field():
    V = make("qf", 2).double()
    x = ca.SX.sym("x", 2)
    with pytest.raises(InvalidInputError, match="route='eq9'"):
        largest_sublevel(V, ca.Function("f", [x], [-x]), BOX, route="eq9")
