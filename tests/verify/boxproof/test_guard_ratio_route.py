"""certify's guard-ratio route (issue 27 item 1): on the Eq. 9 route with the relative guard
``G = gamma V^2 / |x|^2``, a box where ``V > 0`` and the energy's ``q > gamma``
(``|gradV|^2 |x|^2 >= q V^2``, :meth:`~lyapcert.energies.Energy.guard_ratio_lower_bound_casadi`)
has ``|gradV|^2 > G``, so Eq. 9 gives ``Vdot <= -rho`` there.

* the route carries REF, whose ``V`` enclosure is far too loose for ``lb^2 > G`` to be proved
  from two separately bounded sides (the 4-D default left half the box open in 60 s);
* planted (premise): a twisted REF with ``gamma = 1`` has regions where the guard is active
  (``|gradV|^2 |x|^2 < V^2``); no leaf the search proves holds a sampled point of them;
* planted (a lie): the same REF with its ratio declared 1e4 times larger gets leaves proved
  where the guard is active, and the same check finds them: it is the check that would catch a
  wrong derivation.
"""

from __future__ import annotations

import numpy as np
import torch

from lyapcert.dynamics import StableDynamics
from lyapcert.energies import make
from lyapcert.energies.ref import ReshapedEnergyBase
from lyapcert.verify import certify
from tests.helpers import random_energy

BOX = (-2 * np.ones(2), 2 * np.ones(2))


def _guard_violations(field, rep, per_leaf: int = 40) -> int:
    """Sampled points of the leaves proved for the decrease where ``|gradV|^2 <= gamma V^2 / |x|^2``."""
    leaves = rep.leaves
    proved = leaves["proved"].reshape(len(leaves["status"]), -1)[:, 1]
    lo, hi = leaves["lo"][proved], leaves["hi"][proved]
    rng = np.random.default_rng(0)
    P = rng.uniform(np.repeat(lo, per_leaf, axis=0), np.repeat(hi, per_leaf, axis=0))
    P = P[np.linalg.norm(P, axis=1) > rep.r_min]
    X = torch.as_tensor(P, dtype=torch.float64)
    g2 = (field.energy.grad(X) ** 2).sum(-1)
    guard = field.gamma * field.energy(X).detach() ** 2 / (X**2).sum(-1)
    return int((g2 <= guard).sum())


def _twisted_field() -> StableDynamics:
    """REF with weights scaled 3x (sharp rotations) and ``gamma = 1``: about 3% of ``[-2, 2]^2``
    has ``|gradV|^2 |x|^2 < V^2``, where the guard is active."""
    torch.manual_seed(0)
    return StableDynamics(random_energy("ref", 2, 3, 3.0), hidden=[8, 8], gamma=1.0).double()


def test_the_default_ref_field_is_certified_through_the_guard_ratio():
    torch.manual_seed(1)
    V = make("ref", 3)
    field = StableDynamics(V, hidden=[8, 8])
    kw = dict(domain=(-np.ones(3), np.ones(3)), r_min=0.05, time_limit=60, global_route=False)
    rep = certify(V, field, **kw)
    assert rep.certified, rep.verdict
    assert rep.route_counts["decrease"].get("guard_ratio", 0) > 0
    without = certify(V, field, structural_grad_bound=False, max_boxes=2000, critical_points=False, **kw)
    assert "guard_ratio" not in without.route_counts.get("decrease", {})


def test_no_leaf_proved_holds_a_point_where_the_guard_is_active():
    field = _twisted_field()
    X = torch.as_tensor(np.random.default_rng(1).uniform(-2, 2, (20000, 2)))
    ratio = (field.energy.grad(X) ** 2).sum(-1) * (X**2).sum(-1) / field.energy(X).detach() ** 2
    assert float((ratio < 1).double().mean()) > 0.01  # the premise: the guard is active somewhere
    rep = certify(field.energy, field, domain=BOX, r_min=0.05, time_limit=20, global_route=False, max_boxes=20000)
    assert rep.route_counts["decrease"].get("guard_ratio", 0) > 0
    assert _guard_violations(field, rep) == 0


def test_a_lying_guard_ratio_is_caught_by_the_same_check(monkeypatch):
    honest = ReshapedEnergyBase._guard_ratio_lower_bound

    def lying(self, x):
        q, cond = honest(self, x)
        return 1e4 * q, cond

    monkeypatch.setattr(ReshapedEnergyBase, "_guard_ratio_lower_bound", lying)
    field = _twisted_field()
    rep = certify(field.energy, field, domain=BOX, r_min=0.05, time_limit=20, global_route=False, max_boxes=20000)
    assert _guard_violations(field, rep) > 0


def test_a_subclass_s_own_guard_ratio_is_not_taken_on_its_word():
    """A user's subclass of REF declaring a ratio 1e4 times too large: certify uses no structural
    bound of it (only an exact lyapcert family's derivation is trusted), so nothing is proved
    where the guard is active."""
    from lyapcert.energies.ref import ReshapedEnergy

    class Boastful(ReshapedEnergy):
        def _guard_ratio_lower_bound(self, x):
            q, cond = super()._guard_ratio_lower_bound(x)
            return 1e4 * q, cond

    field = _twisted_field()
    boastful = Boastful(2, **field.energy.config).double()
    boastful.load_state_dict(field.energy.state_dict())
    field.energy = boastful
    rep = certify(boastful, field, domain=BOX, r_min=0.05, time_limit=20, global_route=False, max_boxes=20000)
    assert "guard_ratio" not in rep.route_counts.get("decrease", {})
    assert _guard_violations(field, rep) == 0
