"""The two side computations of a sublevel-set certificate: ``V`` on the ball, and the volume.

* :func:`ball_upper_bound`: a proved upper bound of ``V`` on the closed ball ``|x| <= r_min``
  (on the cube ``[-r_min, r_min]^n`` around it, whole and cut into its ``2^n`` orthants). A
  level ``c`` above it keeps the ball inside ``{V < c}``, so that no trajectory leaves the set
  through the ball, where ``Vdot < 0`` is not proved.
* :func:`volume_bounds`: the volume of ``S = {x in X : V(x) <= c}`` from the leaves of the
  search: a proved lower bound (leaves on which ``V <= c`` is proved, ``v_hi <= c``), a proved
  upper bound (leaves not proved above the level, ``v_lo <= c``) and an estimate (the lower
  bound plus, in each leaf straddling the level, the fraction of uniform samples with ``V(x)
  <= c`` in float64). Straddling leaves are first bisected with the bounds of ``V`` alone, up to
  a budget, so that the bounds close in on the estimate.
"""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np

from ..core.bounds import Bounders
from ..core.problem import Problem
from .boxes import LevelBoxes
from .search import BALL, PROVED

#: Uniform samples per straddling leaf for the volume estimate.
ESTIMATE_SAMPLES = 16


def ball_upper_bound(bounders: Bounders, r: float, n: int) -> float:
    """A proved upper bound of ``V`` on the closed ball ``|x| <= r`` (``inf`` if none)."""
    cube_lo, cube_hi = np.full((1, n), -r), np.full((1, n), r)
    whole = float(bounders.value_bounds(cube_lo, cube_hi)[1][0])
    if n > 12:
        return whole
    signs = np.array(list(itertools.product((0.0, 1.0), repeat=n)))
    lo, hi = np.where(signs > 0, 0.0, -r), np.where(signs > 0, r, 0.0)
    parts = float(bounders.value_bounds(lo, hi)[1].max())
    return min(whole, parts)


def volume_bounds(
    bounders: Bounders,
    problem: Problem,
    leaves: LevelBoxes,
    status: np.ndarray,
    c: float,
    budget: int,
    rtol: float,
    rng: np.random.Generator,
) -> dict[str, Any]:
    """``{"lower", "estimate", "upper", "refined", "straddling"}`` of ``|S|``, ``S = {x in X: V(x)
    <= c}``, from the interior leaves of a search that proved the level ``c`` (every leaf
    neither proved nor inside the ball has ``v_lo > c``). Leaves inside the ball count as
    inside ``S`` (``V`` is proved below ``c`` there). Straddling leaves are bisected (bounds of
    ``V`` only) while their volume exceeds ``rtol`` times the lower bound, for at most
    ``budget`` box evaluations (``refined``)."""
    inner = ~leaves.face
    vol = leaves.volumes()
    ball = inner & (status == BALL)
    proved = inner & (status == PROVED)
    lower = float(vol[ball].sum() + vol[proved & (leaves.v_hi <= c)].sum())
    rest = leaves.take(proved & ~(leaves.v_hi <= c) & (leaves.v_lo <= c))
    refined = 0
    while len(rest) and refined < budget and rest.volumes().sum() > rtol * max(lower, 1e-300):
        rest = rest.bisect()
        refined += len(rest)
        v_lo, v_hi = bounders.value_bounds(rest.lo, rest.hi)
        rest.v_lo[:], rest.v_hi[:] = np.maximum(rest.v_lo, v_lo), np.minimum(rest.v_hi, v_hi)
        inside = rest.v_hi <= c
        lower += float(rest.volumes()[inside].sum())
        rest = rest.take(~inside & (rest.v_lo <= c))
    straddle = float(rest.volumes().sum())
    estimate = lower
    if len(rest):
        n = rest.lo.shape[1]
        u = rng.uniform(size=(len(rest), ESTIMATE_SAMPLES, n))
        P = (rest.lo[:, None, :] + u * (rest.hi - rest.lo)[:, None, :]).reshape(-1, n)
        V = problem.recheck(P)["V"].reshape(len(rest), ESTIMATE_SAMPLES)
        estimate += float((rest.volumes() * (V <= c).mean(axis=1)).sum())
    return {
        "lower": lower,
        "estimate": estimate,
        "upper": lower + straddle,
        "refined": refined,
        "straddling": int(len(rest)),
    }
