"""Interval extensions of the CasADi operations, on NumPy arrays of ``B`` boxes at once.

Each ``i_<op>(al, ah[, bl, bh])`` takes the bounds of its operands (arrays of shape ``(B,)``
or floats) and returns ``(lo, hi)`` with ``lo <= op(a, b) <= hi`` for every ``a`` in ``[al,
ah]`` and ``b`` in ``[bl, bh]`` at which ``op`` is defined, rounded outward as stated in
:mod:`~lyapcert.verify.interval.rounding`. An operation that can leave its domain (``sqrt``
or ``log`` of a negative number, a division by an interval holding 0, a pole of a power)
returns a third value, a *flag*: ``None`` when the operation is defined on every box, else a
boolean array that is False on the boxes where it may not be. Comparisons and logic
operations return the same kind of flag for *continuity* (False where the result is not
decided on the box). Where the operation is undefined on a whole box its bounds are ``[-inf,
inf]``; no bound is ever NaN (``0 * inf`` at an interval corner is taken as 0: the values
themselves are finite).

``sin`` and ``cos`` return ``[-1, 1]`` on inputs wider than ``2 pi`` or beyond ``|x| > 1e6``;
otherwise an extremum of the function is included whenever one lies within ``1e-9`` periods
of the input interval (over-inclusion is sound).

Bounds may overflow to ``+-inf`` or meet ``log(0)`` on the way, which is sound; the
operations are meant to run under ``np.errstate(all="ignore")``, as
:class:`~lyapcert.verify.interval.IntervalFunction` runs them (:func:`i_constpow`, which
callers use on its own, sets it itself).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .rounding import round_down, round_down_libm, round_down_sum, round_up, round_up_libm, round_up_sum

_TWO_PI = 2.0 * math.pi
#: Beyond this magnitude ``sin`` and ``cos`` return ``[-1, 1]``.
_TRIG_MAX = 1e6
#: Periods of slack when deciding whether an interval holds an extremum of ``sin`` / ``cos``.
_TRIG_TOL = 1e-9


# ---------------------------------------------------------------------------- flags
def false_where(mask):
    """A defined/continuous flag: None (all True) unless ``mask`` (True = bad) holds somewhere."""
    if np.ndim(mask) == 0:
        return None if not mask else np.zeros(1, dtype=bool)  # broadcast later
    return None if not mask.any() else ~mask


def flag_and(a, b):
    """``a & b`` for flags that may be None (all True)."""
    if a is None:
        return b
    if b is None:
        return a
    return a & b


def flag_or_mask(flag, mask):
    """``flag | mask`` for a flag that may be None (all True)."""
    return None if flag is None else (flag | mask)


# ---------------------------------------------------------------------------- binary ops
def i_add(al, ah, bl, bh):
    """``[a] + [b]``, rounded outward."""
    return round_down_sum(al + bl), round_up_sum(ah + bh)


def i_sub(al, ah, bl, bh):
    """``[a] - [b]``, rounded outward."""
    return round_down_sum(al - bh), round_up_sum(ah - bl)


def i_mul(al, ah, bl, bh):
    """``[a] * [b]``: hull of the corner products; ``0 * inf`` corners count as 0."""
    p1, p2, p3, p4 = al * bl, al * bh, ah * bl, ah * bh
    lo = np.fmin(np.fmin(p1, p2), np.fmin(p3, p4))
    hi = np.fmax(np.fmax(p1, p2), np.fmax(p3, p4))
    if np.isnan(lo).any():  # all four corners 0 * inf (then hi is NaN too): the product is 0
        lo, hi = np.where(np.isnan(lo), 0.0, lo), np.where(np.isnan(hi), 0.0, hi)
    return round_down(lo), round_up(hi)


def i_mulc(al, ah, c):
    """``c * [a]`` for a constant ``c``."""
    if c == 0.0:
        return np.zeros(np.shape(al)), np.zeros(np.shape(al))
    if c > 0:
        return round_down(al * c), round_up(ah * c)
    return round_down(ah * c), round_up(al * c)


def i_sq(al, ah):
    """``[a]^2``: from ``min |a|^2`` (0 where ``[a]`` holds 0) to ``max |a|^2``."""
    straddle = (al < 0) & (ah > 0)
    aa, ab = np.abs(al), np.abs(ah)
    m = np.where(straddle, 0.0, np.minimum(aa, ab))
    M = np.maximum(aa, ab)
    return np.maximum(round_down(m * m), 0.0), round_up(M * M)


def i_div(al, ah, bl, bh):
    """``[a] / [b]``; ``[-inf, inf]`` (and not defined) where ``[b]`` holds 0."""
    zero = (bl <= 0) & (bh >= 0)
    q1, q2, q3, q4 = al / bl, al / bh, ah / bl, ah / bh
    lo = np.fmin(np.fmin(q1, q2), np.fmin(q3, q4))
    hi = np.fmax(np.fmax(q1, q2), np.fmax(q3, q4))
    lo, hi = round_down(lo), round_up(hi)
    if np.any(zero):
        lo, hi = np.where(zero, -np.inf, lo), np.where(zero, np.inf, hi)
        return lo, hi, false_where(zero)
    return lo, hi, None


def i_divc(al, ah, c):
    """``[a] / c`` for a nonzero constant."""
    if c > 0:
        return round_down(al / c), round_up(ah / c)
    return round_down(ah / c), round_up(al / c)


def i_inv(al, ah):
    """``1 / [a]``; ``[-inf, inf]`` (and not defined) where ``[a]`` holds 0."""
    zero = (al <= 0) & (ah >= 0)
    lo, hi = round_down(1.0 / ah), round_up(1.0 / al)
    if np.any(zero):
        return np.where(zero, -np.inf, lo), np.where(zero, np.inf, hi), false_where(zero)
    return lo, hi, None


def i_fmax(al, ah, bl, bh):
    return np.maximum(al, bl), np.maximum(ah, bh)


def i_fmin(al, ah, bl, bh):
    return np.minimum(al, bl), np.minimum(ah, bh)


def _truth(certain, impossible):
    lo = np.where(certain, 1.0, 0.0)
    hi = np.where(impossible, 0.0, 1.0)
    return lo, hi, false_where(lo != hi)


def i_lt(al, ah, bl, bh):
    return _truth(ah < bl, al >= bh)


def i_le(al, ah, bl, bh):
    return _truth(ah <= bl, al > bh)


def i_eq(al, ah, bl, bh):
    return _truth((al == ah) & (bl == bh) & (al == bl), (ah < bl) | (bh < al))


def i_ne(al, ah, bl, bh):
    return _truth((ah < bl) | (bh < al), (al == ah) & (bl == bh) & (al == bl))


def surely_nonzero(l, h):
    """Where ``[l, h]`` does not hold 0 (a condition that is surely true)."""
    return np.asarray((l > 0) | (h < 0))


def surely_zero(l, h):
    """Where ``[l, h]`` is ``[0, 0]`` (a condition that is surely false)."""
    return np.asarray((l == 0) & (h == 0))


def i_and(al, ah, bl, bh):
    return _truth(surely_nonzero(al, ah) & surely_nonzero(bl, bh), surely_zero(al, ah) | surely_zero(bl, bh))


def i_or(al, ah, bl, bh):
    return _truth(surely_nonzero(al, ah) | surely_nonzero(bl, bh), surely_zero(al, ah) & surely_zero(bl, bh))


def i_pow(al, ah, bl, bh):
    """``[a] ** [b]``. A constant exponent (the same point interval in every column, as CasADi
    builds ``x ** 2`` without simplification) goes to :func:`i_constpow`, which, like C's
    ``pow``, is defined for a negative base and an integer exponent. A varying exponent is
    defined for ``a >= 0`` only (hull there; ``0 ** b`` with ``b < 0`` is a pole)."""
    bl_, bh_ = np.asarray(bl), np.asarray(bh)
    if bl_.size and np.all(bl_ == bh_) and np.all(bl_ == bl_.flat[0]) and np.isfinite(bl_.flat[0]):
        return i_constpow(al, ah, float(bl_.flat[0]))
    neg = al < 0
    xl = np.maximum(al, 0.0)
    c = [np.power(u, v) for u in (xl, ah) for v in (bl, bh)]
    lo = np.fmin(np.fmin(c[0], c[1]), np.fmin(c[2], c[3]))
    hi = np.fmax(np.fmax(c[0], c[1]), np.fmax(c[2], c[3]))
    lo, hi = np.maximum(round_down_libm(lo), 0.0), round_up_libm(hi)
    bad = neg | (ah < 0) | ((al <= 0) & (bl < 0))  # 0 ** negative is a pole
    if np.any(ah < 0):
        lo, hi = np.where(ah < 0, -np.inf, lo), np.where(ah < 0, np.inf, hi)
    return lo, hi, false_where(bad)


def i_constpow(al, ah, c):
    """``[a] ** c`` for a constant exponent ``c`` (integer or not)."""
    with np.errstate(all="ignore"):
        if c == round(c) and abs(c) < 2**53:
            n = int(round(c))
            if n == 0:
                return np.ones(np.shape(al)), np.ones(np.shape(al)), None
            if n == 1:
                return al, ah, None
            if n == 2:
                lo, hi = i_sq(al, ah)
                return lo, hi, None
            straddle = (al <= 0) & (ah >= 0)
            if n > 0 and n % 2 == 0:  # even: min |a| ... max |a|
                aa, ab = np.abs(al), np.abs(ah)
                m = np.where(straddle, 0.0, np.minimum(aa, ab))
                M = np.maximum(aa, ab)
                return np.maximum(round_down_libm(np.power(m, n)), 0.0), round_up_libm(np.power(M, n)), None
            if n > 0:  # odd: increasing
                return round_down_libm(np.power(al, n)), round_up_libm(np.power(ah, n)), None
            # negative integer: undefined at 0
            if n % 2 == 0:
                aa, ab = np.abs(al), np.abs(ah)
                lo = round_down_libm(np.power(np.maximum(aa, ab), n))
                hi = round_up_libm(np.power(np.minimum(aa, ab), n))
                lo = np.maximum(lo, 0.0)
            else:
                lo, hi = round_down_libm(np.power(ah, n)), round_up_libm(np.power(al, n))
            if np.any(straddle):
                lo, hi = np.where(straddle, -np.inf, lo), np.where(straddle, np.inf, hi)
            return lo, hi, false_where(straddle)
        # non-integer exponent: defined for a >= 0 (a > 0 if c < 0)
        bad = (al < 0) if c > 0 else (al <= 0)
        xl = np.maximum(al, 0.0)
        if c > 0:
            lo, hi = np.maximum(round_down_libm(np.power(xl, c)), 0.0), round_up_libm(np.power(np.maximum(ah, 0.0), c))
        else:
            lo, hi = np.maximum(round_down_libm(np.power(np.maximum(ah, 0.0), c)), 0.0), round_up_libm(np.power(xl, c))
        empty = ah < 0 if c > 0 else ah <= 0
        if np.any(empty):
            lo, hi = np.where(empty, -np.inf, lo), np.where(empty, np.inf, hi)
        return lo, hi, false_where(bad)


def _mignitude(l, h):
    """``min |x|`` over ``[l, h]`` (0 where the interval holds 0)."""
    return np.where((l <= 0) & (h >= 0), 0.0, np.minimum(np.abs(l), np.abs(h)))


def _magnitude(l, h):
    """``max |x|`` over ``[l, h]``."""
    return np.maximum(np.abs(l), np.abs(h))


def i_hypot(al, ah, bl, bh):
    """``hypot([a], [b])``: increasing in ``|a|`` and ``|b|``."""
    lo = np.maximum(round_down_libm(np.hypot(_mignitude(al, ah), _mignitude(bl, bh))), 0.0)
    return lo, round_up_libm(np.hypot(_magnitude(al, ah), _magnitude(bl, bh)))


# ---------------------------------------------------------------------------- unary ops
def i_neg(al, ah):
    return -ah, -al


def i_twice(al, ah):
    return round_down(2.0 * al), round_up(2.0 * ah)


def i_fabs(al, ah):
    straddle = (al < 0) & (ah > 0)
    aa, ab = np.abs(al), np.abs(ah)
    return np.where(straddle, 0.0, np.minimum(aa, ab)), np.maximum(aa, ab)


def i_sign(al, ah):
    return np.sign(al), np.sign(ah)


def i_floor(al, ah):
    return np.floor(al), np.floor(ah)


def i_ceil(al, ah):
    return np.ceil(al), np.ceil(ah)


def i_not(al, ah):
    return _truth(surely_zero(al, ah), surely_nonzero(al, ah))


def i_sqrt(al, ah):
    """``sqrt([a])``, defined for ``a >= 0`` (the hull there; ``[-inf, inf]`` if ``[a] < 0``)."""
    bad = al < 0
    lo, hi = np.maximum(round_down(np.sqrt(np.maximum(al, 0.0))), 0.0), round_up(np.sqrt(np.maximum(ah, 0.0)))
    if np.any(ah < 0):
        lo, hi = np.where(ah < 0, -np.inf, lo), np.where(ah < 0, np.inf, hi)
    return lo, hi, false_where(bad)


def _monotone(f, lo_clip=None, hi_clip=None):
    """An increasing libm function defined everywhere, clipped to its range ``[lo_clip, hi_clip]``."""

    def op(al, ah):
        lo, hi = round_down_libm(f(al)), round_up_libm(f(ah))
        if lo_clip is not None:
            lo = np.maximum(lo, lo_clip)
        if hi_clip is not None:
            hi = np.minimum(hi, hi_clip)
        return lo, hi

    return op


i_exp = _monotone(np.exp, 0.0)
i_expm1 = _monotone(np.expm1, -1.0)
i_tanh = _monotone(np.tanh, -1.0, 1.0)
i_sinh = _monotone(np.sinh)
i_atan = _monotone(np.arctan, -math.pi / 2 - 1e-15, math.pi / 2 + 1e-15)
i_asinh = _monotone(np.arcsinh)


def _domain_monotone(f, a_min, a_max, open_min, open_max, increasing=True, f_at_min=None, f_at_max=None):
    """A monotone function defined on ``[a_min, a_max]`` (open ends where flagged)."""

    def op(al, ah):
        below = (al <= a_min) if open_min else (al < a_min)
        above = (ah >= a_max) if open_max else (ah > a_max)
        bad = below | above
        empty = (
            (ah < a_min)
            | (al > a_max)
            | ((ah <= a_min) if open_min else False)
            | ((al >= a_max) if open_max else False)
        )
        xl = np.clip(al, a_min, a_max)
        xh = np.clip(ah, a_min, a_max)
        fl, fh = f(xl), f(xh)
        if f_at_min is not None:  # limits at an open end (log(0) = -inf, ...)
            fl = np.where(xl <= a_min, f_at_min, fl) if increasing else fl
            fh = np.where(xh <= a_min, f_at_min, fh) if not increasing else fh
        if f_at_max is not None:
            fh = np.where(xh >= a_max, f_at_max, fh) if increasing else fh
            fl = np.where(xl >= a_max, f_at_max, fl) if not increasing else fl
        if increasing:
            lo, hi = round_down_libm(fl), round_up_libm(fh)
        else:
            lo, hi = round_down_libm(fh), round_up_libm(fl)
        if np.any(empty):
            lo, hi = np.where(empty, -np.inf, lo), np.where(empty, np.inf, hi)
        return lo, hi, false_where(bad)

    return op


i_log = _domain_monotone(np.log, 0.0, np.inf, True, False, True, f_at_min=-np.inf)
i_log1p = _domain_monotone(np.log1p, -1.0, np.inf, True, False, True, f_at_min=-np.inf)
i_asin = _domain_monotone(np.arcsin, -1.0, 1.0, False, False, True)
i_acos = _domain_monotone(np.arccos, -1.0, 1.0, False, False, False)
i_atanh = _domain_monotone(np.arctanh, -1.0, 1.0, True, True, True, f_at_min=-np.inf, f_at_max=np.inf)
i_acosh = _domain_monotone(np.arccosh, 1.0, np.inf, False, False, True)


def i_cosh(al, ah):
    """``cosh([a])``: even, increasing in ``|a|``, at least 1."""
    straddle = (al < 0) & (ah > 0)
    aa, ab = np.abs(al), np.abs(ah)
    lo = np.where(straddle, 1.0, round_down_libm(np.cosh(np.minimum(aa, ab))))
    hi = round_up_libm(np.cosh(np.maximum(aa, ab)))
    return np.maximum(lo, 1.0), hi


def _contains_point(al, ah, phase):
    """Whether ``[al, ah]`` may contain ``phase + 2 pi k`` for an integer ``k`` (conservative)."""
    tl = (al - phase) / _TWO_PI - _TRIG_TOL
    th = (ah - phase) / _TWO_PI + _TRIG_TOL
    return np.floor(th) >= np.ceil(tl)


def _trig(f, max_phase, min_phase):
    """``sin`` or ``cos`` (maxima at ``max_phase + 2 pi k``, minima at ``min_phase + 2 pi k``)."""

    def op(al, ah):
        fl, fh = f(al), f(ah)
        lo, hi = round_down_libm(np.minimum(fl, fh)), round_up_libm(np.maximum(fl, fh))
        wide = ((ah - al) >= _TWO_PI) | (np.maximum(np.abs(al), np.abs(ah)) > _TRIG_MAX)
        has_max = wide | _contains_point(al, ah, max_phase)
        has_min = wide | _contains_point(al, ah, min_phase)
        hi = np.where(has_max, 1.0, np.minimum(hi, 1.0))
        lo = np.where(has_min, -1.0, np.maximum(lo, -1.0))
        return lo, hi

    return op


i_sin = _trig(np.sin, math.pi / 2, -math.pi / 2)
i_cos = _trig(np.cos, 0.0, math.pi)


def i_if_else_zero(cl, ch, yl, yh):
    """``c ? y : 0``: ``y`` where ``c`` is surely nonzero, 0 where surely 0, else the hull."""
    nz, z = surely_nonzero(cl, ch), surely_zero(cl, ch)
    lo = np.where(nz, yl, np.where(z, 0.0, np.minimum(yl, 0.0)))
    hi = np.where(nz, yh, np.where(z, 0.0, np.maximum(yh, 0.0)))
    return lo, hi, nz, z


# ---------------------------------------------------------------------------- sums of products
def i_dot(al: Sequence, ah: Sequence, bl: Sequence, bh: Sequence) -> tuple[np.ndarray, np.ndarray]:
    """``sum_i [a_i] [b_i]`` over the first axis, rounded outward (for callers' forms)."""
    lo, hi = i_mul(al[0], ah[0], bl[0], bh[0])
    for i in range(1, len(al)):
        pl, ph = i_mul(al[i], ah[i], bl[i], bh[i])
        lo, hi = i_add(lo, hi, pl, ph)
    return lo, hi
