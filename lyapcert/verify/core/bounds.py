"""Interval bounds of a batch of boxes for :func:`lyapcert.verify.certify`.

:class:`Bounders` holds the three interval functions of a run (:class:`~lyapcert.verify.
IntervalFunction`, outward rounded) and turns one vectorised pass of each over a batch of
boxes into what the proof needs: a lower bound of ``V``, of ``|gradV|^2`` (from the
enclosure of ``casadi.gradient(V)``, from the energy's structural bound ``|gradV| >= lb``
where ``cond >= 0``, bounded with affine forms, or from the directional derivative along the
gradient at the box's centre, :mod:`~lyapcert.verify.core.directional`) and an upper bound
of ``Vdot``. With ``mean_value``, the centred form
``F(c) + gradF(X) . (X - c)`` is also tried where the evaluator proves ``F`` continuous and
its gradient defined on the box (Lebourg's mean-value theorem; see the module docstring of
:mod:`lyapcert.verify.certify`), and the tighter bound is kept. With ``second_order``, so is
the second-order Taylor form ``F(c) + gradF(c) . d + d^T [H] d / 2`` (:func:`second_order_upper`),
bounded both in the axes of ``x`` and in the eigenbasis of each box's Hessian (the coordinates
of ``F``'s local quadratic form), where the evaluator proves ``F``, its gradient and its
Hessian defined and continuous on the box.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import casadi as ca
import numpy as np

from ..interval import IntervalFunction, i_add, i_dot, i_sq, i_sub, round_down_sum, smooth_softplus
from .directional import DirectionalBound
from .norms import box_near_norm, midpoints
from .problem import Guard, Problem, faithful_sx
from .second_order import TaylorFunction, build_taylor
from .tangent import Plane, two_plane_lower

#: Codes of the bound that proved a condition on a box (:attr:`Boxes.routes`; 0: not proved).
#: ``ROUTE_DIRECTIONAL``: Eq. 9 with ``|gradV|^2 > guard`` from the directional bound
#: (:mod:`~lyapcert.verify.core.directional`) where the other lower bounds fell short.
#: ``ROUTE_GUARD_RATIO``: Eq. 9 with ``|gradV|^2 > gamma V^2 / |x|^2`` from the energy's guard
#: ratio ``q > gamma`` (:meth:`~lyapcert.energies.Energy.guard_ratio_lower_bound_casadi`).
ROUTE_ENCLOSURE, ROUTE_MEAN_VALUE, ROUTE_EQ9, ROUTE_SECOND_ORDER, ROUTE_DIRECTIONAL = 1, 2, 3, 4, 5
ROUTE_GUARD_RATIO = 6
#: ``ROUTE_TANGENT``: ``V > 0`` from the tangent plane at the box's centre, a lower bound of a
#: convex ``V`` on all of ``R^n`` (:meth:`Bounders.energy_bounds`).
ROUTE_TANGENT = 7
#: ``ROUTE_GRAM``: ``V > 0`` from the tangent of a Gram form ``m(x)^T Q m(x)`` in its monomials at
#: the box's centre (:meth:`Bounders.gram_lower`).
ROUTE_GRAM = 8
ROUTE_NAMES = {
    ROUTE_ENCLOSURE: "enclosure",
    ROUTE_MEAN_VALUE: "mean_value",
    ROUTE_EQ9: "eq9",
    ROUTE_SECOND_ORDER: "second_order",
    ROUTE_DIRECTIONAL: "directional",
    ROUTE_GUARD_RATIO: "guard_ratio",
    ROUTE_TANGENT: "tangent",
    ROUTE_GRAM: "gram",
}


@dataclasses.dataclass(frozen=True)
class Bounders:
    """The interval functions of one certify run.

    Attributes:
        energy: ``x -> (V, gradV)``.
        grad_norm: ``x -> (lb, cond)``, the energy's structural bound (``|gradV| >= lb`` where
            ``cond >= 0``), or ``None``.
        vdot: ``x -> Vdot`` (and ``gradient(Vdot)`` with ``mean_value``) for the direct route,
            or ``None``.
        mean_value: whether the centred form is tried.
        energy2, vdot2: ``x -> (F, gradF, hessF)`` of ``V`` and of ``Vdot`` for the
            second-order form, or ``None``.
        value: ``x -> V`` alone (for :meth:`value_bounds`), or ``None``.
        directional: the directional lower bound of ``|gradV|^2`` (a tangent pass of ``V``
            along the gradient at each box's centre, with affine forms;
            :class:`~lyapcert.verify.core.directional.DirectionalBound`), or ``None``.
        convex: ``V`` is convex on ``R^n`` (the caller's word, from the energy's declaration:
            :func:`~lyapcert.verify.globally.families.declares_convex`); then the tangent plane
            at each box's centre bounds ``V`` below on the box (:meth:`energy_bounds`).
        gram: ``(x, c) -> L(x; c)`` with ``V(x) >= L(x; c)`` everywhere, an energy's Gram-form
            bound (:meth:`~lyapcert.energies.sos.SOSEnergy.gram_lower_bound_casadi`, trusted
            from :func:`~lyapcert.verify.globally.families.declares_gram_bound`), or ``None``.
    """

    energy: IntervalFunction
    grad_norm: IntervalFunction | None
    vdot: IntervalFunction | None
    mean_value: bool
    energy2: TaylorFunction | None = None
    vdot2: TaylorFunction | None = None
    value: IntervalFunction | None = None
    directional: DirectionalBound | None = None
    convex: bool = False
    gram: IntervalFunction | None = None

    @classmethod
    def build(
        cls,
        prob: Problem,
        structural: tuple[Any, ...] | None,
        direct: bool,
        affine: bool,
        mean_value: bool,
        smooth: bool,
        second_order: bool | str = False,
        value: bool = False,
        domain: tuple[np.ndarray, np.ndarray] | None = None,
        directional: bool = False,
        convex: bool = False,
        gram: bool = False,
    ) -> tuple[Bounders, int]:
        """The interval functions of ``prob``, and how many softplus terms of ``V`` were
        rewritten as ``log1p(exp(z))`` (``smooth``; the same function, a smooth derivative).

        ``structural``: the energy's ``(lb, cond)`` expressions of ``prob.x``, bounded with
        affine forms (the evaluator's intervals are never wider than plain ones, and on the
        4-D REF default the forms prove ``lb > 0`` on 70% of boxes of a twentieth of the
        domain's side against 34%, at 3x the cost of a pass run only where the gradient's
        enclosure fell short). ``direct``: also bound ``Vdot``. ``second_order``: also build
        the functions of the second-order form (of ``V``, and of ``Vdot`` with ``direct``);
        ``"auto"``: each only where its program is short beside the first-order one's
        (:func:`~lyapcert.verify.core.second_order.build_taylor`). ``value``: also build ``x -> V`` alone (with
        ``affine``). ``domain``: the box ``(lo, hi)`` every bounded box lies in (lets the
        second-order form enclose the Hessian entries constant on it once, see
        :class:`TaylorFunction`). ``directional``: also build the directional bound of
        ``|gradV|^2`` (:meth:`directional_grad_sq_lower`; the tangent pass always with affine
        forms, which it needs to be tight). ``convex``: ``V`` is convex (see the attribute).
        ``gram``: build the energy's Gram-form bound (see the attribute).
        """
        with faithful_sx():
            b, n = cls._build(prob, structural, direct, affine, mean_value, smooth, second_order, value, domain)
            if directional:
                b = dataclasses.replace(b, directional=DirectionalBound(b.energy.fn(prob.x)[0], prob.x, affine=True))
            g = None
            if gram:
                xc = ca.SX.sym("xc", 2 * prob.n)
                L = prob.energy.gram_lower_bound_casadi(xc[: prob.n], xc[prob.n :])
                g = IntervalFunction(ca.Function("certify_V_gram", [xc], [L]), affine=True)
            return dataclasses.replace(b, convex=convex, gram=g), n

    @classmethod
    def _build(
        cls,
        prob: Problem,
        structural: tuple[Any, ...] | None,
        direct: bool,
        affine: bool,
        mean_value: bool,
        smooth: bool,
        second_order: bool | str,
        value: bool,
        domain: Any,
    ) -> tuple[Bounders, int]:
        x = prob.x
        V_expr, grad_expr = prob.V, prob.gradV
        n_softplus = 0
        if smooth:
            V_smooth, n_softplus = smooth_softplus(ca.Function("V", [x], [prob.V]))
            if n_softplus:
                V_expr = V_smooth(x)
                grad_expr = ca.gradient(V_expr, x)
        energy = IntervalFunction(ca.Function("certify_V", [x], [V_expr, grad_expr]), affine=affine)
        grad_norm = None
        if structural is not None:  # (lb, cond), or (lb, cond, q, q_cond) with the guard ratio's bound
            outs = list(structural)
            grad_norm = IntervalFunction(ca.Function("certify_grad_lb", [x], outs), affine=True)
        vdot_expr = prob.Vdot
        vdot = None
        if direct:
            assert vdot_expr is not None  # the callers ask for the direct route only with a field
            outs = [vdot_expr] + ([ca.gradient(vdot_expr, x)] if mean_value else [])
            vdot = IntervalFunction(ca.Function("certify_Vdot", [x], outs), affine=affine)
        energy2 = build_taylor("certify_V2", V_expr, x, second_order, energy, domain)
        vdot2 = build_taylor("certify_Vdot2", vdot_expr, x, second_order, vdot, domain) if vdot is not None else None
        value_fn = IntervalFunction(ca.Function("certify_V_value", [x], [V_expr]), affine=affine) if value else None
        return cls(energy, grad_norm, vdot, mean_value, energy2, vdot2, value_fn), n_softplus

    def value_bounds(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper bounds of ``V`` on the boxes ``(B, n)`` from ``x -> V`` alone (``value``;
        ``-inf`` / ``inf`` where not defined), tightened by the second-order form (``energy2``)
        on the boxes where ``V > 0`` is not proved."""
        assert self.value is not None, "built without value=True"
        r = self.value(lo.T, hi.T)
        ok = r.defined[0][0]
        v_lo, v_hi = np.where(ok, r.lo[0][0], -np.inf), np.where(ok, r.hi[0][0], np.inf)
        if self.gram is not None:
            v_lo = self._raise_by_gram(lo, hi, v_lo, np.zeros(lo.shape[0], dtype=np.int8), np.arange(lo.shape[0]))
        if self.convex:  # the tangent plane at the centre (_tangent_lower), from x -> (V, gradV) there
            c = midpoints(lo, hi)
            rc = self.energy(c.T, c.T)
            v_lo = self._tangent_lower(rc, 0, lo, hi, c, v_lo, np.zeros(lo.shape[0], dtype=np.int8))
        rows = np.flatnonzero(~(v_lo > 0))
        if self.energy2 is not None and rows.size:
            l2, h2 = self.energy2.bounds(lo[rows], hi[rows])
            v_lo[rows], v_hi[rows] = np.maximum(v_lo[rows], l2), np.minimum(v_hi[rows], h2)
        return v_lo, v_hi

    def centred_form(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, ...]:
        """The parts of the centred form of ``V`` on each box ``(B, n)``: the box's centre ``c``,
        the enclosure ``[vc_lo, vc_hi]`` of ``V(c)``, the enclosure ``[G_lo, G_hi]`` (``(n, B)``)
        of ``gradV`` on the box, and where they may be used (``ok``: ``V`` continuous and
        ``gradV`` defined on the box, ``V(c)`` defined; Lebourg's mean-value theorem, as in
        :meth:`energy_bounds`). For every ``x`` in any part ``Q`` of a usable box, ``V(x)`` lies
        in ``[vc] + [G] . (Q - c)`` (:func:`centred_bounds`)."""
        B = lo.shape[0]
        r, c = self._evaluate(self.energy, lo, hi, centres=True)
        assert c is not None  # evaluated with the centres
        G_lo, G_hi = r.lo[1][:, :B], r.hi[1][:, :B]
        ok = r.defined[0][0, :B] & r.continuous[0][0, :B] & r.defined[1][:, :B].all(axis=0) & r.defined[0][0, B:]
        return c, r.lo[0][0, B:], r.hi[0][0, B:], G_lo, G_hi, ok

    def energy_bounds(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, ...]:
        """On the boxes ``(B, n)``: a lower bound of ``V`` (``-inf`` where not defined), its
        route code, a lower bound of ``|gradV|^2`` from the gradient's enclosure, whether
        ``gradV`` is defined on each box, and an upper bound of ``V`` (``inf`` where not
        defined). The second-order form (``energy2``) is only evaluated on the boxes where the
        cheaper bounds do not prove ``V > 0``."""
        B = lo.shape[0]
        r, c = self._evaluate(self.energy, lo, hi, centres=self.mean_value or self.convex)
        v_lo = r.lo[0][0, :B]
        v_def = r.defined[0][0, :B]
        G_lo, G_hi = r.lo[1][:, :B], r.hi[1][:, :B]
        g_def = r.defined[1][:, :B].all(axis=0)
        route = np.full(B, ROUTE_ENCLOSURE, dtype=np.int8)
        if self.mean_value:
            mv_ok = v_def & r.continuous[0][0, :B] & g_def & r.defined[0][0, B:]
            ml, mh = _mean_value_form(r.lo[0][0, B:], r.hi[0][0, B:], G_lo, G_hi, lo, hi, c)
            better = mv_ok & (ml > v_lo)
            v_lo = np.where(better, ml, v_lo)
            route[better] = ROUTE_MEAN_VALUE
        if self.convex:
            assert c is not None  # evaluated with the centres
            v_lo = self._tangent_lower(r, B, lo, hi, c, v_lo, route)
        if self.gram is not None:
            v_lo = self._raise_by_gram(lo, hi, v_lo, route, np.flatnonzero(~(v_lo > 0)))
        v_hi = np.where(v_def, r.hi[0][0, :B], np.inf)
        if self.mean_value:  # the form's upper end too: it sets the relative guard's bound (gamma v_hi^2 / |x|^2)
            v_hi = np.where(mv_ok, np.minimum(v_hi, mh), v_hi)
        v_lo = np.where(v_def, v_lo, -np.inf)
        rows = np.flatnonzero(~(v_lo > 0))  # the second-order form where the others leave V > 0 open
        if self.energy2 is not None and rows.size:
            l2, h2 = self.energy2.bounds(lo[rows], hi[rows])
            better = l2 > v_lo[rows]
            v_lo[rows[better]] = l2[better]
            route[rows[better]] = ROUTE_SECOND_ORDER
            v_hi[rows] = np.minimum(v_hi[rows], h2)
        return v_lo, route, _grad_sq_lower(G_lo, G_hi), g_def, v_hi

    def structural_grad_sq_lower(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``|gradV|^2 >= lb^2`` from the energy's ``(lb, cond)``: the lower bound, rounded
        down, and where it applies on the whole box (``cond >= 0`` and ``lb > 0`` there)."""
        sq_lo, ok, _ = self.structural_bounds(lo, hi)
        return sq_lo, ok

    def structural_bounds(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One pass of the energy's structural bounds on the boxes: :meth:`structural_grad_sq_lower`'s
        ``(sq_lo, ok)`` and a lower bound ``q_lo`` of the guard ratio ``q`` (``|gradV|^2 |x|^2 >=
        q V^2``, :meth:`~lyapcert.energies.Energy.guard_ratio_lower_bound_casadi`) where ``cond >= 0``
        (the ratio's own condition) and ``q`` are defined on the whole box, ``-inf`` elsewhere or
        without the ratio."""
        assert self.grad_norm is not None, "built without the energy's structural bound"
        r = self.grad_norm(lo.T, hi.T)
        lb_lo, cond_lo = r.lo[0][0], r.lo[1][0]
        cond_ok = r.defined[1][0] & (cond_lo >= 0)
        ok = r.defined[0][0] & cond_ok & (lb_lo > 0)
        sq_lo, _ = i_sq(np.where(ok, lb_lo, 0.0), np.where(ok, lb_lo, 0.0))
        q_lo = np.full(lo.shape[0], -np.inf)
        if len(r.lo) > 2:
            q_ok = r.defined[2][0] & r.defined[3][0] & (r.lo[3][0] >= 0)
            q_lo = np.where(q_ok, r.lo[2][0], -np.inf)
        return np.where(ok, sq_lo, 0.0), ok, q_lo

    def directional_grad_sq_lower(self, lo: np.ndarray, hi: np.ndarray, need: np.ndarray) -> np.ndarray:
        """A lower bound of ``|gradV|^2`` on each box from the directional derivative along the
        gradient at its centre (0 where it gives none, or where it was not tried: it is tried
        where it has paid at the box's width, see :class:`~lyapcert.verify.core.directional.
        DirectionalBound`); ``need``: the value it must exceed to be of use on each box."""
        assert self.directional is not None, "built without directional=True"
        return self.directional.grad_sq_lower(lo, hi, need)

    def vdot_upper(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """On the boxes: an upper bound of ``Vdot`` (``inf`` where not defined) and its route code
        (the second-order form only where the cheaper bounds do not prove ``Vdot < 0``)."""
        B = lo.shape[0]
        assert self.vdot is not None, "built without direct=True"
        r, c = self._evaluate(self.vdot, lo, hi)
        d_hi = r.hi[0][0, :B]
        d_def = r.defined[0][0, :B]
        route = np.full(B, ROUTE_ENCLOSURE, dtype=np.int8)
        if self.mean_value:
            g_def = r.defined[1][:, :B].all(axis=0)
            valid = d_def & r.continuous[0][0, :B] & g_def & r.defined[0][0, B:]
            _, mh = _mean_value_form(r.lo[0][0, B:], r.hi[0][0, B:], r.lo[1][:, :B], r.hi[1][:, :B], lo, hi, c)
            better = valid & (mh < d_hi)
            d_hi = np.where(better, mh, d_hi)
            route[better] = ROUTE_MEAN_VALUE
        d_hi = np.where(d_def, d_hi, np.inf)
        rows = np.flatnonzero(~(d_hi < 0))  # the second-order form where the others leave Vdot < 0 open
        if self.vdot2 is not None and rows.size:
            _, h2 = self.vdot2.bounds(lo[rows], hi[rows])
            better = h2 < d_hi[rows]
            d_hi[rows[better]] = h2[better]
            route[rows[better]] = ROUTE_SECOND_ORDER
        return d_hi, route

    def gram_lower(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """The Gram-form bound ``min_box L(x; c)`` with ``c`` the box's centre (degenerate input,
        affine forms over the box): a lower bound of ``V`` on each box (``-inf`` where not defined)."""
        assert self.gram is not None, "built without gram=True"
        c = midpoints(lo, hi)
        r = self.gram(np.concatenate([lo, c], axis=1).T, np.concatenate([hi, c], axis=1).T)
        return np.where(r.defined[0][0], r.lo[0][0], -np.inf)

    def _raise_by_gram(
        self, lo: np.ndarray, hi: np.ndarray, v_lo: np.ndarray, route: np.ndarray, rows: np.ndarray
    ) -> np.ndarray:
        """``v_lo`` raised to the Gram-form bound on ``rows`` where it is higher (``route`` set)."""
        if not rows.size:
            return v_lo
        g = self.gram_lower(lo[rows], hi[rows])
        better = g > v_lo[rows]
        v_lo = v_lo.copy()
        v_lo[rows[better]] = g[better]
        route[rows[better]] = ROUTE_GRAM
        return v_lo

    def _tangent_lower(
        self, r: Any, k: int, lo: np.ndarray, hi: np.ndarray, c: np.ndarray, v_lo: np.ndarray, route: np.ndarray
    ) -> np.ndarray:
        """``v_lo`` raised (``route`` set in place) where tangent planes of the convex ``V`` give
        more (:mod:`lyapcert.verify.core.tangent`): the plane at the centre ``c`` (``V(c)`` and
        ``gradV(c)`` enclosed on the degenerate box ``[c, c]``, columns ``k:`` of ``r``), and
        where that leaves ``V > 0`` open, the pair of it and the plane at the vertex that
        minimises it. A plane is used only where ``V`` and ``gradV`` are defined at its point
        and no discontinuous operation of the gradient's graph is undecided there (so the
        graph's derivative is the gradient of the C1 energy)."""
        first, ok = _plane(r, k, c)
        tl, _ = _mean_value_form(first.v_lo, r.hi[0][0, k:], first.g_lo, first.g_hi, lo, hi, c)
        tl = np.where(ok, tl, -np.inf)
        rows = np.flatnonzero(ok & ~(np.fmax(tl, v_lo) > 0))
        if rows.size:
            first = Plane(first.p[rows], first.v_lo[rows], first.g_lo[:, rows], first.g_hi[:, rows])
            vert = first.minimising_vertex(lo[rows], hi[rows])
            second, ok2 = _plane(self.energy(vert.T, vert.T), 0, vert)
            pair = two_plane_lower(first, second, lo[rows], hi[rows])
            tl[rows] = np.where(ok2, np.fmax(tl[rows], pair), tl[rows])
        better = tl > v_lo
        route[better] = ROUTE_TANGENT
        return np.where(better, tl, v_lo)

    def _evaluate(
        self, F: IntervalFunction, lo: np.ndarray, hi: np.ndarray, centres: bool | None = None
    ) -> tuple[Any, np.ndarray | None]:
        """One interval pass of ``F`` over the boxes ``(B, n)`` -- followed, with the mean-value
        form (or ``centres``), by their centres as degenerate boxes (columns ``B:``); returns
        the result and the centres (``None`` without them)."""
        if not (self.mean_value if centres is None else centres):
            return F(lo.T, hi.T), None
        c = midpoints(lo, hi)
        return F(np.concatenate([lo, c]).T, np.concatenate([hi, c]).T), c


def _mean_value_form(fc_lo, fc_hi, G_lo, G_hi, lo, hi, c):
    """``f(c) + G . (X - c)`` as an interval; ``G``: ``(n, B)`` gradient bounds on the box."""
    dl, dh = i_sub(lo.T, hi.T, c.T, c.T)
    sl, sh = i_dot(G_lo, G_hi, dl, dh)
    return i_add(fc_lo, fc_hi, sl, sh)


def centred_bounds(
    vc_lo: np.ndarray,
    vc_hi: np.ndarray,
    G_lo: np.ndarray,
    G_hi: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    c: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """``[vc] + [G] . ([lo, hi] - c)`` rounded outward, row by row: bounds of ``V`` on the boxes
    ``[lo, hi]`` (``(B, n)``), each a part of a box with centre ``c`` on which ``[G]`` (``(n, B)``)
    encloses ``gradV`` and ``[vc]`` encloses ``V(c)`` (:meth:`Bounders.centred_form`)."""
    return _mean_value_form(vc_lo, vc_hi, G_lo, G_hi, lo, hi, c)


def _plane(r: Any, k: int, p: np.ndarray) -> tuple[Plane, np.ndarray]:
    """The tangent plane at the points ``p`` from the interval result ``r`` of ``x -> (V, gradV)``
    on the degenerate boxes ``[p, p]`` (its columns ``k:``), and where it may be used."""
    ok = r.defined[0][0, k:] & r.defined[1][:, k:].all(axis=0) & r.continuous[1][:, k:].all(axis=0)
    return Plane(p, r.lo[0][0, k:], r.lo[1][:, k:], r.hi[1][:, k:]), ok


def _grad_sq_lower(G_lo: np.ndarray, G_hi: np.ndarray) -> np.ndarray:
    """``|g|^2 >= sum_i mig(g_i)^2``, rounded down."""
    g2 = np.zeros(G_lo.shape[1])
    for i in range(G_lo.shape[0]):
        sq_lo, _ = i_sq(G_lo[i], G_hi[i])
        g2 = round_down_sum(g2 + sq_lo)
    return g2


def guard_upper_bound(guard: Guard, lo: np.ndarray, hi: np.ndarray, v_hi: np.ndarray) -> np.ndarray:
    """An upper bound of the guard ``G`` on each box, given an upper bound ``v_hi`` of ``V``:
    the constant, or ``gamma v_hi^2 / min |x|^2`` for the relative guard (``inf`` on boxes
    that hold the origin or where ``V`` is unbounded), inflated by ``1e-12`` relative
    against the rounding of its four operations."""
    if guard.mode == "absolute":
        return np.full(lo.shape[0], guard.value)
    near = box_near_norm(lo, hi)
    vpos = np.maximum(v_hi, 0.0)
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        q = vpos / near
        g = guard.value * q * q * (1.0 + 1e-12)
    return np.where((near > 0) & np.isfinite(g), g, np.inf)
