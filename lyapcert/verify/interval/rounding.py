"""Outward rounding of float64 bounds: the contract every interval operation relies on.

Every bound of an inexact operation is moved outward by at least what ``np.nextafter(x,
-+inf)`` does -- computed as ``x (1 -+ 2^-52)`` (for a normal ``x`` this rounds at least one
float outward, since the exact product is at least one ulp away) minus or plus ``2^-900``
(for 0 and subnormals; ``2^-900`` rather than a subnormal keeps widened bounds near 0
normal numbers, out of the slow subnormal range of the FPU):

* at least 1 ulp (:func:`round_down`, :func:`round_up`) for ``+ - * /``, ``sqrt``, ``sq``,
  ``twice`` and ``inv``, which IEEE 754 requires to be correctly rounded (round to nearest:
  the exact result is within half an ulp of the computed one); a sum or difference that
  rounds into the subnormal range is exact and is not pushed past 0 (:func:`round_down_sum`,
  :func:`round_up_sum`), so sums of nonnegative terms stay >= 0. Assumed: the FPU rounds to
  nearest and keeps subnormals (NumPy never changes either; :func:`fpu_check` verifies both
  on every evaluation and raises otherwise, e.g. after ``torch.set_flush_denormal(True)``).
* at least 7 ulps (a relative ``LIBM_ULPS * 2^-52``; :func:`round_down_libm`,
  :func:`round_up_libm`) for ``exp, expm1, log, log1p, tanh, sinh, cosh, sin, cos, atan,
  asinh, asin, acos, atanh, acosh, hypot`` and ``power``. Assumed: NumPy's float64
  implementations of these (its SIMD loops or the platform libm) return, for a finite
  float64 input, a result within 4 ulps of the exact value. NumPy's own accuracy tests hold
  its SIMD float64 loops to that bound, and glibc documents at most 1-3 ulps for them on
  x86_64; the factor ~2 is margin, not measurement (``tests/verify/interval/test_interval.py`` checks
  samples against 60-digit mpmath). Results are then clipped to the function's exact range
  (``tanh`` in ``[-1, 1]``, ``exp >= 0``, ...), which is always sound.
* exact operations are not widened: ``neg, fabs, fmax, fmin, sign, floor, ceil``,
  comparisons, ``if_else_zero`` and copies.

No helper returns NaN for a non-NaN input, nor ``+inf`` as a lower bound or ``-inf`` as an
upper one (so ``inf - inf`` cannot occur between bounds).
"""

from __future__ import annotations

import numpy as np

#: One ulp of 1.
EPS = 2.0**-52
#: Relative widening of the libm functions: 8 ulps of 1 (at least 7 ulps of the result).
LIBM_ULPS = 8
LIBM_REL = LIBM_ULPS * EPS
#: Absolute part of a widening: far above the subnormals (2^-1074 .. 2^-1022), so that a
#: bound pushed off 0 stays a normal number (and is still sound).
TINY = 2.0**-900
#: The largest finite float64.
MAX = float(np.finfo(np.float64).max)
_DOWN, _UP = 1.0 - EPS, 1.0 + EPS
_LIBM_DOWN, _LIBM_UP = 1.0 - LIBM_REL, 1.0 + LIBM_REL


def round_down(x):
    """A float below ``x`` by at least 1 ulp (``x (1 -+ 2^-52)`` rounds at least one float
    down for a normal ``x``; ``- 2^-900`` covers subnormals and 0), never ``+inf``.

    Equivalent to ``np.nextafter(x, -inf)`` or lower, but made of SIMD multiplies and minima.
    """
    return np.minimum(np.minimum(x * _DOWN, x * _UP) - TINY, MAX)


def round_up(x):
    """A float above ``x`` by at least 1 ulp, never ``-inf`` (see :func:`round_down`)."""
    return np.maximum(np.maximum(x * _DOWN, x * _UP) + TINY, -MAX)


def round_down_sum(s):
    """Lower bound of a computed sum or difference: as :func:`round_down` for a normal ``s``,
    but without the ``- 2^-900``: IEEE 754 sums in the subnormal range are exact, so 0 stays 0
    and sums of nonnegative terms stay >= 0."""
    return np.minimum(np.minimum(s * _DOWN, s * _UP), MAX)


def round_up_sum(s):
    """Upper bound of a computed sum or difference (see :func:`round_down_sum`)."""
    return np.maximum(np.maximum(s * _DOWN, s * _UP), -MAX)


def round_down_libm(x):
    """Lower bound of a libm result: at least 7 ulps below (never NaN, also for +-inf)."""
    return np.minimum(np.minimum(x * _LIBM_DOWN, x * _LIBM_UP) - TINY, MAX)


def round_up_libm(x):
    """Upper bound of a libm result: at least 7 ulps above (never NaN, also for +-inf)."""
    return np.maximum(np.maximum(x * _LIBM_DOWN, x * _LIBM_UP) + TINY, -MAX)


def fpu_check() -> None:
    """Raise unless float64 arithmetic rounds to nearest and keeps subnormals.

    The rounding above assumes both. NumPy never changes them, but a thread can (e.g.
    ``torch.set_flush_denormal(True)``, which lyapcert's training loop sets and restores).
    """
    one, t = np.array([1.0]), np.array([3.0 * 2.0**-54])
    nearest = (one + t)[0] == 1.0 + 2.0**-52 and (-one - t)[0] == -(1.0 + 2.0**-52)
    subnormal = (np.array([2.0**-1022]) * 0.5)[0] != 0.0 and (np.array([2.0**-1074]) * 1.0)[0] != 0.0
    if not (nearest and subnormal):
        raise RuntimeError(
            "the floating-point unit does not round to nearest with subnormals kept "
            f"(round to nearest: {nearest}, subnormals: {subnormal}); interval bounds would not be sound. "
            "Call torch.set_flush_denormal(False) (or undo whatever set the FPU mode) first."
        )
