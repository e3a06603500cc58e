"""What the audit's points cover: numbers a reader can judge a "no counterexample found" by.

Every number is in the box's *scaled units*: the box ``[lo, hi]`` mapped onto the unit cube
``[0, 1]^n`` axis by axis (``u = (x - lo) / (hi - lo)``), so that a radius reads the same on
every axis and in every model. :func:`coverage` measures, for a sample ``S`` of the box:

* ``dispersion``, a **lower estimate** of the covering radius (the dispersion)
  ``d(S) = sup_{u in [0,1]^n} min_{s in S} |u - s|``: the radius of the largest ball of the
  box that holds no sample, i.e. how far a violation may lie from every point looked at. It is
  the largest nearest-sample distance met among ``probes`` uniform random points of the cube
  and the points reached from the farthest of them by a hill climb (each step moves a point
  directly away from its nearest sample and is kept only when its nearest-sample distance
  grows). Every candidate is a point of the cube and its value is its exact nearest-sample
  distance (a k-d tree query, float64), so the estimate never exceeds ``d(S)`` but for the
  rounding of one Euclidean norm (a relative ``n`` ulps); it may fall short of it, and the
  report calls it an estimate. ``hole`` is the point found (the centre of an empty ball of
  that radius). On a regular grid of ``m`` points per axis it reaches the
  known ``sqrt(n) / (2 (m - 1))`` (the centre of a cell) to a relative 1e-4;
* ``median_distance``: half of the probes lie within this distance of a sample (an
  estimate of the radius that covers half of the box);
* ``within``: the fraction of the probes within ``radius`` of a sample, an unbiased estimate
  of the fraction of the box's volume within ``radius`` of a sample, with its binomial
  standard error ``within_stderr``;
* ``axis_bins``: on each axis, the fraction of :data:`AXIS_BINS` equal intervals of ``[0, 1]``
  that hold a sample's coordinate (``axis_bins_min`` over the axes, and their mean): how well
  the sample's one-dimensional projections spread (a regular grid of ``m`` points per axis
  hits ``m`` of them; ``N = 2^k >= 2 AXIS_BINS`` scrambled Sobol points, each projection
  stratified in ``N`` equal intervals, every one).
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: Equal intervals per axis of the per-axis projection count (``axis_bins``).
AXIS_BINS = 100
#: Probes climbed from, the farthest first, and the steps of each climb.
CLIMBS = 64
CLIMB_STEPS = 40


def scaled(X: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The rows of ``X`` in the box's scaled units (the box onto ``[0, 1]^n``)."""
    return (np.asarray(X, dtype=float) - lo) / (hi - lo)


def _climb(tree: Any, U: np.ndarray, P: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest-sample distances of the rows of ``P`` after a hill climb from each (see the
    module docstring), and the points climbed to; each value is the distance of its point,
    a point of the cube, to its nearest sample."""
    P, d = P.copy(), d.copy()
    step = np.maximum(d, 1e-3)
    for _ in range(CLIMB_STEPS):
        _, idx = tree.query(P)
        away = P - U[idx]
        norm = np.linalg.norm(away, axis=1, keepdims=True)
        away = np.where(norm > 0, away / np.maximum(norm, 1e-300), 0.0)
        Q = np.clip(P + step[:, None] * away, 0.0, 1.0)
        dq, _ = tree.query(Q)
        better = dq > d
        P[better], d[better] = Q[better], dq[better]
        step = np.where(better, step * 1.5, step * 0.5)
    return d, P


def coverage(U: np.ndarray, probes: int, radius: float, rng: np.random.Generator) -> dict[str, Any]:
    """The coverage numbers of the sample ``U`` (rows in the unit cube; module docstring),
    measured with ``probes`` uniform random points drawn from ``rng``."""
    from scipy.spatial import cKDTree

    U = np.atleast_2d(np.asarray(U, dtype=float))
    N, n = U.shape
    bins = np.clip(np.floor(U * AXIS_BINS), 0, AXIS_BINS - 1).astype(int)
    per_axis = [np.unique(bins[:, i]).size / AXIS_BINS for i in range(n)] if N else [0.0] * n
    out: dict[str, Any] = {
        "units": "box scaled to the unit cube",
        "samples": int(N),
        "probes": int(probes),
        "axis_bins": AXIS_BINS,
        "axis_bins_min": float(min(per_axis)),
        "axis_bins_mean": float(np.mean(per_axis)),
        "radius": float(radius),
    }
    if N == 0 or probes <= 0:
        return out | {"dispersion": None, "hole": None, "median_distance": None, "within": None, "within_stderr": None}
    tree = cKDTree(U)
    P = rng.uniform(size=(probes, n))
    d, _ = tree.query(P)
    top = np.argsort(-d)[:CLIMBS]
    climbed, Q = _climb(tree, U, P[top], d[top])
    far = int(np.argmax(climbed))  # the climbs start from the farthest probes: never below d.max()
    p = float(np.mean(d <= radius))
    return out | {
        "dispersion": float(climbed[far]),
        "hole": Q[far].tolist(),
        "median_distance": float(np.median(d)),
        "within": p,
        "within_stderr": float(np.sqrt(p * (1 - p) / probes)),
    }


def grid_dispersion(resolution: list[int]) -> float:
    """The exact covering radius, in scaled units, of the regular grid with ``resolution[i]``
    points on axis ``i`` (end points included, each ``>= 2``): half the diagonal of a cell."""
    return float(0.5 * np.sqrt(sum(1.0 / (m - 1) ** 2 for m in resolution)))
