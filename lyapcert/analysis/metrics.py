"""Reproduction metrics of a learned field against demonstrations."""

from __future__ import annotations

import numpy as np

from ..errors import DimensionError


def velocity_rmse(demo_velocities: np.ndarray, predicted_velocities: np.ndarray) -> float:
    """``V_rmse = sqrt(mean_i |xi_dot_i - f(xi_i)|^2)`` over demonstration samples ``i``.

    The mean is over samples of the squared Euclidean error (not over coordinates), in the
    units of the arrays given (pass data units to compare with the paper's Tables II-III).
    """
    a, b = np.asarray(demo_velocities, dtype=float), np.asarray(predicted_velocities, dtype=float)
    if a.shape != b.shape or a.ndim != 2:
        raise DimensionError(f"expected two (N, n) arrays of the same shape, got {a.shape} and {b.shape}")
    return float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=1))))
