"""The point sets of the audit: the grid, directions on the sphere, random starts, the
choice of spread-out or distinct points among scored ones, and the projection of points into
the regions searched."""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

#: Fewest points per axis of the audit's regular grid: with fewer (``floor(budget^(1/n)) < 3``,
#: e.g. 100 000 points in 12-D) the grid would be the box's corners only, and
#: :func:`grid_points` samples the box with scrambled Sobol points instead.
MIN_GRID_PER_AXIS = 3
#: From this dimension on the first stage is scrambled Sobol points, whatever the budget. The
#: numbers (100 000 points, the box scaled to the unit cube, ``lyapcert.verify.falsify.coverage``):
#: in 4-D the grid (17 per axis) has covering radius 0.062 against >= 0.080 for Sobol and
#: the same median nearest-point distance (0.035, 0.034); in 5-D (10 per axis) 0.124 against
#: >= 0.146, medians 0.071 and 0.067; in 6-D the grid has 6 points per axis and uses 46 656 of
#: the points, median distance 0.140 against 0.108, 8% of the box within 0.1 of a point
#: against 36%, and each axis sees 6 values against 100 000. A small violation is found when a
#: point falls within its radius, so the median distance and the fraction within a radius are
#: what the first stage is for: from 6-D on the grid loses them.
SOBOL_FROM_DIM = 6


def sobol_in(lo: np.ndarray, hi: np.ndarray, count: int, seed: Any) -> np.ndarray:
    """``count`` scrambled Sobol points of the box ``[lo, hi]`` (``scipy.stats.qmc.Sobol``,
    scrambled by ``numpy.random.default_rng(seed)``)."""
    from scipy.stats import qmc

    with warnings.catch_warnings():  # "balance properties ... n = 2^m": any count is allowed
        warnings.simplefilter("ignore", UserWarning)
        U = qmc.Sobol(d=lo.size, scramble=True, seed=np.random.default_rng(seed)).random(max(count, 1))
    return np.asarray(lo + U * (hi - lo))[:count]


def grid_points(lo: np.ndarray, hi: np.ndarray, budget: int, seed: int = 0) -> tuple[np.ndarray, dict[str, Any]]:
    """The first-stage points of the audit and what they cover: ``(points (N, n), info)``.

    Below :data:`SOBOL_FROM_DIM` dimensions, the regular grid with ``m = floor(budget^(1/n))``
    points per axis when ``m >= 3`` (``info``: ``sampling="grid"``, ``resolution=[m] * n``,
    ``spacing`` the largest grid step, and ``start_distance = 3 spacing``, the least distance
    between two IPOPT starts); else ``budget`` scrambled Sobol points of the box
    (:func:`sobol_in` with ``seed``; ``sampling="sobol"``, ``resolution=[]``, ``spacing`` the
    side of the cube each point stands for, ``(volume / budget)^(1/n)``, which is also
    ``start_distance``) among them the box's centre and the target (the origin, when in the box).
    """
    n = lo.size
    m = int(np.floor(budget ** (1.0 / n) + 1e-9))
    if m >= MIN_GRID_PER_AXIS and n < SOBOL_FROM_DIM:
        axes = [np.linspace(lo[i], hi[i], m) for i in range(n)]
        mesh = np.meshgrid(*axes, indexing="ij")
        X = np.stack([a.ravel() for a in mesh], axis=1)
        spacing = float(np.max((hi - lo) / (m - 1)))
        return X, {"sampling": "grid", "resolution": [m] * n, "spacing": spacing, "start_distance": 3 * spacing}
    centre = 0.5 * lo + 0.5 * hi
    extra = [centre] + ([np.zeros(n)] if np.all(lo <= 0) and np.all(hi >= 0) and np.any(centre != 0) else [])
    X = np.vstack([sobol_in(lo, hi, max(budget - len(extra), 1), seed), *extra])
    spacing = float(np.exp(np.mean(np.log(hi - lo))) / X.shape[0] ** (1.0 / n))
    return X, {"sampling": "sobol", "resolution": [], "spacing": spacing, "start_distance": spacing, "seed": int(seed)}


def directions(n: int, count: int, rng: np.random.Generator) -> np.ndarray:
    """Unit vectors of ``R^n``: ``+-1`` in 1-D; ``count`` equally spaced angles with a random
    offset in 2-D; else ``count`` uniform random ones plus the ``2n`` axis directions."""
    if n == 1:
        return np.array([[1.0], [-1.0]])
    if n == 2:
        t = (np.arange(count) + rng.uniform()) * 2 * np.pi / count
        return np.stack([np.cos(t), np.sin(t)], axis=1)
    d = rng.normal(size=(count, n))
    return np.vstack([d / np.linalg.norm(d, axis=1, keepdims=True), np.eye(n), -np.eye(n)])


def random_in_box(lo: np.ndarray, hi: np.ndarray, r_min: float, count: int, rng: np.random.Generator) -> np.ndarray:
    """Up to ``count`` uniform random points of the box with ``|x| >= r_min`` (rejection
    sampling, at most 100 rounds)."""
    pts: list[np.ndarray] = []
    tries = 0
    while len(pts) < count and tries < 100:
        P = rng.uniform(lo, hi, size=(max(count, 8), lo.size))
        pts.extend(P[np.linalg.norm(P, axis=1) >= r_min])
        tries += 1
    return np.array(pts[:count]).reshape(-1, lo.size)


def spread_top(X: np.ndarray, s: np.ndarray, k: int, min_dist: float, pool: int = 0) -> np.ndarray:
    """Indices of up to ``k`` highest-scoring rows (finite scores, among the
    ``max(50 k, 5000) + pool`` best), no two closer than ``min_dist``. ``pool``: more
    candidates, for points crowded near the best (the adaptive rounds' points)."""
    if k <= 0 or X.shape[0] == 0:
        return np.zeros(0, dtype=int)
    s = np.where(np.isfinite(s), s, -np.inf)
    order = np.argsort(-s, kind="stable")[: max(50 * k, 5000) + pool]
    order = order[np.isfinite(s[order])]
    eligible = np.ones(order.size, dtype=bool)
    chosen: list[int] = []
    while len(chosen) < k and eligible.any():  # greedy, best first: each pick rules out its neighbours
        pos = int(np.argmax(eligible))
        i = int(order[pos])
        chosen.append(i)
        eligible &= np.linalg.norm(X[order] - X[i], axis=1) >= min_dist
        eligible[pos] = False
    return np.array(chosen, dtype=int)


def dedup(points: np.ndarray, s: np.ndarray, tol: float) -> list[int]:
    """Indices of the points kept, best score first, dropping any within ``tol`` of a kept one."""
    order = np.argsort(-s, kind="stable")
    kept: list[int] = []
    for i in order:
        if all(np.linalg.norm(points[i] - points[j]) > tol for j in kept):
            kept.append(int(i))
    return kept


def onto_shell(P: np.ndarray, r_in: float, r_out: float) -> np.ndarray:
    """Each row scaled along its ray into the shell ``r_in <= |x| <= r_out``."""
    P = np.array(P, dtype=float)
    r = np.linalg.norm(P, axis=1, keepdims=True)
    return P * (np.clip(r, r_in, r_out) / np.maximum(r, 1e-300))


def into_box_outside_ball(P: np.ndarray, lo: np.ndarray, hi: np.ndarray, r_min: float) -> np.ndarray:
    """Each row clipped to the box and, if then inside the ball ``|x| < r_min`` (and not 0),
    scaled out to its sphere and clipped again."""
    P = np.clip(np.array(P, dtype=float), lo, hi)
    r = np.linalg.norm(P, axis=1, keepdims=True)
    small = (r < r_min)[:, 0] & (r[:, 0] > 0)
    P[small] *= r_min / r[small]
    return np.clip(P, lo, hi)
