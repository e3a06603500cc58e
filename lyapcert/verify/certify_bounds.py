"""Interval bounds of a batch of boxes for :func:`lyapcert.verify.certify`.

:class:`Bounders` holds the three interval functions of a run (:class:`~lyapcert.verify.
IntervalFunction`, outward rounded) and turns one vectorised pass of each over a batch of
boxes into what the proof needs: a lower bound of ``V``, of ``|gradV|^2`` (from the
enclosure of ``casadi.gradient(V)``, or from the energy's structural bound ``|gradV| >= lb``
where ``cond >= 0``) and an upper bound of ``Vdot``. With ``mean_value``, the centred form
``F(c) + gradF(X) . (X - c)`` is also tried where the evaluator proves ``F`` continuous and
its gradient defined on the box (Lebourg's mean-value theorem; see the module docstring of
:mod:`lyapcert.verify.certify`), and the tighter bound is kept.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import casadi as ca
import numpy as np

from .interval import IntervalFunction, i_add, i_dot, i_sq, i_sub, round_down_sum, smooth_softplus
from .norms import midpoints
from .problem import Problem, faithful_sx

#: Codes of the bound that proved a condition on a box (:attr:`Boxes.routes`; 0: not proved).
ROUTE_ENCLOSURE, ROUTE_MEAN_VALUE, ROUTE_EQ9 = 1, 2, 3
ROUTE_NAMES = {ROUTE_ENCLOSURE: "enclosure", ROUTE_MEAN_VALUE: "mean_value", ROUTE_EQ9: "eq9"}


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
    """

    energy: IntervalFunction
    grad_norm: IntervalFunction | None
    vdot: IntervalFunction | None
    mean_value: bool

    @classmethod
    def build(cls, prob: Problem, structural: tuple[Any, Any] | None, direct: bool, affine: bool, mean_value: bool,
              smooth: bool) -> tuple[Bounders, int]:
        """The interval functions of ``prob``, and how many softplus terms of ``V`` were
        rewritten as ``log1p(exp(z))`` (``smooth``; the same function, a smooth derivative).

        ``structural``: the energy's ``(lb, cond)`` expressions of ``prob.x``, bounded with
        plain intervals (the bound is a product of sums, and the affine evaluator's interval
        of a sum is its affine form's range, much wider on wide boxes than the interval
        sum). ``direct``: also bound ``Vdot``.
        """
        with faithful_sx():
            return cls._build(prob, structural, direct, affine, mean_value, smooth)

    @classmethod
    def _build(cls, prob: Problem, structural: tuple[Any, Any] | None, direct: bool, affine: bool, mean_value: bool,
               smooth: bool) -> tuple[Bounders, int]:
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
        if structural is not None:
            lb_expr, cond_expr = structural
            grad_norm = IntervalFunction(ca.Function("certify_grad_lb", [x], [lb_expr, cond_expr]), affine=False)
        vdot = None
        if direct:
            outs = [prob.Vdot] + ([ca.gradient(prob.Vdot, x)] if mean_value else [])
            vdot = IntervalFunction(ca.Function("certify_Vdot", [x], outs), affine=affine)
        return cls(energy, grad_norm, vdot, mean_value), n_softplus

    def energy_bounds(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, ...]:
        """On the boxes ``(B, n)``: a lower bound of ``V`` (``-inf`` where not defined), its
        route code, a lower bound of ``|gradV|^2`` from the gradient's enclosure, whether
        ``gradV`` is defined on each box, and an upper bound of ``V`` (``inf`` where not
        defined)."""
        B = lo.shape[0]
        r, c = self._evaluate(self.energy, lo, hi)
        v_lo = r.lo[0][0, :B]
        v_def = r.defined[0][0, :B]
        G_lo, G_hi = r.lo[1][:, :B], r.hi[1][:, :B]
        g_def = r.defined[1][:, :B].all(axis=0)
        route = np.full(B, ROUTE_ENCLOSURE, dtype=np.int8)
        if self.mean_value:
            mv_ok = v_def & r.continuous[0][0, :B] & g_def & r.defined[0][0, B:]
            ml, _ = _mean_value_form(r.lo[0][0, B:], r.hi[0][0, B:], G_lo, G_hi, lo, hi, c)
            better = mv_ok & (ml > v_lo)
            v_lo = np.where(better, ml, v_lo)
            route[better] = ROUTE_MEAN_VALUE
        v_hi = np.where(v_def, r.hi[0][0, :B], np.inf)
        v_lo = np.where(v_def, v_lo, -np.inf)
        return v_lo, route, _grad_sq_lower(G_lo, G_hi), g_def, v_hi

    def structural_grad_sq_lower(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``|gradV|^2 >= lb^2`` from the energy's ``(lb, cond)``: the lower bound, rounded
        down, and where it applies on the whole box (``cond >= 0`` and ``lb > 0`` there)."""
        r = self.grad_norm(lo.T, hi.T)
        lb_lo, cond_lo = r.lo[0][0], r.lo[1][0]
        ok = r.defined[0][0] & r.defined[1][0] & (cond_lo >= 0) & (lb_lo > 0)
        sq_lo, _ = i_sq(np.where(ok, lb_lo, 0.0), np.where(ok, lb_lo, 0.0))
        return np.where(ok, sq_lo, 0.0), ok

    def vdot_upper(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """On the boxes: an upper bound of ``Vdot`` (``inf`` where not defined) and its route code."""
        B = lo.shape[0]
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
        return np.where(d_def, d_hi, np.inf), route

    def _evaluate(self, F: IntervalFunction, lo: np.ndarray, hi: np.ndarray) -> tuple[Any, np.ndarray | None]:
        """One interval pass of ``F`` over the boxes ``(B, n)`` -- followed, with the mean-value
        form, by their centres as degenerate boxes (columns ``B:``); returns the result and the
        centres (``None`` without the mean-value form)."""
        if not self.mean_value:
            return F(lo.T, hi.T), None
        c = midpoints(lo, hi)
        return F(np.concatenate([lo, c]).T, np.concatenate([hi, c]).T), c


def _mean_value_form(fc_lo, fc_hi, G_lo, G_hi, lo, hi, c):
    """``f(c) + G . (X - c)`` as an interval; ``G``: ``(n, B)`` gradient bounds on the box."""
    dl, dh = i_sub(lo.T, hi.T, c.T, c.T)
    sl, sh = i_dot(G_lo, G_hi, dl, dh)
    return i_add(fc_lo, fc_hi, sl, sh)


def _grad_sq_lower(G_lo: np.ndarray, G_hi: np.ndarray) -> np.ndarray:
    """``|g|^2 >= sum_i mig(g_i)^2``, rounded down."""
    g2 = np.zeros(G_lo.shape[1])
    for i in range(G_lo.shape[0]):
        sq_lo, _ = i_sq(G_lo[i], G_hi[i])
        g2 = round_down_sum(g2 + sq_lo)
    return g2
