"""What :func:`~lyapcert.verify.certify` proves and how: the conditions, the route of the decrease
(Eq. 9 for lyapcert's projected field, else the direct bound of ``Vdot``), the ``auto`` options
resolved, and the energy's structural bounds of ``|gradV|`` (the bound ``lb`` and, with the
relative guard, the guard ratio ``q``; the soundness of each is argued in the module docstring
of :mod:`lyapcert.verify.boxproof.proof`, "The guard test").
"""

from __future__ import annotations

import dataclasses
from typing import Any

import casadi as ca
import numpy as np

from ...errors import InvalidInputError
from ..core.eq9 import structural_grad_bound
from ..core.preconditions import projected_field_check
from ..core.problem import Guard, Problem
from ..globally.families import exact_family

#: ``second_order="auto"`` is on up to this dimension, for an ill-conditioned quadratic ``V`` or
#: ``Vdot`` (a constant Hessian whose eigenvalues' magnitudes span more than this ratio).
SECOND_ORDER_MAX_DIM = 6
SECOND_ORDER_CONDITION = 100.0
SECOND_ORDER_GRAPH_MAX = 5000


@dataclasses.dataclass
class Plan:
    """What is proved and how: the conditions, the route of the decrease (``"eq9"`` or
    ``"direct"``; ``"direct"`` also without a field), its text per condition, the field's guard
    and ``rho`` (Eq. 9 only) and the energy's structural ``(lb, cond)`` expressions or ``None``."""

    conditions: list[str]
    route: str
    routes: dict[str, str]
    guard: Guard | None
    rho_quadratic: bool
    structural: tuple[Any, ...] | None


def make_plan(inputs: Any) -> Plan:
    """Choose the route for certify's resolved ``inputs`` (and resolve the ``auto`` options
    ``affine``, ``mean_value`` and ``second_order`` in place)."""
    prob, opt = inputs.prob, inputs.opt
    conditions = ["positivity"] + (["decrease"] if prob.has_field else [])
    eq9_ok, eq9_why = projected_field_check(prob)
    route = opt["route"]
    if route == "eq9" and not eq9_ok:
        raise InvalidInputError(f"route='eq9' needs a lyapcert StableDynamics field on the certified energy: {eq9_why}")
    if route == "auto":
        route = "eq9" if eq9_ok else "direct"
    structural = None
    if prob.has_field and route == "eq9" and opt["structural_grad_bound"]:
        trusted = exact_family(prob.energy) is not None
        structural = structural_grad_bound(prob, prob.guard if eq9_ok else None, trusted)
    if opt["affine"] == "auto":  # affine forms tighten the gradient's enclosure, unneeded with a structural bound
        opt["affine"] = structural is None
    if opt["mean_value"] == "auto":
        opt["mean_value"] = not opt["affine"]
    if opt["second_order"] == "auto" and prob.n > SECOND_ORDER_MAX_DIM:
        # a quadratic V: its second-order form is exact up to rounding, with the constant Hessian enclosed
        # once per run, where the interval of x^T P x near the ball needs millions of boxes (8-D QF: 98.4%
        # proved in 316 s without it, certified in 10.7 s with it)
        opt["second_order"] = constant_hessian(prob.V, prob.x) is not None
    if opt["second_order"] == "auto":
        opt["second_order"] = prob.n <= SECOND_ORDER_MAX_DIM and any(
            ill_conditioned_quadratic(e, prob.x)
            for e in (prob.V, prob.Vdot if route == "direct" else None)
            if e is not None
        )
    guard = prob.guard if eq9_ok else None
    rho_quadratic = bool(eq9_ok and prob.field.rho_mode == "quadratic")
    if prob.has_field and route == "direct" and prob.torch_field and not eq9_ok:
        inputs.notes.append(f"decrease: Eq. 9 does not apply ({eq9_why}); Vdot is bounded directly")
    routes = _route_texts(
        prob, route, guard, rho_quadratic, structural is not None, opt["mean_value"], opt["second_order"]
    )
    if structural is not None and len(structural) > 2:
        assert guard is not None  # the ratio is asked for only with the field's relative guard
        routes["decrease"] += (
            f", and its guard ratio |gradV|^2 |x|^2 >= q V^2 against gamma = {guard.value:g} "
            f"({type(prob.energy).__name__}.guard_ratio_lower_bound_casadi)"
        )
    return Plan(conditions, route, routes, guard, rho_quadratic, structural)


def ill_conditioned_quadratic(expr: Any, x: Any) -> bool:
    """Whether the SX expression ``expr`` of ``x`` has a constant Hessian (a quadratic) whose
    eigenvalues' magnitudes span more than :data:`SECOND_ORDER_CONDITION` (or hold a 0).

    A heuristic that chooses a bound, not a bound: the Hessian is built with CasADi's
    simplification on, which folds the ``0 * x`` terms of the faithful graph's derivative. A
    graph longer than :data:`SECOND_ORDER_GRAPH_MAX` instructions is not a quadratic worth it
    (and its Hessian would take seconds to build), so it is not looked at."""
    Hn = constant_hessian(expr, x)
    if Hn is None:
        return False
    ev = np.abs(np.linalg.eigvalsh(0.5 * (Hn + Hn.T)))
    return bool(ev.max() > SECOND_ORDER_CONDITION * ev.min())


def constant_hessian(expr: Any, x: Any) -> np.ndarray | None:
    """The Hessian of the SX expression ``expr`` of ``x`` where it is constant and finite (a
    quadratic), else ``None``; a graph longer than :data:`SECOND_ORDER_GRAPH_MAX` instructions
    is not looked at (``None``). A heuristic that chooses a bound, not a bound."""
    if ca.Function("expr", [x], [expr]).n_instructions() > SECOND_ORDER_GRAPH_MAX:
        return None
    H, _ = ca.hessian(expr, x)
    if ca.depends_on(H, x):
        return None
    Hn = np.array(ca.Function("hessian", [x], [H])(np.zeros(x.numel())), dtype=float)
    return Hn if np.all(np.isfinite(Hn)) else None


def _route_texts(
    prob: Problem,
    route: str,
    guard: Guard | None,
    rho_quadratic: bool,
    structural: bool,
    mean_value: bool,
    second_order: bool = False,
) -> dict[str, str]:
    """How each condition is proved, for the report."""
    with_mv = (" and its mean-value form" if mean_value else "") + (
        " and its second-order form" if second_order else ""
    )
    routes = {"positivity": "V > 0 from the interval of V" + with_mv}
    if not prob.has_field:
        return routes
    if route == "eq9":
        assert guard is not None  # the eq9 route is taken only with the field's guard (projected_field_check)
        routes["decrease"] = (
            f"Eq. 9: V > 0 and |gradV|^2 > G ({guard.describe()}) give Vdot = a - ReLU(a + rho) <= -rho < 0 "
            f"(rho = {prob.field.rho_scale:g} {'|x|^2' if rho_quadratic else 'V'})"
        )
    else:
        routes["decrease"] = "Vdot < 0 from the interval of Vdot = gradV . f" + with_mv
    if structural:
        routes["decrease"] += (
            "; |gradV| is also bounded below by the energy's structural bound "
            f"({type(prob.energy).__name__}.gradient_norm_lower_bound_casadi)"
        )
    return routes
