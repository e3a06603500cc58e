"""The two side computations of a sublevel-set certificate: ``V`` on the ball, and the volume.

* :func:`ball_upper_bound`: a proved upper bound of ``V`` on the closed ball ``|x| <= r_min``:
  on the cube ``[-r_min, r_min]^n`` around it, whole and cut into its ``2^n`` orthants
  (:func:`cube_upper_bound`), and, for the families that declare ``V``'s maximum on a ball to
  lie on its sphere, on boxes that cover the sphere and stay off the target
  (:func:`sphere_upper_bound`). A level ``c`` above it keeps the ball inside ``{V < c}``, so
  that no trajectory leaves the set through the ball, where ``Vdot < 0`` is not proved.
* :func:`volume_bounds`: the volume of ``S = {x in X : V(x) <= c}`` from the leaves of the
  search: a proved lower bound (leaves on which ``V <= c`` is proved, ``v_hi <= c``), a proved
  upper bound (leaves not proved above the level, ``v_lo <= c``) and an estimate (the lower
  bound plus, in each leaf straddling the level, the fraction of uniform samples with ``V(x)
  <= c`` in float64). Straddling leaves are first bisected with the bounds of ``V`` alone, up to
  a budget, so that the bounds close in on the estimate; those still straddling are then cut
  into a grid of parts, each decided by the centred form of ``V`` on its leaf
  (:func:`centred_grid`: one pass of ``gradV`` per leaf instead of ``k^n`` passes of ``V``).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time
from fractions import Fraction
from typing import Any

import numpy as np

from ..core.bounds import Bounders, centred_bounds
from ..core.norms import box_far_norm, box_near_norm, midpoints, row_norms
from ..core.problem import Problem
from ..globally.families import exact_family
from .boxes import LevelBoxes
from .search import BALL, PROVED

#: Uniform samples per straddling leaf for the volume estimate.
ESTIMATE_SAMPLES = 16
#: Parts per side at most into which :func:`centred_grid` cuts a straddling box.
SUBGRID_MAX_SIDE = 16
#: Box evaluations (boxes and sample points) the sphere cover may spend at most.
SPHERE_BUDGET = 3000
#: The sphere cover stops refining once its bound is within this relative gap of the largest
#: value of ``V`` sampled on the sphere.
SPHERE_RTOL = 0.02
#: Boxes of the sphere cover before it is refined where its bound is loose.
SPHERE_INITIAL = 256
#: Relative amount by which the inner cube's half-width ``r / sqrt(n)`` is rounded down.
INNER_SHRINK = 2.0**-40


def ball_upper_bound(bounders: Bounders, r: float, n: int, energy: Any = None, budget: int = SPHERE_BUDGET) -> float:
    """A proved upper bound of ``V`` on the closed ball ``|x| <= r`` (``inf`` if none).

    Always the bound on the cube around the ball (:func:`cube_upper_bound`); for an energy
    that declares ``properties.ball_max_on_sphere`` (:func:`declares_ball_max_on_sphere`), the
    smaller of that and the bound on a cover of the sphere (:func:`sphere_upper_bound`, at most
    ``budget`` box evaluations). Both are upper bounds of ``sup_{|x| <= r} V``, so their minimum
    is one.

    *Why the sphere suffices.* The declaration says: for every ``x`` with ``|x| <= r`` there is
    a ``z`` with ``|z| = r`` and ``V(z) >= V(x)``, so ``sup_{|x| <= r} V = sup_{|x| = r} V``.
    NEUM: ``t -> V(t d)`` strictly increases on ``t > 0`` along every unit ``d`` and ``V(0) =
    0 < V`` elsewhere (its module docstring), so ``z = r x / |x|`` (any ``|z| = r`` for ``x =
    0``). REF (``"ref"``): ``y = f_R(x)`` is a bijection with ``|f_R(x)| = |x|`` (pair
    rotations, undone step by step) and ``V = lambda(s, d)^2 s^2`` with ``s = |y|``, ``d = y /
    s``, ``lambda = sum omega tanh(alpha s + beta) + lambda_min``, ``omega, alpha > 0``, ``beta =
    softplus(.) > 0`` and ``lambda_min >= 0``: ``lambda > 0`` and ``lambda_s >= 0``, so ``V``
    does not decrease along the rays of ``y``, and ``z = f_R^{-1}(r d)`` (for ``s <= tiny``,
    where the twin takes ``V = lambda(0, e_1)^2 s^2``, ``z = f_R^{-1}(r e_1)``). ``ref_paper``
    does not declare it: with ``beta`` free, ``lambda`` changes sign along a ray and ``V =
    lambda^2 s^2`` falls back to 0 where ``lambda = 0``, so the maximum can lie inside the ball
    (``tests/verify/sublevel/test_ball_bound.py`` plants one: the sphere's bound lies below
    ``V`` sampled inside). The claims are about a family's code and validated options, so only
    an exact lyapcert family is trusted (:func:`~lyapcert.verify.globally.families.exact_family`),
    and only while its float64 weights keep what it declares.

    *Why the boxes cover the sphere*, and the interval argument, in :func:`sphere_upper_bound`.
    """
    cube = cube_upper_bound(bounders, r, n)
    if not declares_ball_max_on_sphere(energy):
        return cube
    return min(cube, sphere_upper_bound(bounders, r, n, budget))


def declares_ball_max_on_sphere(energy: Any) -> bool:
    """Whether ``energy`` is an exact lyapcert family whose class declares
    ``properties.ball_max_on_sphere`` and whose float64 weights keep its declared properties."""
    cls = exact_family(energy)
    return cls is not None and cls.properties.ball_max_on_sphere and not energy.float64_construction_issues()


def cube_upper_bound(bounders: Bounders, r: float, n: int) -> float:
    """A proved upper bound of ``V`` on the cube ``[-r, r]^n`` (so on the ball ``|x| <= r``): the
    smaller of the bound on the whole cube and the largest on its ``2^n`` orthants (the whole
    cube alone for ``n > 12``); ``inf`` where ``V``'s enclosure is not defined."""
    cube_lo, cube_hi = np.full((1, n), -r), np.full((1, n), r)
    whole = float(bounders.value_bounds(cube_lo, cube_hi)[1][0])
    if n > 12:
        return whole
    signs = np.array(list(itertools.product((0.0, 1.0), repeat=n)))
    lo, hi = np.where(signs > 0, 0.0, -r), np.where(signs > 0, r, 0.0)
    parts = float(bounders.value_bounds(lo, hi)[1].max())
    return min(whole, parts)


def sphere_cover(r: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The ``2 n`` slabs ``{x : +-x_i in [h, r], |x_j| <= r for j != i}``, ``h <= r / sqrt(n)``:
    the cube ``[-r, r]^n`` minus the open inner cube ``(-h, h)^n``, as boxes ``(2 n, n)``.

    ``h`` is ``r / sqrt(n)`` in float64 lowered by a relative :data:`INNER_SHRINK` (far more than
    the rounding of the three operations, each within a relative ``2^-53`` for normal numbers),
    then checked in exact rational arithmetic, ``n h^2 <= r^2``, and lowered by an ulp while it
    fails (a subnormal ``h``, whose rounding is not relative)."""
    h = r / math.sqrt(n) * (1.0 - INNER_SHRINK)
    while n * Fraction(h) ** 2 > Fraction(r) ** 2:
        h = float(np.nextafter(h, 0.0))
    lo, hi = np.full((2 * n, n), -r), np.full((2 * n, n), r)
    axes = np.arange(n)
    lo[2 * axes, axes] = h
    hi[2 * axes + 1, axes] = -h
    return lo, hi


def sphere_upper_bound(
    bounders: Bounders, r: float, n: int, budget: int = SPHERE_BUDGET, rtol: float = SPHERE_RTOL
) -> float:
    """A proved upper bound of ``V`` on the sphere ``|x| = r`` (``inf`` if none): the largest
    upper bound of ``V`` over boxes that cover the sphere, none holding the target.

    *Cover.* The boxes start as the slabs of :func:`sphere_cover`. A point with ``|x| = r`` has
    ``|x_j| <= r`` and ``max_i |x_i| >= r / sqrt(n) >= h`` (exactly: :func:`sphere_cover`), so
    it lies in a slab; every point of a slab has ``|x_i| >= h > 0`` (``h = 0`` only for a radius
    near the smallest subnormal, where the bound is ``inf``), so none holds the target, where
    REF's and NEUM's enclosures are undefined. Refining, a box is bisected across its widest
    side (the halves' union is the box), and a box is dropped only when it misses the sphere
    provably: every point of it beyond ``r`` (``box_near_norm > r``) or short of it
    (``box_far_norm < r``), both norms with a relative margin on the safe side
    (:mod:`lyapcert.verify.core.norms`). So the boxes kept cover the sphere at every step, and
    the largest of their outward-rounded upper bounds (``Bounders.value_bounds``, ``inf`` where
    not defined) bounds ``V`` on it.

    *Refinement.* The slabs are bisected breadth-first to about :data:`SPHERE_INITIAL` boxes;
    then, round by round, the boxes whose bound exceeds by more than ``rtol`` the largest value
    sampled on the sphere (the lower end of ``V``'s enclosure at the boxes' centres pushed onto
    ``|x| = r``) are cut in four, largest bound first, until none does or ``budget`` evaluations
    (boxes and sample points) are spent. The samples only choose what to split and when to
    stop: they never enter the bound. One evaluation per round, as a call costs far more than
    a box (0.17 s against 0.14 ms for the 2-D REF default).
    """
    lo, hi = sphere_cover(r, n)
    for _ in range(64):
        if 2 * 2 * len(lo) > min(SPHERE_INITIAL, budget // 2):
            break
        lo, hi = _split_on_sphere(lo, hi, r, 1)
    ub, best = _evaluate(bounders, lo, hi, r)
    used = 2 * len(lo)
    while len(lo):
        wide = ub > best + rtol * abs(best)
        m = min(int(wide.sum()), (budget - used) // (2 * 4))  # four pieces, each a box and a point
        if m <= 0:
            break
        order = np.argsort(-np.where(wide, ub, -np.inf), kind="stable")[:m]
        keep = np.ones(len(lo), dtype=bool)
        keep[order] = False
        c_lo, c_hi = _split_on_sphere(lo[order], hi[order], r, 2)
        c_ub, c_best = _evaluate(bounders, c_lo, c_hi, r)
        used += 2 * len(c_lo)
        best = max(best, c_best)
        lo, hi = np.concatenate([lo[keep], c_lo]), np.concatenate([hi[keep], c_hi])
        ub = np.concatenate([ub[keep], c_ub])
    return float(ub.max()) if len(ub) else math.inf


def _split_on_sphere(lo: np.ndarray, hi: np.ndarray, r: float, levels: int) -> tuple[np.ndarray, np.ndarray]:
    """The boxes bisected ``levels`` times across their widest side, keeping the pieces that may
    meet the sphere ``|x| = r`` (dropped: provably beyond it or provably short of it)."""
    for _ in range(levels):
        lo, hi = _bisect(lo, hi)
        meets = (box_near_norm(lo, hi) <= r) & (box_far_norm(lo, hi) >= r)
        lo, hi = lo[meets], hi[meets]
    return lo, hi


def _evaluate(bounders: Bounders, lo: np.ndarray, hi: np.ndarray, r: float) -> tuple[np.ndarray, float]:
    """Upper bounds of ``V`` on the boxes (``inf`` where not defined, NaN included) and, in the
    same call, the largest lower end of ``V``'s enclosure at their centres scaled onto ``|x| =
    r`` (``-inf`` if none is defined): a float estimate of ``max V`` on the sphere, not a bound."""
    if not len(lo):
        return np.zeros(0), -math.inf
    c = midpoints(lo, hi)
    norms = row_norms(c)
    P = np.where(norms[:, None] > 0, c * (r / np.where(norms > 0, norms, 1.0))[:, None], hi)
    v_lo, v_hi = bounders.value_bounds(np.concatenate([lo, P]), np.concatenate([hi, P]))
    B = len(lo)
    samples = v_lo[B:][np.isfinite(v_lo[B:])]
    return np.where(np.isnan(v_hi[:B]), np.inf, v_hi[:B]), float(samples.max()) if samples.size else -math.inf


def _bisect(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each box cut across its widest side into two halves (rows ``2k``, ``2k + 1``)."""
    rows = np.arange(len(lo))
    axis = np.argmax(hi - lo, axis=1)
    mid = midpoints(lo[rows, axis], hi[rows, axis])
    a_hi, b_lo = hi.copy(), lo.copy()
    a_hi[rows, axis], b_lo[rows, axis] = mid, mid
    return np.stack([lo, b_lo], 1).reshape(-1, lo.shape[1]), np.stack([a_hi, hi], 1).reshape(-1, lo.shape[1])


def volume_bounds(
    bounders: Bounders,
    problem: Problem,
    leaves: LevelBoxes,
    status: np.ndarray,
    c: float,
    budget: int,
    rtol: float,
    rng: np.random.Generator,
    time_limit: float = math.inf,
    subgrid_budget: int = 0,
) -> dict[str, Any]:
    """``{"lower", "estimate", "upper", "refined", "straddling"}`` of ``|S|``, ``S = {x in X: V(x)
    <= c}``, from the interior leaves of a search that proved the level ``c`` (every leaf
    neither proved nor inside the ball has ``v_lo > c``). Leaves inside the ball count as
    inside ``S`` (``V`` is proved below ``c`` there). Straddling leaves are bisected (bounds of
    ``V`` only) while their volume exceeds ``rtol`` times the lower bound, for at most
    ``budget`` box evaluations (``refined``) and ``time_limit`` seconds; those left are cut into
    at most ``subgrid_budget`` parts in all (:func:`centred_grid`; ``subgrid``: the parts per
    side, 1 for none), and the estimate samples the parts left undecided."""
    t0 = time.perf_counter()
    inner = ~leaves.face
    vol = leaves.volumes()
    ball = inner & (status == BALL)
    proved = inner & (status == PROVED)
    lower = float(vol[ball].sum() + vol[proved & (leaves.v_hi <= c)].sum())
    rest = leaves.take(proved & ~(leaves.v_hi <= c) & (leaves.v_lo <= c))
    refined = 0
    while (
        len(rest)
        and refined < budget
        and time.perf_counter() - t0 < time_limit
        and rest.volumes().sum() > rtol * max(lower, 1e-300)
    ):
        rest = rest.bisect()
        refined += len(rest)
        v_lo, v_hi = bounders.value_bounds(rest.lo, rest.hi)
        rest.v_lo[:], rest.v_hi[:] = np.maximum(rest.v_lo, v_lo), np.minimum(rest.v_hi, v_hi)
        inside = rest.v_hi <= c
        lower += float(rest.volumes()[inside].sum())
        rest = rest.take(~inside & (rest.v_lo <= c))
    grid = centred_grid(bounders, rest.lo, rest.hi, c, subgrid_budget)
    lower += grid.inside
    straddle = float(grid.volumes.sum())
    estimate = lower
    if len(grid.lo):
        n = grid.lo.shape[1]
        u = rng.uniform(size=(len(grid.lo), grid.samples, n))
        P = (grid.lo[:, None, :] + u * (grid.hi - grid.lo)[:, None, :]).reshape(-1, n)
        V = problem.recheck(P)["V"].reshape(len(grid.lo), grid.samples)
        estimate += float((grid.volumes * (V <= c).mean(axis=1)).sum())
    return {
        "lower": lower,
        "estimate": estimate,
        "upper": lower + straddle,
        "refined": refined,
        "straddling": int(len(rest)),
        "subgrid": grid.k,
    }


@dataclasses.dataclass(frozen=True)
class CentredParts:
    """Boxes cut into ``k^n`` parts each: ``whole`` marks the boxes left uncut (the centred form
    may not be used there); the parts ``[lo, hi]`` of the others, box by box, and proved bounds
    ``[v_lo, v_hi]`` of ``V`` on each part."""

    whole: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    v_lo: np.ndarray
    v_hi: np.ndarray


def centred_parts(bounders: Bounders, lo: np.ndarray, hi: np.ndarray, k: int) -> CentredParts:
    """Each box ``[lo, hi]`` on which the centred form may be used cut into ``k^n`` equal parts
    with the form's bounds of ``V`` on each (the argument: :func:`centred_grid`)."""
    n = lo.shape[1]
    m, vc_lo, vc_hi, G_lo, G_hi, ok = bounders.centred_form(lo, hi)
    ticks = np.arange(k + 1) / k
    cuts = lo[ok][:, :, None] + (hi[ok] - lo[ok])[:, :, None] * ticks  # (b, n, k + 1)
    cuts[:, :, 0] = lo[ok]
    cuts[:, :, -1] = hi[ok]
    index = np.array(list(itertools.product(range(k), repeat=n)))  # (k^n, n)
    axes = np.arange(n)
    q_lo = cuts[:, axes, index].reshape(-1, n)  # (b k^n, n), box by box
    q_hi = cuts[:, axes, index + 1].reshape(-1, n)
    count = len(index)

    def each(a: np.ndarray) -> np.ndarray:
        return np.repeat(a, count, axis=-1)

    centres = np.repeat(m[ok], count, axis=0)
    p_lo, p_hi = centred_bounds(
        each(vc_lo[ok]), each(vc_hi[ok]), each(G_lo[:, ok]), each(G_hi[:, ok]), q_lo, q_hi, centres
    )
    return CentredParts(~ok, q_lo, q_hi, p_lo, p_hi)


@dataclasses.dataclass(frozen=True)
class CentredGrid:
    """What :func:`centred_grid` leaves of straddling boxes: the volume proved inside ``{V <=
    c}``, the undecided parts ``[lo, hi]`` and their volumes, the parts per side ``k`` (1: the
    boxes were not cut) and the estimate's samples per part."""

    inside: float
    lo: np.ndarray
    hi: np.ndarray
    volumes: np.ndarray
    k: int
    samples: int


def centred_grid(bounders: Bounders, lo: np.ndarray, hi: np.ndarray, c: float, budget: int) -> CentredGrid:
    """Boxes ``[lo, hi]`` that straddle the level ``c``, each cut into ``k^n`` equal parts and
    every part decided by the centred form of ``V`` on its box, from one pass of ``x -> (V,
    gradV)`` per box (:meth:`~lyapcert.verify.core.bounds.Bounders.centred_form`).

    *Why it is sound.* For ``x`` in a part ``Q`` of a box ``B`` with centre ``m``, the segment
    from ``m`` to ``x`` lies in ``B``, so (mean value) ``V(x) = V(m) + gradV(xi) . (x - m)`` for a
    ``xi`` in ``B``, and ``V(x)`` lies in ``[V(m)] + [G] . (Q - m)``, ``[G]`` the enclosure of
    ``gradV`` on ``B`` (:func:`~lyapcert.verify.core.bounds.centred_bounds`, rounded outward).
    A part whose upper bound is ``<= c`` lies in ``{V <= c}``; one whose lower bound is ``> c``
    lies outside. The parts' corners are ``lo + (hi - lo) j / k`` with the last one ``hi``
    itself, so adjacent parts share their corners and the parts tile ``B``. Boxes where the
    form may not be used (``V`` not proved continuous, ``gradV`` not defined) stay whole.

    *Why it pays.* Bisecting to a ``k`` times finer width costs about ``k^n`` passes of ``V``
    per box near a smooth level set; the form costs one pass of ``(V, gradV)``, and its
    overestimate on a part, ``|[G]| |Q - m|``, shrinks with the box (``[G]``'s width is about
    the Hessian times the box's width). ``k`` is the largest integer, at most
    :data:`SUBGRID_MAX_SIDE`, with ``k^n`` parts per box within ``budget`` parts in all (1, no
    cut, below 2).
    """
    n = lo.shape[1]
    B = len(lo)
    k = 1
    if B:
        k = int(min(SUBGRID_MAX_SIDE, math.floor((budget / B) ** (1.0 / n) + 1e-9)))
    if k < 2:
        return CentredGrid(0.0, lo, hi, np.prod(hi - lo, axis=1), 1, ESTIMATE_SAMPLES)
    parts = centred_parts(bounders, lo, hi, k)
    whole, q_lo, q_hi, p_lo, p_hi = parts.whole, parts.lo, parts.hi, parts.v_lo, parts.v_hi
    vols = np.prod(q_hi - q_lo, axis=1)
    inside = p_hi <= c
    open_ = ~inside & ~(p_lo > c)
    lo_out = np.concatenate([lo[whole], q_lo[open_]])
    hi_out = np.concatenate([hi[whole], q_hi[open_]])
    samples = max(1, ESTIMATE_SAMPLES // k**n)
    return CentredGrid(float(vols[inside].sum()), lo_out, hi_out, np.prod(hi_out - lo_out, axis=1), k, samples)
