"""The conditions the audit searches, their normalised scores and criteria.

Every score is *larger where the condition is worse*, so each search maximises it, and it is
normalised by constants measured on the grid so that it does not change when ``V`` or ``f``
is multiplied by a positive constant or the state is measured in other units:

* ``kappa = median |V(x)| / |x|^2`` over the grid points outside the ball: the curvature of
  a quadratic as large as ``V`` is typically;
* ``nu = median |Vdot(x)| / |x|^2``: a typical decay rate of ``V`` along the field;
* ``G = median |gradV|``, ``F = median |f|``, ``Vtyp = median |V|`` (exact checks).

=================  =============================  ==========================================
condition          score                          counterexample when
=================  =============================  ==========================================
positivity         ``-V / (kappa |x|^2)``         ``score >= -pos_rtol`` (``V`` <= 0 up to
                                                  ``1e-9 kappa |x|^2``), or ``|V(0)| >
                                                  zero_rtol Vtyp`` (exact check)
decrease           ``Vdot / (nu |x|^2)``          ``score >= -dec_rtol`` (``Vdot`` >= 0 up to
                                                  ``1e-9 nu |x|^2``)
critical_point     ``-|gradV| / (kappa |x|)``     ``score >= -crit_rtol`` (``|gradV|`` below
                                                  ``1e-6`` of what the typical quadratic has
                                                  at that radius)
guard              ``log10(G / |gradV|^2)``       ``score > 0`` (``|gradV|^2 < G``: Eq. 5's
                                                  projection no longer guarantees decrease)
equilibrium        ``|f(0)| / F``                 ``score > zero_rtol`` (exact check at 0)
local_positivity   ``-V / (kappa |x|^2)`` on the  ``score >= -pos_rtol``; reports
                   shell ``r_min/100 <= |x| <=    ``c = min V / |x|^2`` (``V >= c |x|^2``)
                   r_min``
growth             ``(Vmax - V) / |Vmax|`` on the ``score >= 0``: ``V`` on the far shell not
                   shell ``|x| = far_factor R``   above ``Vmax``, the largest ``V`` found on
                                                  the box (``R``: farthest box corner)
finite             ``1`` where ``V``, ``gradV``,  any non-finite value on the grid
                   ``f`` or ``Vdot`` is not finite
=================  =============================  ==========================================

Why ``Vdot / (nu |x|^2)`` and not the cosine ``Vdot / (|gradV| |f|)``: the cosine saturates at
``-1`` wherever ``f`` is anti-parallel to ``gradV`` (e.g. ``f = -x`` with ``V = |x|^2``), so a
narrow violation on a broad hump (the needle test) leaves no slope for the grid ranking or
for IPOPT to follow; ``Vdot / |x|^2`` keeps that slope and is smooth away from the target.
Why ``|gradV| / (kappa |x|)`` for critical points: it has the same value at a spurious minimum
(``gradV = 0``, ``V > 0``) and where ``V`` and ``gradV`` vanish together (the paper-faithful
REF's sphere, where ``|gradV|^2 / V`` would be ``0 / 0``).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

CONDITIONS = (
    "positivity",
    "decrease",
    "critical_point",
    "guard",
    "equilibrium",
    "local_positivity",
    "growth",
    "finite",
)

#: Conditions that need a field; ``guard`` needs a field exposing ``.guard`` (StableDynamics).
NEEDS_FIELD = ("decrease", "guard", "equilibrium")


@dataclasses.dataclass(frozen=True)
class Tolerances:
    """The relative tolerances of the criteria (the audit options of the same names)."""

    pos_rtol: float
    dec_rtol: float
    crit_rtol: float
    zero_rtol: float


def describe(name: str, tol: Tolerances, r_min: float, far_factor: float, guard: Any) -> dict[str, Any]:
    """Human-readable description, score, criterion and value of a condition (strings, typed Any: they
    are :class:`ConditionResult`'s keywords)."""
    table = {
        "positivity": (
            "V(x) > 0 for x != 0 on the box outside the ball, and V(0) = 0",
            "-V / (kappa |x|^2)",
            f"V <= {tol.pos_rtol:g} kappa |x|^2 at |x| >= r_min, or |V(0)| > {tol.zero_rtol:g} Vtyp",
            "V",
        ),
        "decrease": (
            "Vdot = gradV . f < 0 on the box outside the ball",
            "Vdot / (nu |x|^2)",
            f"Vdot >= -{tol.dec_rtol:g} nu |x|^2 at |x| >= r_min",
            "Vdot",
        ),
        "critical_point": (
            "gradV(x) != 0 on the box outside the ball (no spurious minimum or saddle)",
            "-|gradV| / (kappa |x|)",
            f"|gradV| <= {tol.crit_rtol:g} kappa |x| at |x| >= r_min",
            "|gradV|",
        ),
        "guard": (
            f"|gradV|^2 >= G ({guard.describe()}) on the box outside the ball (Eq. 5's decrease guarantee holds)"
            if guard is not None
            else "|gradV|^2 >= G",
            "log10(G / |gradV|^2)",
            "|gradV|^2 < G at |x| >= r_min",
            "|gradV|^2",
        ),
        "equilibrium": (
            "f(0) = 0: the target is an equilibrium",
            "|f(0)| / F",
            f"|f(0)| > {tol.zero_rtol:g} F",
            "|f(0)|",
        ),
        "local_positivity": (
            f"V(x) >= c |x|^2 with c > 0 inside the ball (shell {r_min / 100:.3g} <= |x| <= r_min = {r_min:.3g}, "
            "sampled and searched)",
            "-V / (kappa |x|^2)",
            f"V / |x|^2 <= {tol.pos_rtol:g} kappa in the shell",
            "V/|x|^2",
        ),
        "growth": (
            f"V on a far shell |x| >= {far_factor:g} x (farthest box corner), pushed out x10 at a time up to the "
            "limit, exceeds max V on the box (proxy for radial unboundedness)",
            "(Vmax - V) / |Vmax|",
            "V(far shell) <= Vmax",
            "V",
        ),
        "finite": (
            "V, gradV, f and Vdot are finite on the grid",
            "1 where a value is not finite",
            "a non-finite value",
            "nan",
        ),
    }
    d, s, c, v = table[name]
    return {"description": d, "score": s, "criterion": c, "value": v}


@dataclasses.dataclass
class Scales:
    """The normalising constants (see the module docstring), measured over the grid points
    outside the ball; 1 where degenerate, and ``nu``, ``F`` are 1 without a field.
    ``Vmax``: the largest ``V`` on the box (of the grid, raised by the audit's local search)."""

    kappa: float
    nu: float
    G: float
    F: float
    Vtyp: float
    Vmax: float


def _median_positive(a: np.ndarray) -> float:
    """The median of the finite entries; if it is not positive, that of the positive ones; else 1."""
    a = a[np.isfinite(a)]
    if a.size == 0:
        return 1.0
    m = float(np.median(a))
    if not (np.isfinite(m) and m > 0):
        pos = a[a > 0]
        m = float(np.median(pos)) if pos.size else 1.0
    return m


def measure_scales(X: np.ndarray, terms: dict[str, np.ndarray], outside: np.ndarray) -> Scales:
    """The scales of the rows of ``X`` (whose terms are finite); ``outside``: ``|x| >= r_min``."""
    r2 = np.einsum("ij,ij->i", X, X)
    o = outside & (r2 > 0)
    has_field = "f" in terms
    return Scales(
        kappa=_median_positive(np.abs(terms["V"][o]) / r2[o]),
        nu=_median_positive(np.abs(terms["Vdot"][o]) / r2[o]) if has_field else 1.0,
        G=_median_positive(np.linalg.norm(terms["gradV"][o], axis=1)),
        F=_median_positive(np.linalg.norm(terms["f"][o], axis=1)) if has_field else 1.0,
        Vtyp=_median_positive(np.abs(terms["V"][o])),
        Vmax=float(terms["V"].max()) if terms["V"].size else 1.0,
    )


def scores(name: str, X: np.ndarray, terms: dict[str, np.ndarray], sc: Scales, guard: Any) -> np.ndarray:
    """The normalised score of condition ``name`` at the rows of ``X`` (NaN where undefined)."""
    r2 = np.einsum("ij,ij->i", X, X)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        if name in ("positivity", "local_positivity"):
            return -terms["V"] / (sc.kappa * r2)
        if name == "decrease":
            return terms["Vdot"] / (sc.nu * r2)
        if name == "critical_point":
            return -np.linalg.norm(terms["gradV"], axis=1) / (sc.kappa * np.sqrt(r2))
        if name == "guard":
            g2 = np.einsum("ij,ij->i", terms["gradV"], terms["gradV"])
            return np.log10(guard.term(X, terms["V"]) / np.maximum(g2, 1e-300))
        if name == "growth":
            return (sc.Vmax - terms["V"]) / abs(sc.Vmax)
    raise KeyError(name)


def threshold(name: str, tol: Tolerances) -> tuple[float, bool]:
    """``(t, strict)``: a point is a counterexample when ``score >= t`` (``> t`` if strict)."""
    return {
        "positivity": (-tol.pos_rtol, False),
        "local_positivity": (-tol.pos_rtol, False),
        "decrease": (-tol.dec_rtol, False),
        "critical_point": (-tol.crit_rtol, False),
        "guard": (0.0, True),
        "growth": (0.0, False),
        "equilibrium": (tol.zero_rtol, True),
    }[name]


def violates(name: str, s: np.ndarray, tol: Tolerances) -> np.ndarray:
    t, strict = threshold(name, tol)
    s = np.asarray(s, dtype=float)
    with np.errstate(invalid="ignore"):
        return (s > t) if strict else (s >= t)


def values(name: str, X: np.ndarray, terms: dict[str, np.ndarray]) -> np.ndarray:
    """The raw quantity reported with each counterexample of ``name``."""
    if name in ("positivity", "growth"):
        return terms["V"]
    if name == "decrease":
        return terms["Vdot"]
    if name == "critical_point":
        return np.linalg.norm(terms["gradV"], axis=1)
    if name == "guard":
        return np.einsum("ij,ij->i", terms["gradV"], terms["gradV"])
    if name == "local_positivity":
        with np.errstate(divide="ignore", invalid="ignore"):
            return terms["V"] / np.einsum("ij,ij->i", X, X)
    raise KeyError(name)
