"""Proved lower bounds of a polynomial on a box by a sum-of-squares (Putinar) certificate.

Interval bounds of a polynomial on a box of dimension 7 (a face of an 8-D box) are loose: the
cancellations of ``m^T Q m`` are lost, and bisection does not cure it before the budget runs
out. A sum-of-squares certificate keeps them. With the box written as ``x = c + h y``, ``|y_j|
<= 1`` (``h_j = 0`` on an axis the box fixes, a face), and ``p(y) = V(c + h y)`` of degree
``2d``, the semidefinite program (solved in float64 by Clarabel through cvxpy)

    maximise t  subject to  p(y) - t = m_d(y)^T G_0 m_d(y) + sum_j (1 - y_j^2) m_{d-1}(y)^T G_j m_{d-1}(y),
    G_0, G_j positive semidefinite

(``m_k`` every monomial of the free ``y`` of degree ``0..k``) proposes ``t`` and the ``G``. Nothing
of the solver is trusted. Each ``G`` is replaced by ``G~ = L L^T`` with ``L`` the solver's factor
rounded to integers times ``2^-s``: positive semidefinite *by construction*, for every ``L``,
so no eigenvalue test is needed. The residual

    r(y) = p(y) - t - m_d^T G~_0 m_d - sum_j (1 - y_j^2) m_{d-1}^T G~_j m_{d-1}

is then computed in exact rational arithmetic (``p``'s coefficients from the stored float64
weights and the box's corners, which are dyadic rationals, exactly), and on the box

    p(y) - t = (sum of squares >= 0) + sum_j (1 - y_j^2 >= 0)(sum of squares >= 0) + r(y) >= -sum_g |r_g|

since ``|y^g| <= 1``. So ``p >= t - sum_g |r_g|`` on the whole box: a proof, whatever the solver
did; a poor solve only gives a poor (possibly ``-inf``-like) bound. The final ``Fraction`` is
rounded down to float64 (:func:`fraction_floor`).

The polynomial is given by exponents ``alpha_a`` and a float64 Gram matrix ``Q``: ``V(x) =
sum_ab Q_ab x^(alpha_a + alpha_b)``, the SOS family's ``m^T Q m`` exactly as its CasADi twin
evaluates it (``Q`` as stored). The caller decides whether an energy is that polynomial
(:func:`~lyapcert.verify.globally.families.declares_gram_bound`); this module never sees the
energy.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time
from collections import defaultdict
from fractions import Fraction
from typing import Any

import numpy as np

from ...errors import InvalidInputError

#: A polynomial: exponent tuple -> exact coefficient.
Poly = dict[tuple[int, ...], Fraction]
#: Bits of the integer grid the solver's factors are rounded to (relative to their largest entry).
FACTOR_BITS = 52


@dataclasses.dataclass(frozen=True)
class PutinarBound:
    """A proved lower bound of ``V`` on a box.

    Attributes:
        lower: ``V >= lower`` on the whole box (float64, rounded down; ``-inf``: no bound).
        proposed: the solver's ``t`` (not a proof).
        residual: ``sum_g |r_g|``, the exact residual's bound, rounded up.
        status: the solver's status (``"optimal"``, or why there is no bound).
        seconds: the time taken.
    """

    lower: float
    proposed: float
    residual: float
    status: str
    seconds: float


def gram_polynomial(exponents: np.ndarray, Q: np.ndarray) -> Poly:
    """``sum_ab Q_ab x^(alpha_a + alpha_b)`` with exact coefficients (``Q`` as given, unsymmetrised)."""
    exponents = np.asarray(exponents, dtype=np.int64)
    Q = np.asarray(Q, dtype=np.float64)
    if Q.shape != (len(exponents), len(exponents)):
        raise InvalidInputError(f"expected a ({len(exponents)}, {len(exponents)}) Gram matrix, got {Q.shape}")
    if not np.all(np.isfinite(Q)):
        raise InvalidInputError("the Gram matrix has non-finite entries")
    out: Poly = defaultdict(Fraction)
    rows = [tuple(int(e) for e in a) for a in exponents]
    for i, a in enumerate(rows):
        for j, b in enumerate(rows):
            if Q[i, j] != 0.0:
                out[tuple(x + y for x, y in zip(a, b, strict=True))] += Fraction(float(Q[i, j]))
    return dict(out)


def on_box(poly: Poly, lo: np.ndarray, hi: np.ndarray) -> tuple[Poly, list[int]]:
    """``p(y) = V(c + h y)`` in the free variables (the axes with ``lo < hi``), exactly; returns
    the polynomial in those variables and their axes."""
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(lo <= hi)):
        raise InvalidInputError(f"expected a finite box with lo <= hi, got lo = {lo}, hi = {hi}")
    free = [i for i in range(lo.size) if lo[i] < hi[i]]
    c = [(Fraction(float(a)) + Fraction(float(b))) / 2 for a, b in zip(lo, hi, strict=True)]
    h = [(Fraction(float(b)) - Fraction(float(a))) / 2 for a, b in zip(lo, hi, strict=True)]
    where = {axis: k for k, axis in enumerate(free)}
    powers: dict[tuple[int, int], Poly] = {}

    def power(axis: int, e: int) -> Poly:
        """``(c + h y)^e`` in the free variable of ``axis`` (a constant on a fixed axis)."""
        if (axis, e) not in powers:
            base: Poly = {tuple([0] * len(free)): Fraction(1)}
            lin = {tuple([0] * len(free)): c[axis]}
            if axis in where:
                unit = [0] * len(free)
                unit[where[axis]] = 1
                lin[tuple(unit)] = h[axis]
            for _ in range(e):
                base = multiply(base, lin)
            powers[(axis, e)] = base
        return powers[(axis, e)]

    out: Poly = defaultdict(Fraction)
    for alpha, q in poly.items():
        term: Poly = {tuple([0] * len(free)): q}
        for axis, e in enumerate(alpha):
            if e:
                term = multiply(term, power(axis, e))
        for g, v in term.items():
            out[g] += v
    return {g: v for g, v in out.items() if v != 0}, free


def multiply(a: Poly, b: Poly) -> Poly:
    """The product of two polynomials, exactly."""
    out: Poly = defaultdict(Fraction)
    for ga, va in a.items():
        for gb, vb in b.items():
            out[tuple(x + y for x, y in zip(ga, gb, strict=True))] += va * vb
    return dict(out)


def basis(nvars: int, degree: int) -> list[tuple[int, ...]]:
    """Every exponent of ``nvars`` variables of total degree ``0..degree``."""
    out = []
    for k in range(degree + 1):
        for combo in itertools.combinations_with_replacement(range(nvars), k):
            e = [0] * nvars
            for i in combo:
                e[i] += 1
            out.append(tuple(e))
    return out


def putinar_lower_bound(poly: Poly, lo: np.ndarray, hi: np.ndarray, degree: int | None = None) -> PutinarBound:
    """A proved lower bound of the polynomial ``poly`` (in the box's ``n`` variables) on the box
    ``[lo, hi]`` (module docstring). ``degree``: the half-degree ``d`` of the certificate
    (default: half the polynomial's degree, rounded up)."""
    t0 = time.perf_counter()
    p, free = on_box(poly, lo, hi)
    k = len(free)
    deg = max((sum(g) for g in p), default=0)
    d = max(1, math.ceil(deg / 2)) if degree is None else int(degree)
    if 2 * d < deg:
        raise InvalidInputError(f"a certificate of half-degree {d} cannot match a polynomial of degree {deg}")
    zero = tuple([0] * k)
    if k == 0 or deg == 0:  # a point, or a constant: the value itself
        v = p.get(zero, Fraction(0))
        return PutinarBound(fraction_floor(v), float(v), 0.0, "exact", time.perf_counter() - t0)
    b0, b1 = basis(k, d), basis(k, d - 1)
    t, grams, status = _solve(p, k, d, b0, b1)
    if t is None or not math.isfinite(t):
        return PutinarBound(-math.inf, math.nan, math.inf, status, time.perf_counter() - t0)
    t_q = Fraction(float(t))
    certificate: Poly = defaultdict(Fraction)
    certificate[zero] += t_q
    _add_gram(certificate, _exact_psd(grams[0]), b0, None)
    for j in range(k):
        _add_gram(certificate, _exact_psd(grams[1 + j]), b1, j)
    residual = sum(
        (abs(p.get(g, Fraction(0)) - certificate.get(g, Fraction(0))) for g in set(p) | set(certificate)), Fraction(0)
    )
    lower = fraction_floor(t_q - residual)
    return PutinarBound(lower, float(t), fraction_ceil(residual), status, time.perf_counter() - t0)


def _solve(
    p: Poly, k: int, d: int, b0: list[tuple[int, ...]], b1: list[tuple[int, ...]]
) -> tuple[float | None, list[np.ndarray], str]:
    """The SDP of the module docstring in float64; ``(t, [G_0, G_1..G_k], status)``."""
    import cvxpy as cp

    monos = basis(k, 2 * d)
    index = {g: i for i, g in enumerate(monos)}
    target = np.zeros(len(monos))
    for g, v in p.items():
        target[index[g]] = float(v)
    t = cp.Variable()
    G = [cp.Variable((len(b0), len(b0)), PSD=True)] + [cp.Variable((len(b1), len(b1)), PSD=True) for _ in range(k)]
    expr = _gram_map(b0, _interval_factor(k, None), index) @ cp.vec(G[0], order="C")
    for j in range(k):
        expr = expr + _gram_map(b1, _interval_factor(k, j), index) @ cp.vec(G[1 + j], order="C")
    e0 = np.zeros(len(monos))
    e0[index[zero_of(k)]] = 1.0
    problem = cp.Problem(cp.Maximize(t), [expr + e0 * t == target])
    try:
        problem.solve(solver=cp.CLARABEL)
    except cp.error.SolverError as exc:
        return None, [], f"solver error: {exc}"
    if problem.status not in ("optimal", "optimal_inaccurate") or t.value is None:
        return None, [], str(problem.status)
    return float(t.value), [np.asarray(g.value, dtype=np.float64) for g in G], str(problem.status)


def _gram_map(
    b: list[tuple[int, ...]], factor: list[tuple[tuple[int, ...], float]], index: dict[tuple[int, ...], int]
) -> Any:
    """The sparse linear map ``vec(G) ->`` coefficients (in ``index``'s order) of ``g(y) m^T G m``,
    ``m`` the monomials ``b`` and ``g`` the polynomial ``factor`` (``(exponent, coefficient)`` pairs)."""
    import scipy.sparse as sp

    m = len(b)
    rows: list[int] = []
    cols: list[int] = []
    vals: list[float] = []
    for a in range(m):
        for c in range(m):
            s = tuple(x + y for x, y in zip(b[a], b[c], strict=True))
            for f, w in factor:
                rows.append(index[tuple(x + y for x, y in zip(s, f, strict=True))])
                cols.append(a * m + c)
                vals.append(w)
    return sp.csr_matrix((vals, (rows, cols)), shape=(len(index), m * m))


def _interval_factor(k: int, j: int | None) -> list[tuple[tuple[int, ...], float]]:
    """``1`` (``j = None``) or ``1 - y_j^2``."""
    return [(zero_of(k), 1.0)] if j is None else [(zero_of(k), 1.0), (unit2(k, j), -1.0)]


def zero_of(k: int) -> tuple[int, ...]:
    return tuple([0] * k)


def unit2(k: int, j: int) -> tuple[int, ...]:
    e = [0] * k
    e[j] = 2
    return tuple(e)


def _exact_psd(G: np.ndarray) -> list[list[Fraction]] | np.ndarray:
    """``G~ = L L^T`` exactly (an object array of ``Fraction``), ``L`` a factor of the symmetric
    part of ``G`` with its negative eigenvalues dropped, rounded to integers times ``2^-s``:
    positive semidefinite by construction, whatever ``G`` was."""
    S = 0.5 * (G + G.T)
    w, U = np.linalg.eigh(S)
    L = U * np.sqrt(np.clip(w, 0.0, None))
    scale = float(np.max(np.abs(L))) if L.size else 0.0
    if not np.isfinite(scale) or scale == 0.0:
        return np.zeros(G.shape, dtype=object)
    s = FACTOR_BITS - math.frexp(scale)[1]
    Li = np.array([[int(round(math.ldexp(float(v), s))) for v in row] for row in L], dtype=object)
    denom = 1 << (2 * s) if s >= 0 else None
    P = Li.dot(Li.T)
    if denom is None:
        return np.array([[Fraction(int(v) * (1 << (-2 * s))) for v in row] for row in P], dtype=object)
    return np.array([[Fraction(int(v), denom) for v in row] for row in P], dtype=object)


def _add_gram(out: Poly, G: Any, b: list[tuple[int, ...]], j: int | None) -> None:
    """``out += g_j(y) m^T G m`` exactly (``g = 1`` for ``j=None``, else ``1 - y_j^2``)."""
    k = len(b[0])
    acc: Poly = defaultdict(Fraction)
    for a in range(len(b)):
        for c in range(len(b)):
            v = G[a][c]
            if v != 0:
                acc[tuple(x + y for x, y in zip(b[a], b[c], strict=True))] += v
    if j is None:
        factor = [(zero_of(k), Fraction(1))]
    else:
        factor = [(zero_of(k), Fraction(1)), (unit2(k, j), Fraction(-1))]
    for g, v in acc.items():
        for f, w in factor:
            out[tuple(x + y for x, y in zip(g, f, strict=True))] += v * w


def fraction_floor(q: Fraction) -> float:
    """The largest float64 ``<= q`` (``-inf`` below the float range)."""
    try:
        f = float(q)
    except OverflowError:
        return -math.inf if q < 0 else float(np.finfo(np.float64).max)
    while Fraction(f) > q:
        f = float(np.nextafter(f, -math.inf))
    return f


def fraction_ceil(q: Fraction) -> float:
    """The smallest float64 ``>= q`` (``inf`` above the float range)."""
    try:
        f = float(q)
    except OverflowError:
        return math.inf if q > 0 else -float(np.finfo(np.float64).max)
    while Fraction(f) < q:
        f = float(np.nextafter(f, math.inf))
    return f


@dataclasses.dataclass(frozen=True)
class EulerMargin:
    """``x . gradV - kappa V >= margin |x|_inf^2`` on a box holding the origin (a proof when
    ``margin > 0``; :func:`euler_margin`).

    Attributes:
        kappa: the exact rational ``kappa`` used (``>= sqrt(gamma)``).
        margin: the proved margin (float64, rounded down; ``<= 0``: nothing proved).
        proposed: the solver's ``delta``; residual: the exact residual's bound ``R'``, rounded up.
        status, seconds: the solver's status and the time taken.
    """

    kappa: Fraction
    margin: float
    proposed: float
    residual: float
    status: str
    seconds: float

    @property
    def proved(self) -> bool:
        return self.margin > 0


def euler_polynomial(poly: Poly, kappa: Fraction) -> Poly:
    """``q(x) = x . gradV(x) - kappa V(x)``: ``x . grad(x^g) = |g| x^g`` (Euler), so ``q_g = (|g| -
    kappa) V_g``, exactly."""
    return {g: (sum(g) - kappa) * v for g, v in poly.items() if (sum(g) - kappa) * v != 0}


def kappa_for(gamma: float) -> Fraction:
    """The smallest float64 ``kappa`` with ``kappa^2 >= gamma`` exactly (a rational ``>= sqrt(gamma)``)."""
    k = math.sqrt(gamma)
    while Fraction(k) ** 2 < Fraction(gamma):
        k = float(np.nextafter(k, math.inf))
    return Fraction(k)


def euler_margin(poly: Poly, gamma: float, lo: np.ndarray, hi: np.ndarray) -> EulerMargin:
    """Prove ``x . gradV > sqrt(gamma) V`` on the box ``[lo, hi]`` minus the origin, for a
    polynomial ``V`` with no constant or linear term (an SOS energy ``m^T Q m``, ``m`` of degree
    ``1..d``), the box holding the origin.

    *The certificate.* With ``q = x . gradV - kappa V`` (:func:`euler_polynomial`, ``kappa >=
    sqrt(gamma)``, :func:`kappa_for`) and ``g_j = (x_j - lo_j)(hi_j - x_j) >= 0`` on the box, the
    SDP ``max delta`` subject to ``q - delta |x|^2 = m^T G_0 m + sum_j g_j l^T G_j l`` (``m``: the
    monomials of degree ``1..d``, ``l``: of degree ``1..d-1``; no constant monomial, so both
    sides have terms of degree ``>= 2`` only) proposes ``delta`` and the ``G``. As in
    :func:`putinar_lower_bound` each ``G`` is made ``L L^T`` exactly and the residual ``r`` (of
    degree ``>= 2`` only) is exact; with ``A = max_i max(|lo_i|, |hi_i|)``, ``|x^g| <= |x|_inf^2
    A^(|g| - 2)`` on the box, so ``|r(x)| <= R' |x|_inf^2``, ``R' = sum_g |r_g| A^(|g| - 2)``, and
    ``q(x) >= delta |x|^2 - R' |x|_inf^2 >= (delta - R') |x|_inf^2``. A margin ``delta - R' > 0``
    proves ``x . gradV > kappa V >= sqrt(gamma) V`` for ``x != 0``; where ``V > 0`` too, Cauchy-
    Schwarz gives ``|gradV|^2 |x|^2 >= (x . gradV)^2 > gamma V^2``: the relative guard ``G =
    gamma V^2 / |x|^2`` is inactive, and Eq. 9 gives ``Vdot <= -rho < 0``.
    """
    t0 = time.perf_counter()
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    n = lo.size
    if not (np.all(lo <= 0) and np.all(hi >= 0) and np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise InvalidInputError(f"euler_margin needs a finite box holding the origin, got lo = {lo}, hi = {hi}")
    if any(sum(g) < 2 for g in poly):
        raise InvalidInputError("euler_margin needs a polynomial without constant or linear terms")
    kappa = kappa_for(gamma)
    q = euler_polynomial(poly, kappa)
    deg = max((sum(g) for g in q), default=2)
    d = max(1, math.ceil(deg / 2))
    m0 = [g for g in basis(n, d) if sum(g) >= 1]
    m1 = [g for g in basis(n, d - 1) if sum(g) >= 1] or [g for g in basis(n, 1) if sum(g) == 1]
    delta, grams, status = _solve_euler(q, n, d, m0, m1, lo, hi)
    if delta is None or not math.isfinite(delta):
        return EulerMargin(kappa, -math.inf, math.nan, math.inf, status, time.perf_counter() - t0)
    d_q = Fraction(float(delta))
    cert: Poly = defaultdict(Fraction)
    for i in range(n):
        cert[unit2(n, i)] += d_q
    _add_gram(cert, _exact_psd(grams[0]), m0, None)
    for j in range(n):
        _add_box_gram(cert, _exact_psd(grams[1 + j]), m1, j, Fraction(float(lo[j])), Fraction(float(hi[j])))
    A = max(Fraction(float(max(abs(lo[i]), abs(hi[i])))) for i in range(n))
    residual = sum(
        (abs(q.get(g, Fraction(0)) - cert.get(g, Fraction(0))) * A ** (sum(g) - 2) for g in set(q) | set(cert)),
        Fraction(0),
    )
    margin = fraction_floor(d_q - residual) if d_q > 0 else -math.inf
    return EulerMargin(kappa, margin, float(delta), fraction_ceil(residual), status, time.perf_counter() - t0)


def _box_factor(n: int, j: int, lo: Fraction, hi: Fraction) -> list[tuple[tuple[int, ...], Fraction]]:
    """``g_j = (x_j - lo)(hi - x_j) = -lo hi + (lo + hi) x_j - x_j^2`` as (exponent, coefficient) pairs."""
    e1 = [0] * n
    e1[j] = 1
    return [(zero_of(n), -lo * hi), (tuple(e1), lo + hi), (unit2(n, j), Fraction(-1))]


def _add_box_gram(out: Poly, G: Any, b: list[tuple[int, ...]], j: int, lo: Fraction, hi: Fraction) -> None:
    """``out += g_j(x) b^T G b`` exactly, ``g_j`` of :func:`_box_factor`."""
    acc: Poly = defaultdict(Fraction)
    for a in range(len(b)):
        for c in range(len(b)):
            if G[a][c] != 0:
                acc[tuple(x + y for x, y in zip(b[a], b[c], strict=True))] += G[a][c]
    for g, v in acc.items():
        for f, w in _box_factor(len(g), j, lo, hi):
            out[tuple(x + y for x, y in zip(g, f, strict=True))] += v * w


def _solve_euler(
    q: Poly, n: int, d: int, m0: list[tuple[int, ...]], m1: list[tuple[int, ...]], lo: np.ndarray, hi: np.ndarray
) -> tuple[float | None, list[np.ndarray], str]:
    """The SDP of :func:`euler_margin` in float64; ``(delta, [G_0, G_1..G_n], status)``."""
    import cvxpy as cp

    monos = [g for g in basis(n, 2 * d) if sum(g) >= 2]
    index = {g: i for i, g in enumerate(monos)}

    target = np.zeros(len(monos))
    for g, v in q.items():
        target[index[g]] = float(v)
    sq = np.zeros(len(monos))
    for i in range(n):
        sq[index[unit2(n, i)]] = 1.0
    delta = cp.Variable()
    G = [cp.Variable((len(m0), len(m0)), PSD=True)] + [cp.Variable((len(m1), len(m1)), PSD=True) for _ in range(n)]
    expr = _gram_map(m0, [(zero_of(n), 1.0)], index) @ cp.vec(G[0], order="C")
    for j in range(n):
        factor = [(e, float(w)) for e, w in _box_factor(n, j, Fraction(float(lo[j])), Fraction(float(hi[j])))]
        expr = expr + _gram_map(m1, factor, index) @ cp.vec(G[1 + j], order="C")
    problem = cp.Problem(cp.Maximize(delta), [expr + sq * delta == target, delta <= 1e3])
    try:
        problem.solve(solver=cp.CLARABEL)
    except cp.error.SolverError as exc:
        return None, [], f"solver error: {exc}"
    if problem.status not in ("optimal", "optimal_inaccurate") or delta.value is None:
        return None, [], str(problem.status)
    return float(delta.value), [np.asarray(g.value, dtype=np.float64) for g in G], str(problem.status)
