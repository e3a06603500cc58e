"""The decrease of lyapcert's projected field on a box by Eq. 9, from bounds of the energy alone.

The field is ``f = o - ReLU(o . gradV + rho) / max(|gradV|^2, G) gradV`` (Eq. 9 with the guard
``G``; ``rho = rho_scale V`` or ``rho_scale |x|^2``). Where the guard is inactive,
``|gradV|^2 > G``, the projection gives ``Vdot = a - ReLU(a + rho) <= -rho`` with ``a = o .
gradV``, so on a box ``Vdot < 0`` follows from

* ``V > 0`` on the box (the interval, mean-value or second-order lower bound of ``V``),
* ``|gradV|^2 > G`` on it: the lower bound of ``|gradV|^2`` (the gradient's enclosure, raised
  by the energy's structural bound where it applies, or by the directional bound) above the
  upper bound of ``G`` (:func:`~lyapcert.verify.core.bounds.guard_upper_bound`), or, for the
  relative guard ``G = gamma V^2 / |x|^2``, the energy's guard ratio ``q > gamma`` on the box
  (``|gradV|^2 |x|^2 >= q V^2 > gamma V^2`` with ``V > 0``, ``|x| > 0`` off the ball), and
* ``rho > 0`` on it: ``V > 0``, or for ``rho = rho_scale |x|^2`` a box without the origin.

No bound of the network ``o`` is needed: that is why this route is cheaper than bounding
``Vdot = gradV . f`` directly, and why the box search (:mod:`lyapcert.verify.boxproof`) and the
sublevel search (:mod:`lyapcert.verify.sublevel`) share it.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from ...energies import Energy
from ...options import Choice, Flag
from .bounds import ROUTE_DIRECTIONAL, ROUTE_EQ9, ROUTE_GUARD_RATIO, Bounders, guard_upper_bound
from .problem import Guard, Problem, faithful_sx

#: How ``Vdot < 0`` is proved (certify's and the sublevel search's option ``route``): ``eq9``
#: for lyapcert's projected field (this module), ``direct`` through the interval of ``Vdot``,
#: ``auto`` the first where it applies.
ROUTES = ("auto", "eq9", "direct")
#: The declaration of that option, shared by certify and the sublevel search (:mod:`lyapcert.options`).
ROUTE_OPTION = Choice(
    "route",
    "auto",
    choices=ROUTES,
    names=True,
    help="how Vdot < 0 is proved: auto takes eq9 for lyapcert's projected fields, direct otherwise",
)
#: The option of the tangent-plane and Gram-form bounds of ``V`` (:mod:`lyapcert.verify.core.tangent`,
#: :meth:`~lyapcert.verify.core.bounds.Bounders.gram_lower`), shared by certify and the sublevel search.
TANGENT_OPTION = Flag(
    "tangent",
    True,
    help="for an energy declared convex (QF, WSAQF, ICNN), also bound V below by its tangent planes at the "
    "box's centre (and its vertex), and an SOS energy by the tangent of its Gram form",
)


@dataclasses.dataclass
class EnergyProof:
    """What the energy's bounds prove on each of ``B`` boxes: ``v_lo`` / ``v_hi`` bound ``V``
    (``v_route``: the form that gave ``v_lo``); ``positive``: ``V > 0`` (or already known);
    ``decrease``: ``Vdot < 0`` by Eq. 9, ``route`` the code of how ``|gradV|^2 > G`` was shown
    (:data:`~lyapcert.verify.core.bounds.ROUTE_NAMES`); ``grad_sq_lo``: the best lower bound of
    ``|gradV|^2`` found (meaningful where the gradient is defined on the box)."""

    v_lo: np.ndarray
    v_hi: np.ndarray
    v_route: np.ndarray
    positive: np.ndarray
    decrease: np.ndarray
    route: np.ndarray
    grad_sq_lo: np.ndarray


@dataclasses.dataclass(frozen=True)
class Eq9Decrease:
    """The Eq. 9 route for a field with guard ``guard`` and ``rho`` quadratic in ``|x|``
    (``rho_quadratic``) or proportional to ``V`` (module docstring)."""

    guard: Guard
    rho_quadratic: bool

    def prove(
        self, bounders: Bounders, lo: np.ndarray, hi: np.ndarray, positive_before: np.ndarray | None = None
    ) -> EnergyProof:
        """Bound ``V`` and ``|gradV|^2`` on the boxes ``(B, n)`` and decide ``V > 0`` and, by Eq. 9,
        ``Vdot < 0``; ``positive_before``: where ``V > 0`` is already proved (a parent's proof
        holds on its parts)."""
        v_lo, v_route, g2_lo, g_ok, v_hi = bounders.energy_bounds(lo, hi)
        positive = v_lo > 0
        if positive_before is not None:
            positive = positive | positive_before
        guard_hi = guard_upper_bound(self.guard, lo, hi, v_hi)
        route = np.full(lo.shape[0], ROUTE_EQ9, dtype=np.int8)
        enclosed = g_ok & (g2_lo > guard_hi)
        ratio = np.zeros(lo.shape[0], dtype=bool)
        if bounders.grad_norm is not None:
            ratio = self._structural(bounders, lo, hi, positive & ~enclosed, g2_lo, g_ok)
            route[ratio & ~enclosed] = ROUTE_GUARD_RATIO
        short = positive & ~(g_ok & (g2_lo > guard_hi)) & ~ratio
        if bounders.directional is not None and np.any(short):  # Cauchy-Schwarz along gradV(centre)
            d2_lo = bounders.directional_grad_sq_lower(lo[short], hi[short], guard_hi[short])
            gain = d2_lo > np.where(g_ok[short], g2_lo[short], 0.0)
            idx = np.flatnonzero(short)[gain]
            g2_lo[idx], g_ok[idx], route[idx] = d2_lo[gain], True, ROUTE_DIRECTIONAL
        contains_origin = np.all((lo <= 0) & (hi >= 0), axis=1)
        rho_positive = ~contains_origin if self.rho_quadratic else positive
        guard_ok = (g_ok & (g2_lo > guard_hi)) | ratio
        return EnergyProof(
            v_lo=v_lo,
            v_hi=v_hi,
            v_route=v_route,
            positive=positive,
            decrease=positive & guard_ok & rho_positive,
            route=route,
            grad_sq_lo=g2_lo,
        )

    def _structural(
        self,
        bounders: Bounders,
        lo: np.ndarray,
        hi: np.ndarray,
        short: np.ndarray,
        g2_lo: np.ndarray,
        g_ok: np.ndarray,
    ) -> np.ndarray:
        """Where ``short`` (``V > 0`` proved, the gradient's enclosure short of the guard), raise
        ``g2_lo`` and ``g_ok`` (in place) to the energy's structural bound where it applies on
        the box. Returns where the energy's guard ratio proves ``|gradV|^2 > gamma V^2 / |x|^2``:
        ``q > gamma`` on the box (the relative guard; with ``V > 0`` on it, which ``short``
        implies, ``|gradV|^2 |x|^2 >= q V^2 > gamma V^2``, and ``|x| > 0`` outside the ball)."""
        ratio = np.zeros(lo.shape[0], dtype=bool)
        if not np.any(short):
            return ratio
        s2_lo, s_ok, q_lo = bounders.structural_bounds(lo[short], hi[short])
        g2_lo[short] = np.where(s_ok, np.maximum(np.where(g_ok[short], g2_lo[short], 0.0), s2_lo), g2_lo[short])
        g_ok[short] |= s_ok
        if self.guard.mode == "relative":
            ratio[short] = q_lo > self.guard.value
        return ratio


def structural_grad_bound(prob: Problem, guard: Guard | None = None, trusted: bool = True) -> tuple[Any, ...] | None:
    """The energy's ``(lb, cond)``, ``|gradV| >= lb`` where ``cond >= 0``, as expressions of
    ``prob.x``: only for a lyapcert Energy that declares it (``has_gradient_norm_bound``) and
    that the caller trusts (``trusted``: an exact lyapcert family, whose derivation is argued
    and tested here, :func:`~lyapcert.verify.globally.families.exact_family`; a subclass's or a
    user's own bound is a claim the proof would rest on unchecked); with a relative ``guard``
    and the energy's guard ratio (``|gradV|^2 |x|^2 >= q V^2`` where ``q_cond >= 0``),
    ``(lb, cond, q, q_cond)``."""
    energy = prob.energy
    if trusted and isinstance(energy, Energy) and energy.has_gradient_norm_bound:
        with faithful_sx():
            lb, cond = energy.gradient_norm_lower_bound_casadi(prob.x)
            ratio = energy.guard_ratio_lower_bound_casadi(prob.x) if guard and guard.mode == "relative" else None
        return (lb, cond) if ratio is None else (lb, cond, *ratio)
    return None
