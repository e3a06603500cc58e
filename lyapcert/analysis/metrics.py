"""Reproduction metrics of a learned field against demonstrations.

* :func:`velocity_rmse` -- ``V_rmse``;
* :func:`swept_error_area` -- SEA, 2-D only, as in common LASA benchmarking code;
* :func:`dtw_distance` -- dynamic time warping with a Euclidean local cost;
* :func:`final_distance` -- how far a rollout ended from the target.
"""

from __future__ import annotations

import numpy as np

from ..errors import DimensionError, UnknownNameError


def _curve(a, what: str) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    if a.ndim != 2 or a.shape[0] < 2:
        raise DimensionError(f"{what} must have shape (T >= 2, n), got {a.shape}")
    return a


def velocity_rmse(demo_velocities: np.ndarray, predicted_velocities: np.ndarray) -> float:
    """``V_rmse = sqrt(mean_i |xi_dot_i - f(xi_i)|^2)`` over demonstration samples ``i``.

    The mean is over samples of the squared Euclidean error (not over coordinates), in the
    units of the arrays given (pass data units to compare with the paper's Tables II-III).
    """
    a, b = np.asarray(demo_velocities, dtype=float), np.asarray(predicted_velocities, dtype=float)
    if a.shape != b.shape or a.ndim != 2:
        raise DimensionError(f"expected two (N, n) arrays of the same shape, got {a.shape} and {b.shape}")
    return float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=1))))


def resample_by_arc_length(curve: np.ndarray, n: int) -> np.ndarray:
    """``n`` points evenly spaced along the polyline ``curve`` (first and last kept)."""
    curve = _curve(curve, "curve")
    seg = np.linalg.norm(np.diff(curve, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] == 0:
        return np.repeat(curve[:1], n, axis=0)
    target = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(target, s, curve[:, k]) for k in range(curve.shape[1])], axis=1)


def _triangle_area(a, b, c) -> np.ndarray:
    return 0.5 * np.abs((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1]))


def swept_error_area(reproduction: np.ndarray, demonstration: np.ndarray, method: str = "arc_length") -> float:
    """SEA: the area swept between a reproduction and its demonstration (2-D only).

    The measure sums the areas of the quadrilaterals ``(d_i, d_{i+1}, r_{i+1}, r_i)`` between
    consecutive corresponding points of the demonstration ``d`` and the reproduction ``r``, the
    definition used for LASA since Khansari-Zadeh & Billard (CLF-DM, 2014). Implementations
    differ in how ``r_i`` is put in correspondence with ``d_i``:
    ``method="arc_length"`` (default) resamples the reproduction by arc length to the
    demonstration's number of samples, which makes SEA a measure of the path's shape;
    ``method="time"`` takes the reproduction sample by sample as given (it must have as many
    samples as the demonstration, e.g. a rollout at the demonstration's time stamps), which
    also penalises timing. Areas are in squared data units (mm^2 for LASA); metric details
    may differ from the paper's tables. Each quadrilateral is split into the triangles
    ``(d_i, d_{i+1}, r_{i+1})`` and ``(d_i, r_{i+1}, r_i)``, whose absolute areas are added,
    so a quadrilateral that crosses itself (the curves cross) counts both lobes instead of
    their difference.
    """
    d = _curve(demonstration, "demonstration")
    r = _curve(reproduction, "reproduction")
    if d.shape[1] != 2 or r.shape[1] != 2:
        raise DimensionError(f"SEA is defined for 2-D curves; got dimensions {r.shape[1]} and {d.shape[1]}")
    if method == "arc_length":
        r = resample_by_arc_length(r, len(d))
    elif method == "time":
        if len(r) != len(d):
            raise DimensionError(f"method='time' needs as many samples as the demonstration ({len(d)}), got {len(r)}")
    else:
        raise UnknownNameError(f"method must be 'arc_length' or 'time', got {method!r}")
    a1 = _triangle_area(d[:-1], d[1:], r[1:])
    a2 = _triangle_area(d[:-1], r[1:], r[:-1])
    return float(np.sum(a1 + a2))


def dtw_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Dynamic time warping distance with Euclidean local cost.

    ``D[i, j] = |a_i - b_j| + min(D[i-1, j], D[i, j-1], D[i-1, j-1])``, ``D[0, 0] = |a_0 - b_0|``;
    returns ``D[-1, -1]``, the least total cost of a monotone alignment of the two curves.
    """
    a, b = _curve(a, "a"), _curve(b, "b")
    if a.shape[1] != b.shape[1]:
        raise DimensionError(f"curves must have the same dimension, got {a.shape[1]} and {b.shape[1]}")
    cost = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=-1)
    n, m = cost.shape
    D = np.full((n + 1, m + 1), np.inf)
    D[0, 0] = 0.0
    for i in range(1, n + 1):
        row, prev = D[i], D[i - 1]
        ci = cost[i - 1]
        # the diagonal and vertical moves are vectorised; the horizontal one is a running scan
        best = np.minimum(prev[1:], prev[:-1]) + ci
        for j in range(1, m + 1):
            v = best[j - 1]
            h = row[j - 1] + ci[j - 1]
            row[j] = v if v < h else h
    return float(D[n, m])


def final_distance(rollout_path: np.ndarray, target: np.ndarray | None = None) -> float:
    """Distance of a rollout's last state to the target (the origin by default)."""
    p = _curve(rollout_path, "rollout")
    t = np.zeros(p.shape[1]) if target is None else np.asarray(target, dtype=float)
    return float(np.linalg.norm(p[-1] - t))
