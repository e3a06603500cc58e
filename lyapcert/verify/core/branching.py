"""Where the branch and bound cuts a box: the bisection axis of each open box.

Whatever axis is chosen, :meth:`~lyapcert.verify.core.boxes.BoxRows.bisect` cuts the box at the
midpoint of that side into two halves whose union is the box, so the leaves of the search stay
a partition of the domain and no verdict depends on the rule: it only decides how many boxes a
proof needs. The rules of certify's ``split`` option, pure functions of boxes and enclosures:

* ``"widest"`` (:func:`widest_axes`): the widest side; ``"relative"``: the widest relative to the
  domain's sides;
* ``"smear"`` (:func:`smear_scores`, :func:`smear_axes`): the side ``i`` maximising
  ``w_i max_X |dF/dx_i|`` (``w_i`` its half-width), the smear rule of interval global
  optimisation (Kearfott & Novoa 1990), for ``F`` the function of the condition still open on
  the box: ``V`` where ``V > 0`` is open, and where the decrease is open, ``V`` on the Eq. 9
  route (its upper bound sets the guard's, and its graph is the one the gradient's enclosure is
  taken through) or ``Vdot`` on the direct route. To first order the enclosure of ``F`` over the
  box is ``F(c) +- sum_i w_i |dF/dx_i|``: halving side ``i`` removes about half of term ``i``, so
  the rule cuts where the most is removed; a side along which ``F`` is flat is not cut however
  wide it is (``V = x0^2 + 1e-6 x1^2`` on a box much wider in ``x1``: widest cuts ``x1``, smear
  ``x0``). ``max |dF/dx_i|`` is the magnitude of the interval of ``dF/dx_i`` over the box, one
  plain interval pass of the :class:`~lyapcert.verify.IntervalFunction` that bounds ``F`` and its
  gradient (:func:`gradient_smear`), or, for ``Vdot`` without its gradient's function (the
  direct route with affine forms), the float64 gradient at two points of the box
  (:func:`point_smear`).

A box whose scores are not all finite or all zero (an enclosure lost to an undefined operation, a
constant function) is cut across its widest side, as ``"widest"`` would, and a side of width 0 is
never cut. The scores are float64 estimates, not bounds: they steer the search and prove
nothing, so they need no outward rounding.
"""

from __future__ import annotations

import functools
import time
from typing import Any

import casadi as ca
import numpy as np

from .norms import half_widths, midpoints

#: The bisection rules of certify's ``split`` option.
SPLIT_RULES = ("widest", "relative", "smear")


def widest_axes(lo: np.ndarray, hi: np.ndarray, scale: np.ndarray | None = None) -> np.ndarray:
    """Per box ``(B, n)``, the axis of its widest side (widths divided by ``scale`` when given)."""
    w = half_widths(lo, hi)
    return np.argmax(w if scale is None else w / scale, axis=1)


def smear_axes(scores: np.ndarray, lo: np.ndarray, hi: np.ndarray, scale: np.ndarray | None = None) -> np.ndarray:
    """Per box, the axis of the largest score (``scores``: ``(B, n)``, ``>= 0``); the widest side
    (:func:`widest_axes` with ``scale``) where a row is not finite, or all zero. A side of
    width 0 is never chosen by its score (cutting it would leave the box whole)."""
    scores = np.where(half_widths(lo, hi) > 0, scores, 0.0)
    usable = np.all(np.isfinite(scores), axis=1) & (np.max(np.where(np.isfinite(scores), scores, 0.0), axis=1) > 0)
    best = np.argmax(np.where(np.isfinite(scores), scores, 0.0), axis=1)
    return np.where(usable, best, widest_axes(lo, hi, scale))


def gradient_smear(fn: Any, lo: np.ndarray, hi: np.ndarray, output: int = 1) -> np.ndarray:
    """``(B, n)``: the classic smear ``w_i max_X |g_i|`` of a function whose gradient ``g`` is
    output ``output`` of the :class:`~lyapcert.verify.IntervalFunction` ``fn`` (one plain
    interval pass over the boxes; ``inf`` where an enclosure is not finite)."""
    r = fn(lo.T, hi.T, affine=False)
    with np.errstate(all="ignore"):
        mag = np.maximum(np.abs(r.lo[output]), np.abs(r.hi[output])).T
        return np.where(np.isnan(mag), np.inf, half_widths(lo, hi) * mag)


def probe_points(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``(2B, n)``: per box the two points ``c +- (w / 2) s`` (``c`` its centre, ``w`` its half-widths,
    ``s = (1, -1, 1, ...)``), the upper ones first: away from the centre, where a function symmetric
    about it (``x0^2`` on a box centred at 0) has a zero gradient, and inside the box."""
    c, w = midpoints(lo, hi), half_widths(lo, hi)
    s = np.where(np.arange(lo.shape[1]) % 2 == 0, 0.5, -0.5)
    return np.clip(np.concatenate([c + w * s, c - w * s]), np.concatenate([lo, lo]), np.concatenate([hi, hi]))


@functools.lru_cache(maxsize=16)
def gradient_function(fn: ca.Function, output: int) -> ca.Function:
    """``x -> d output / dx`` of the one-input ``fn`` (float evaluation, for the scores only)."""
    return fn.factory(fn.name() + "_smear", [fn.name_in(0)], [f"grad:{fn.name_out(output)}:{fn.name_in(0)}"])


def point_smear(grad: ca.Function, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``(B, n)``: ``w_i max |g_i|`` over the two :func:`probe_points` of each box, ``g = grad(x)``
    evaluated in float64 (``inf`` where it is not finite): the smear of the function whose
    gradient ``grad`` computes, its maximum over the box estimated at two points."""
    B, n = lo.shape
    G = np.abs(np.asarray(grad(probe_points(lo, hi).T), dtype=float)).reshape(n, 2 * B)
    with np.errstate(invalid="ignore"):
        mag = np.maximum(G[:, :B], G[:, B:]).T
    return np.where(np.isnan(mag), np.inf, half_widths(lo, hi) * mag)


def smear_scores(
    bounders: Any,
    lo: np.ndarray,
    hi: np.ndarray,
    positivity_open: np.ndarray,
    decrease_open: np.ndarray,
    decrease: str | None,
) -> np.ndarray:
    """``(B, n)`` smear scores of the boxes ``[lo, hi]`` from the condition still open on each
    (module docstring). ``bounders``: a :class:`~lyapcert.verify.core.bounds.Bounders` (the
    CasADi functions behind its ``energy`` and ``vdot``)."""
    scores = np.zeros(lo.shape)
    direct = decrease == "direct" and bounders.vdot is not None
    rows = np.flatnonzero(positivity_open | (decrease_open & ~direct))
    if rows.size:
        scores[rows] = gradient_smear(bounders.energy, lo[rows], hi[rows])
    rows = np.flatnonzero(decrease_open & ~positivity_open & direct)
    if rows.size and bounders.vdot.n_out > 1:  # x -> (Vdot, gradient(Vdot)): the mean-value form's
        scores[rows] = gradient_smear(bounders.vdot, lo[rows], hi[rows])
    elif rows.size:
        scores[rows] = point_smear(gradient_function(bounders.vdot.fn, 0), lo[rows], hi[rows])
    return scores


def bisection_axes(
    rule: str,
    boxes: Any,
    bounders: Any,
    decrease: str | None,
    scale: np.ndarray | None = None,
    timings: dict[str, float] | None = None,
) -> np.ndarray:
    """The axis to bisect each of ``boxes`` (:class:`~lyapcert.verify.core.boxes.Boxes`, column 0
    of ``proved`` positivity, column 1 the decrease when there is one) across, by ``rule``
    (:data:`SPLIT_RULES`): ``"widest"`` and ``"relative"`` (``scale``: the widths the sides are
    divided by) the widest side, ``"smear"`` :func:`smear_axes` of :func:`smear_scores` (its
    seconds added to ``timings["branching"]``)."""
    if rule != "smear" or not len(boxes):
        return widest_axes(boxes.lo, boxes.hi, scale)
    t0 = time.perf_counter()
    proved = boxes.proved
    decrease_open = ~proved[:, 1] if proved.shape[1] > 1 else np.zeros(len(boxes), dtype=bool)
    scores = smear_scores(bounders, boxes.lo, boxes.hi, ~proved[:, 0], decrease_open, decrease)
    axes = smear_axes(scores, boxes.lo, boxes.hi, scale)
    if timings is not None:
        timings["branching"] = timings.get("branching", 0.0) + time.perf_counter() - t0
    return axes
