"""The check that a network rebuilt as CasADi computes what its source computes.

:func:`~lyapcert.verify.from_torch` and :func:`~lyapcert.verify.from_onnx` rebuild a network
node by node; before the verifiers may use the result, it is evaluated beside its source (the
torch module, ONNX Runtime) at random points of a box and refused where a row differs by more
than ``rtol (|reference| + scale)``, ``scale`` being the largest ``|reference|`` of that output
over the points (NaN agrees with NaN only).
"""

from __future__ import annotations

from typing import Any

import numpy as np


def sample_box(dim: int, check_box: Any, n: int, seed: int) -> np.ndarray:
    """``max(n, 1)`` points ``(n, dim)`` drawn uniformly from ``check_box = (lo, hi)``
    (default ``[-1, 1]^dim``) with ``numpy.random.default_rng(seed)``."""
    lo, hi = (-np.ones(dim), np.ones(dim)) if check_box is None else (np.asarray(b, dtype=float) for b in check_box)
    return np.random.default_rng(seed).uniform(lo, hi, size=(max(int(n), 1), dim))


def first_mismatch(reference: np.ndarray, rebuilt: np.ndarray, rtol: float) -> int | None:
    """The index of the first row where ``rebuilt`` differs from ``reference`` (both
    ``(points, outputs)``) beyond the module docstring's tolerance, or None when none does."""
    scale = np.nanmax(np.abs(reference), axis=0, initial=0.0) + 1e-300
    close = (np.abs(reference - rebuilt) <= rtol * (np.abs(reference) + scale)) | (np.isnan(reference) & np.isnan(rebuilt))
    bad = np.flatnonzero(~close.all(axis=1))
    return int(bad[0]) if bad.size else None
