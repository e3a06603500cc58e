"""Euclidean norms that neither underflow nor overflow, for the ball tests of the verifiers.

``sqrt(sum x_i^2)`` loses every digit below ``|x| ~ 1e-162`` (the squares underflow to 0,
so a box of ``[-1e-170, 1e-170]^2`` would count as inside any ball) and overflows above
``~1e154``. :func:`row_norms` scales each row by its largest entry first,
``|x| = s sqrt(sum (x_i / s)^2)`` with ``s = max |x_i|``, which is exact up to a few ulps over
the whole float64 range. Comparisons against a radius keep a relative margin of
:data:`MARGIN` on the safe side, far above those ulps.
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: Relative margin on every norm comparison, on the side that keeps the test sound.
MARGIN = 1e-9


def row_norms(A: np.ndarray) -> np.ndarray:
    """``|A_i|`` per row of ``A`` (``(N, n)``), scaled so that it neither underflows nor overflows."""
    A = np.abs(np.asarray(A, dtype=np.float64))
    s = A.max(axis=1) if A.shape[1] else np.zeros(A.shape[0])
    safe = np.where(s > 0, s, 1.0)
    with np.errstate(over="ignore"):
        q = A / safe[:, None]
        return np.where(s > 0, safe * np.sqrt(np.sum(q * q, axis=1)), 0.0)


def box_far_norm(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """An upper bound of ``max |x|`` over each box ``[lo, hi]`` (its farthest corner)."""
    return row_norms(np.maximum(np.abs(lo), np.abs(hi))) * (1.0 + MARGIN)


def box_near_norm(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """A lower bound of ``min |x|`` over each box ``[lo, hi]`` (0 when it holds the origin)."""
    nearest = np.where(lo > 0, lo, np.where(hi < 0, -hi, 0.0))
    return row_norms(nearest) * (1.0 - MARGIN)


def outside_ball(P: np.ndarray, r: float) -> np.ndarray:
    """Rows of ``P`` with ``|P_i| >= r`` (those surely outside the open ball)."""
    return row_norms(P) * (1.0 - MARGIN) >= r


def scaled_diameter(lo: np.ndarray, hi: np.ndarray, factor: float) -> float:
    """``factor |hi - lo|`` of one box (``factor <= 1``), without overflow at ``lo, hi ~ -+1.7e308``."""
    return float(row_norms((factor * np.asarray(hi, float) - factor * np.asarray(lo, float))[None, :])[0])


def midpoints(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``(lo + hi) / 2`` without overflow, clipped into ``[lo, hi]``."""
    return np.clip(0.5 * lo + 0.5 * hi, lo, hi)


def half_widths(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``(hi - lo) / 2`` elementwise, without overflow."""
    return 0.5 * hi - 0.5 * lo


def uniform_in_boxes(rng: np.random.Generator, lo: np.ndarray, hi: np.ndarray, size: Any = None) -> np.ndarray:
    """Uniform points in the boxes ``[lo, hi]`` (broadcast), without overflow at ``+-1.7e308``."""
    u = rng.uniform(-1.0, 1.0, size=size if size is not None else np.broadcast(lo, hi).shape)
    return np.clip(midpoints(lo, hi) + half_widths(lo, hi) * u, lo, hi)
