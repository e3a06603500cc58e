"""Sound interval bounds of a CasADi SX function over many boxes at once.

:class:`IntervalFunction` walks the instructions of a ``casadi.Function`` (``n_instructions``,
``instruction_id``, ``instruction_input``, ``instruction_output``, ``instruction_constant``)
and propagates a lower and an upper bound through every operation, for ``B`` boxes at once:
each work register holds two NumPy arrays of shape ``(B,)`` (or two floats for a constant).
MX functions are expanded to SX first (``Function.expand()``)::

    import casadi as ca, numpy as np
    from lyapcert.verify import IntervalFunction
    x = ca.SX.sym("x", 2)
    F = IntervalFunction(ca.Function("V", [x], [ca.dot(x, x) * ca.exp(-x[0])]))
    res = F(np.array([[0.0, 1.0], [0.5, 2.0]]).T, np.array([[0.5, 1.5], [1.0, 3.0]]).T)  # 2 boxes
    res.lo[0], res.hi[0]            # (1, 2) arrays: enclosures of V on each box

**What is enclosed.** For every box and every point ``x`` of it at which the function is
defined, the value of the function *in real arithmetic* (the SX graph with its constants as
the float64 numbers they are) lies in ``[lo, hi]``. Where an operation is undefined on part
of its input range (``sqrt`` or ``log`` of a negative number, a division by an interval
holding 0), the result encloses it where it is defined -- and division by an interval holding
0 gives ``[-inf, inf]`` -- and the box is flagged: :attr:`IntervalResult.defined` is False
for every output that depends on such an operation (a branch that an ``if_else`` provably does
not take does not count). :attr:`IntervalResult.continuous` is False where a discontinuous
operation (a comparison, ``sign``, ``floor``, an ``if_else`` whose condition is undecided on
the box) feeds the output; a mean-value form is only sound where it is True (this is the
"defined and continuous" decoration of IEEE 1788, for two of its flags). No bound is ever NaN:
``0 * inf`` at an interval corner is taken as 0 (the values themselves are finite), ``inf -
inf`` cannot occur (a lower bound is never ``+inf`` nor an upper bound ``-inf``).

**Outward rounding.** Every bound of an inexact operation is moved outward by at least what
``np.nextafter(x, -+inf)`` does -- computed as ``x (1 -+ 2^-52)`` (for a normal ``x`` this
rounds at least one float outward, since the exact product is at least one ulp away) minus or
plus ``2^-900`` (for 0 and subnormals), because NumPy's ``nextafter`` is ~10x slower than a
multiply and ``2^-900`` keeps widened bounds near 0 out of the slow subnormal range:

* at least 1 ulp for ``+ - * /``, ``sqrt``, ``sq``, ``twice`` and ``inv``, which IEEE 754
  requires to be correctly rounded (round to nearest: the exact result is within half an ulp
  of the computed one); a sum or difference that rounds into the subnormal range is exact and
  is not widened, so sums of nonnegative terms stay >= 0. Assumed: the FPU rounds to nearest
  and keeps subnormals (NumPy never changes either; :func:`fpu_check` verifies both on every
  evaluation and raises otherwise, e.g. after ``torch.set_flush_denormal(True)``).
* at least 7 ulps (a relative ``8 * 2^-52``) for ``exp, expm1, log, log1p, tanh, sinh, cosh,
  sin, cos, atan, asinh, asin, acos, atanh, acosh, hypot`` and ``power``. Assumed: NumPy's
  float64 implementations of these (its SIMD loops or the platform libm) return, for a finite
  float64 input, a result within 4 ulps of the exact value. NumPy's own accuracy tests hold
  its SIMD float64 loops to that bound, and glibc documents at most 1-3 ulps for them on
  x86_64; the factor ~2 is margin, not measurement (``tests/test_interval.py`` checks
  samples against 60-digit mpmath). Results are then clipped to the function's exact range
  (``tanh`` in ``[-1, 1]``, ``exp >= 0``, ...), which is always sound.
* exact operations are not widened: ``neg, fabs, fmax, fmin, sign, floor, ceil``,
  comparisons, ``if_else_zero`` and copies.
* ``sin`` and ``cos`` return ``[-1, 1]`` on inputs wider than ``2 pi`` or beyond ``|x| >
  1e6``; otherwise an extremum of the function is included whenever one lies within ``1e-9``
  periods of the input interval (over-inclusion is sound).

Ops not listed in :data:`COVERED_OPS` raise :class:`UnsupportedOpError` naming the op
(``OP_...``) when the function is compiled, never silently.

**Refinements beyond plain interval arithmetic** (all sound, all found in lyapcert's graphs):

* a product, sum or difference of a register with itself uses ``x * x >= 0``, ``2 x``, ``0``;
* the sum ``(a <= b) + (b <= a)`` that CasADi writes in the derivative of ``fmax`` / ``fmin``
  lies in ``[1, 2]`` (one of the two always holds); without that the derivative of every
  ``fmax`` (ReLU, softplus) would divide by an interval holding 0 wherever it switches;
* ``(c ? p : 0) + (!c ? q : 0)``, which is how CasADi writes ``if_else(c, p, q)``, is
  bounded as a selection: ``p`` or ``q`` where ``c`` is decided, their hull where not (plain
  interval arithmetic would give the hull of ``p``, ``q`` and ``0``, which loses positivity);
* with ``affine=True``, first-order affine forms (see :class:`IntervalFunction`);
* :func:`smooth_softplus` rewrites lyapcert's stable softplus so that CasADi's derivative
  of it is smooth (see there), to be applied before ``casadi.gradient``.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable, Sequence

import numpy as np

from ...errors import DimensionError, InvalidInputError

# ---------------------------------------------------------------------------- rounding
_INF = np.inf
#: Relative widening of the libm functions: 8 ulps of 1 (see the module docstring).
LIBM_ULPS = 8
_REL = LIBM_ULPS * 2.0**-52
_ABS = 2.0**-900
_TWO_PI = 2.0 * math.pi
_TRIG_MAX = 1e6
_TRIG_TOL = 1e-9


class UnsupportedOpError(InvalidInputError):
    """The function uses a CasADi operation that the interval evaluator does not cover."""


_EPS = 2.0**-52
#: Absolute part of a widening. Far above the subnormals (2^-1074 .. 2^-1022) on purpose: a
#: bound pushed off 0 by 2^-1074 would be subnormal, and x86 multiplies subnormals ~100x
#: slower; with 2^-900 a widened bound near 0 stays a normal number (and is still sound).
_TINY = 2.0**-900
_MAX = float(np.finfo(np.float64).max)


def _dn(x):
    """A float below ``x`` by at least 1 ulp (``x (1 -+ 2^-52)`` rounds at least one float
    down for a normal ``x``; ``- 2^-900`` covers subnormals and 0), never ``+inf``.

    Equivalent to ``np.nextafter(x, -inf)`` or lower, but made of SIMD multiplies and
    minima, which NumPy runs ~10x faster than ``nextafter``.
    """
    return np.minimum(np.minimum(x * (1.0 - _EPS), x * (1.0 + _EPS)) - _TINY, _MAX)


def _up(x):
    return np.maximum(np.maximum(x * (1.0 - _EPS), x * (1.0 + _EPS)) + _TINY, -_MAX)


def round_down_sum(s):
    """Lower bound of a computed sum or difference: as :func:`_dn`, but a result in the
    subnormal range (and 0) is left alone, because IEEE 754 sums there are exact; so sums of
    nonnegative terms stay >= 0."""
    return np.minimum(np.minimum(s * (1.0 - _EPS), s * (1.0 + _EPS)), _MAX)


def round_up_sum(s):
    return np.maximum(np.maximum(s * (1.0 - _EPS), s * (1.0 + _EPS)), -_MAX)


def _dnk(x):
    """Lower bound of a libm result: at least 7 ulps below (never NaN, also for +-inf)."""
    return np.minimum(np.minimum(x * (1.0 - _REL), x * (1.0 + _REL)) - _ABS, _MAX)


def _upk(x):
    return np.maximum(np.maximum(x * (1.0 - _REL), x * (1.0 + _REL)) + _ABS, -_MAX)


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


def _false_where(mask):
    """A defined/continuous flag: None (all True) unless ``mask`` (True = bad) holds somewhere."""
    if np.ndim(mask) == 0:
        return None if not mask else np.zeros(1, dtype=bool)  # broadcast later
    return None if not mask.any() else ~mask


def _land(a, b):
    if a is None:
        return b
    if b is None:
        return a
    return a & b


# ---------------------------------------------------------------------------- binary ops
def i_add(al, ah, bl, bh):
    """``[a] + [b]``, rounded outward."""
    return round_down_sum(al + bl), round_up_sum(ah + bh)


def i_sub(al, ah, bl, bh):
    return round_down_sum(al - bh), round_up_sum(ah - bl)


def i_mul(al, ah, bl, bh):
    """``[a] * [b]``: hull of the corner products; ``0 * inf`` corners count as 0."""
    p1, p2, p3, p4 = al * bl, al * bh, ah * bl, ah * bh
    lo = np.fmin(np.fmin(p1, p2), np.fmin(p3, p4))
    hi = np.fmax(np.fmax(p1, p2), np.fmax(p3, p4))
    if np.isnan(lo).any():  # all four corners 0 * inf (then hi is NaN too): the product is 0
        lo, hi = np.where(np.isnan(lo), 0.0, lo), np.where(np.isnan(hi), 0.0, hi)
    return _dn(lo), _up(hi)


def i_mulc(al, ah, c):
    """``c * [a]`` for a constant ``c``."""
    if c == 0.0:
        return np.zeros(np.shape(al)), np.zeros(np.shape(al))
    if c > 0:
        return _dn(al * c), _up(ah * c)
    return _dn(ah * c), _up(al * c)


def i_sq(al, ah):
    straddle = (al < 0) & (ah > 0)
    aa, ab = np.abs(al), np.abs(ah)
    m = np.where(straddle, 0.0, np.minimum(aa, ab))
    M = np.maximum(aa, ab)
    return np.maximum(_dn(m * m), 0.0), _up(M * M)


def i_div(al, ah, bl, bh):
    """``[a] / [b]``; ``[-inf, inf]`` (and not defined) where ``[b]`` holds 0."""
    zero = (bl <= 0) & (bh >= 0)
    q1, q2, q3, q4 = al / bl, al / bh, ah / bl, ah / bh
    lo = np.fmin(np.fmin(q1, q2), np.fmin(q3, q4))
    hi = np.fmax(np.fmax(q1, q2), np.fmax(q3, q4))
    lo, hi = _dn(lo), _up(hi)
    if np.any(zero):
        lo, hi = np.where(zero, -_INF, lo), np.where(zero, _INF, hi)
        return lo, hi, _false_where(zero)
    return lo, hi, None


def i_divc(al, ah, c):
    """``[a] / c`` for a nonzero constant."""
    if c > 0:
        return _dn(al / c), _up(ah / c)
    return _dn(ah / c), _up(al / c)


def i_inv(al, ah):
    zero = (al <= 0) & (ah >= 0)
    lo, hi = _dn(1.0 / ah), _up(1.0 / al)
    if np.any(zero):
        return np.where(zero, -_INF, lo), np.where(zero, _INF, hi), _false_where(zero)
    return lo, hi, None


def i_fmax(al, ah, bl, bh):
    return np.maximum(al, bl), np.maximum(ah, bh)


def i_fmin(al, ah, bl, bh):
    return np.minimum(al, bl), np.minimum(ah, bh)


def _bool(certain, impossible):
    lo = np.where(certain, 1.0, 0.0)
    hi = np.where(impossible, 0.0, 1.0)
    return lo, hi, _false_where(lo != hi)


def i_lt(al, ah, bl, bh):
    return _bool(ah < bl, al >= bh)


def i_le(al, ah, bl, bh):
    return _bool(ah <= bl, al > bh)


def i_eq(al, ah, bl, bh):
    return _bool((al == ah) & (bl == bh) & (al == bl), (ah < bl) | (bh < al))


def i_ne(al, ah, bl, bh):
    return _bool((ah < bl) | (bh < al), (al == ah) & (bl == bh) & (al == bl))


def _nonzero(l, h):
    return np.asarray((l > 0) | (h < 0))


def _zero(l, h):
    return np.asarray((l == 0) & (h == 0))


def i_and(al, ah, bl, bh):
    return _bool(_nonzero(al, ah) & _nonzero(bl, bh), _zero(al, ah) | _zero(bl, bh))


def i_or(al, ah, bl, bh):
    return _bool(_nonzero(al, ah) | _nonzero(bl, bh), _zero(al, ah) & _zero(bl, bh))


def i_pow(al, ah, bl, bh):
    """``[a] ** [b]`` for a varying exponent: defined for ``a >= 0`` only (hull there; ``0 **
    b`` with ``b < 0`` is a pole)."""
    neg = al < 0
    xl = np.maximum(al, 0.0)
    with np.errstate(all="ignore"):
        c = [np.power(u, v) for u in (xl, ah) for v in (bl, bh)]
    lo = np.fmin(np.fmin(c[0], c[1]), np.fmin(c[2], c[3]))
    hi = np.fmax(np.fmax(c[0], c[1]), np.fmax(c[2], c[3]))
    lo, hi = np.maximum(_dnk(lo), 0.0), _upk(hi)
    bad = neg | (ah < 0) | ((al <= 0) & (bl < 0))  # 0 ** negative is a pole
    if np.any(ah < 0):
        lo, hi = np.where(ah < 0, -_INF, lo), np.where(ah < 0, _INF, hi)
    return lo, hi, _false_where(bad)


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
                return np.maximum(_dnk(np.power(m, n)), 0.0), _upk(np.power(M, n)), None
            if n > 0:  # odd: increasing
                return _dnk(np.power(al, n)), _upk(np.power(ah, n)), None
            # negative integer: undefined at 0
            if n % 2 == 0:
                aa, ab = np.abs(al), np.abs(ah)
                lo = _dnk(np.power(np.maximum(aa, ab), n))
                hi = _upk(np.power(np.minimum(aa, ab), n))
                lo = np.maximum(lo, 0.0)
            else:
                lo, hi = _dnk(np.power(ah, n)), _upk(np.power(al, n))
            if np.any(straddle):
                lo, hi = np.where(straddle, -_INF, lo), np.where(straddle, _INF, hi)
            return lo, hi, _false_where(straddle)
        # non-integer exponent: defined for a >= 0 (a > 0 if c < 0)
        bad = (al < 0) if c > 0 else (al <= 0)
        xl = np.maximum(al, 0.0)
        if c > 0:
            lo, hi = np.maximum(_dnk(np.power(xl, c)), 0.0), _upk(np.power(np.maximum(ah, 0.0), c))
        else:
            lo, hi = np.maximum(_dnk(np.power(np.maximum(ah, 0.0), c)), 0.0), _upk(np.power(xl, c))
        empty = ah < 0 if c > 0 else ah <= 0
        if np.any(empty):
            lo, hi = np.where(empty, -_INF, lo), np.where(empty, _INF, hi)
        return lo, hi, _false_where(bad)


def i_hypot(al, ah, bl, bh):
    def mig(l, h):
        return np.where((l <= 0) & (h >= 0), 0.0, np.minimum(np.abs(l), np.abs(h)))

    def mag(l, h):
        return np.maximum(np.abs(l), np.abs(h))

    return np.maximum(_dnk(np.hypot(mig(al, ah), mig(bl, bh))), 0.0), _upk(np.hypot(mag(al, ah), mag(bl, bh)))


# ---------------------------------------------------------------------------- unary ops
def i_neg(al, ah):
    return -ah, -al


def i_twice(al, ah):
    return _dn(2.0 * al), _up(2.0 * ah)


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
    return _bool(_zero(al, ah), _nonzero(al, ah))


def i_sqrt(al, ah):
    bad = al < 0
    lo, hi = np.maximum(_dn(np.sqrt(np.maximum(al, 0.0))), 0.0), _up(np.sqrt(np.maximum(ah, 0.0)))
    if np.any(ah < 0):
        lo, hi = np.where(ah < 0, -_INF, lo), np.where(ah < 0, _INF, hi)
    return lo, hi, _false_where(bad)


def _monotone(f, lo_clip=None, hi_clip=None):
    def op(al, ah):
        with np.errstate(all="ignore"):
            lo, hi = _dnk(f(al)), _upk(f(ah))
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
        empty = (ah < a_min) | (al > a_max) | ((ah <= a_min) if open_min else False) | ((al >= a_max) if open_max else False)
        xl = np.clip(al, a_min, a_max)
        xh = np.clip(ah, a_min, a_max)
        with np.errstate(all="ignore"):
            fl, fh = f(xl), f(xh)
        if f_at_min is not None:  # limits at an open end (log(0) = -inf, ...)
            fl = np.where(xl <= a_min, f_at_min, fl) if increasing else fl
            fh = np.where(xh <= a_min, f_at_min, fh) if not increasing else fh
        if f_at_max is not None:
            fh = np.where(xh >= a_max, f_at_max, fh) if increasing else fh
            fl = np.where(xl >= a_max, f_at_max, fl) if not increasing else fl
        if increasing:
            lo, hi = _dnk(fl), _upk(fh)
        else:
            lo, hi = _dnk(fh), _upk(fl)
        if np.any(empty):
            lo, hi = np.where(empty, -_INF, lo), np.where(empty, _INF, hi)
        return lo, hi, _false_where(bad)

    return op


i_log = _domain_monotone(np.log, 0.0, _INF, True, False, True, f_at_min=-_INF)
i_log1p = _domain_monotone(np.log1p, -1.0, _INF, True, False, True, f_at_min=-_INF)
i_asin = _domain_monotone(np.arcsin, -1.0, 1.0, False, False, True)
i_acos = _domain_monotone(np.arccos, -1.0, 1.0, False, False, False)
i_atanh = _domain_monotone(np.arctanh, -1.0, 1.0, True, True, True, f_at_min=-_INF, f_at_max=_INF)
i_acosh = _domain_monotone(np.arccosh, 1.0, _INF, False, False, True)


def i_cosh(al, ah):
    straddle = (al < 0) & (ah > 0)
    aa, ab = np.abs(al), np.abs(ah)
    with np.errstate(all="ignore"):
        lo = np.where(straddle, 1.0, _dnk(np.cosh(np.minimum(aa, ab))))
        hi = _upk(np.cosh(np.maximum(aa, ab)))
    return np.maximum(lo, 1.0), hi


def _contains_point(al, ah, phase):
    """Whether ``[al, ah]`` may contain ``phase + 2 pi k`` for an integer ``k`` (conservative)."""
    tl = (al - phase) / _TWO_PI - _TRIG_TOL
    th = (ah - phase) / _TWO_PI + _TRIG_TOL
    return np.floor(th) >= np.ceil(tl)


def _trig(f, max_phase, min_phase):
    def op(al, ah):
        with np.errstate(all="ignore"):
            fl, fh = f(al), f(ah)
        lo, hi = _dnk(np.minimum(fl, fh)), _upk(np.maximum(fl, fh))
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
    nz, z = _nonzero(cl, ch), _zero(cl, ch)
    lo = np.where(nz, yl, np.where(z, 0.0, np.minimum(yl, 0.0)))
    hi = np.where(nz, yh, np.where(z, 0.0, np.maximum(yh, 0.0)))
    return lo, hi, nz, z


# ---------------------------------------------------------------------------- affine forms
# A register's affine form is ``Z`` of shape (1 + n_sym, B) -- Z[0] the centre, Z[1:] the
# coefficients of the noise symbols -- and a remainder radius ``r`` (B,). Rounding: every
# coefficient computed with a single rounding is off by at most 2^-53 of its magnitude, so
# ``_G1 * |Z|`` is added to ``r``; a coefficient made of two products and a sum uses ``_G2``
# times the magnitudes of its terms; every radius is a sum of nonnegative terms, each with at
# most a couple of roundings, inflated by ``_INFL`` (covering ~30 roundings of 2^-53) plus
# ``_TINY`` (underflow).
_G1 = 2.0**-52
_G2 = 2.0**-50
_INFL = 1.0 + 2.0**-48


def _rad(s):
    return s * _INFL + _TINY


def _asum(Z):
    return np.abs(Z).sum(axis=0)


def _aff_range(Z, r):
    S = _rad(_asum(Z[1:]) + r)
    return round_down_sum(Z[0] - S), round_up_sum(Z[0] + S)


def _aff_from_interval(lo, hi, ns, B):
    """The affine form of an interval: no noise terms, centre and radius (inf if unbounded)."""
    lo = np.broadcast_to(lo, (B,))
    hi = np.broadcast_to(hi, (B,))
    fin = np.isfinite(lo) & np.isfinite(hi)
    mid = np.where(fin, 0.5 * lo + 0.5 * hi, 0.0)
    rad = np.where(fin, _rad(np.maximum(round_up_sum(hi - mid), round_up_sum(mid - lo))), _INF)
    Z = np.zeros((ns + 1, B))
    Z[0] = mid
    return Z, rad


def _aff_of(A, R, value, reg, ns, B):
    """``(Z, r)`` of a register; a constant (``value``) becomes a form with no noise terms."""
    if A[reg] is not None:
        return A[reg], R[reg]
    Z = np.zeros((ns + 1, B))
    Z[0] = value
    return Z, np.zeros(B)


def _aff_lin(Zx, rx, lam, mu, nu):
    """``lam x + mu +- nu`` for arrays ``lam, mu, nu >= 0`` (a linear relaxation)."""
    Z = lam * Zx
    Z[0] = Z[0] + mu
    r = _rad(np.abs(lam) * rx + nu + _G2 * (_asum(Z) + np.abs(mu)))
    return Z, r


def _aff_taylor(Zx, rx, a, b, fI, dI):
    """``f(x)`` by the mean-value linearisation around ``t* = clip(x0, a, b)``."""
    t = np.clip(Zx[0], a, b)
    ml, mh = dI(a, b)[:2]
    alpha = 0.5 * ml + 0.5 * mh
    fl, fh = fI(t, t)[:2]
    f0 = 0.5 * fl + 0.5 * fh
    frad = np.maximum(round_up_sum(fh - f0), round_up_sum(f0 - fl))
    dm = np.maximum(round_up_sum(mh - alpha), round_up_sum(alpha - ml))
    dt = np.maximum(round_up_sum(b - t), round_up_sum(t - a))
    shift = Zx[0] - t
    Z = alpha * Zx
    Z[0] = f0 + alpha * shift
    r = _rad(np.abs(alpha) * rx + dm * dt + frad + _G2 * (_asum(Z) + np.abs(f0) + np.abs(alpha * shift)))
    return Z, r


def _d_exp(l, h):
    return i_exp(l, h)


def _d_tanh(l, h):
    sl, sh = i_sq(*i_tanh(l, h))
    return i_sub(1.0, 1.0, sl, sh)


def _d_inv_of(g):
    def d(l, h):
        gl, gh = g(l, h)[:2]
        return i_inv(gl, gh)[:2]

    return d


def _one_plus_sq(l, h):
    return i_add(*i_sq(l, h), 1.0, 1.0)


def _one_minus_sq(l, h):
    sl, sh = i_sq(l, h)
    return i_sub(1.0, 1.0, sl, sh)


def _sq_minus_one(l, h):
    sl, sh = i_sq(l, h)
    return i_sub(sl, sh, 1.0, 1.0)


def _sqrt_of(g):
    def d(l, h):
        return i_sqrt(*g(l, h)[:2])[:2]

    return d


_d_log = _d_inv_of(lambda l, h: (l, h))
_d_log1p = _d_inv_of(lambda l, h: i_add(l, h, 1.0, 1.0))
_d_atan = _d_inv_of(_one_plus_sq)
_d_asinh = _d_inv_of(_sqrt_of(_one_plus_sq))
_d_asin = _d_inv_of(_sqrt_of(_one_minus_sq))
_d_atanh = _d_inv_of(_one_minus_sq)
_d_acosh = _d_inv_of(_sqrt_of(_sq_minus_one))


def _d_acos(l, h):
    return i_neg(*_d_asin(l, h))


def _d_sqrt(l, h):
    il, ih = _d_inv_of(lambda u, v: i_sqrt(u, v))(l, h)
    return i_mulc(il, ih, 0.5)


def _d_inv(l, h):
    il, ih = i_inv(*i_sq(l, h))[:2]
    return i_neg(il, ih)


def _d_sin(l, h):
    return i_cos(l, h)


def _d_cos(l, h):
    return i_neg(*i_sin(l, h))


#: interval function -> interval of its derivative (for the affine linearisation)
_DERIVATIVES: dict[Callable, Callable] = {
    i_exp: _d_exp, i_expm1: _d_exp, i_tanh: _d_tanh, i_log: _d_log, i_log1p: _d_log1p, i_sqrt: _d_sqrt,
    i_inv: _d_inv, i_sin: _d_sin, i_cos: _d_cos, i_atan: _d_atan, i_asinh: _d_asinh, i_asin: _d_asin,
    i_acos: _d_acos, i_atanh: _d_atanh, i_acosh: _d_acosh, i_sinh: lambda l, h: i_cosh(l, h),
    i_cosh: lambda l, h: i_sinh(l, h),
}


def _aff_relu(Zd, rd, a, b):
    """``max(t, 0)`` of the form ``d`` with range ``[a, b]``."""
    lam = np.where(a >= 0, 1.0, np.where(b <= 0, 0.0, np.clip(b / (b - a), 0.0, 1.0)))
    straddle = (a < 0) & (b > 0)
    k1 = _up(-lam * a)
    k2 = _up(round_up_sum(1.0 - lam) * b)
    kappa = np.where(straddle, np.maximum(np.maximum(k1, k2), 0.0), 0.0)
    return _aff_lin(Zd, rd, lam, 0.5 * kappa, 0.5 * kappa)


def _aff_abs(Zx, rx, a, b):
    straddle = (a < 0) & (b > 0)
    lam = np.where(a >= 0, 1.0, np.where(b <= 0, -1.0, np.clip((b + a) / (b - a), -1.0, 1.0)))
    k1 = round_up_sum(b - _dn(lam * b))
    k2 = round_up_sum(-a - _dn(lam * a))
    kappa = np.where(straddle, np.maximum(np.maximum(k1, k2), 0.0), 0.0)
    return _aff_lin(Zx, rx, lam, 0.5 * kappa, 0.5 * kappa)



_INPUT_REGS: dict[str, Callable] = {
    "mulc": lambda ins: (ins[2],), "divc": lambda ins: (ins[2],), "un": lambda ins: (ins[2],),
    "constpow": lambda ins: (ins[2],), "copy": lambda ins: (ins[2],), "bin": lambda ins: (ins[2], ins[3]),
    "ifz": lambda ins: (ins[2], ins[3]), "lepair": lambda ins: (ins[2], ins[3]), "out": lambda ins: (ins[1],),
    "sel": lambda ins: (),
    "const": lambda ins: (), "cbad": lambda ins: (), "in": lambda ins: (),
}


def _is_linear(ins) -> bool:
    kind = ins[0]
    if kind in ("mulc", "divc"):
        return True
    if kind == "bin":
        return ins[4] is i_add or ins[4] is i_sub
    if kind == "un":
        return ins[3] is i_neg or ins[3] is i_twice
    return False


def _affine_linear(ins, kind, A, R, L, ns, B):
    """The affine form of a linear operation (``+ - neg twice``, times or over a constant)."""
    o = ins[1]
    if kind == "mulc":
        _, _, a, c = ins
        Z = c * A[a]
        r = _rad(abs(c) * R[a] + _G1 * _asum(Z))
    elif kind == "divc":
        _, _, a, c = ins
        Z = A[a] / c
        r = _rad(R[a] / abs(c) + _G1 * _asum(Z))
    elif kind == "un":
        a = ins[2]
        if ins[3] is i_neg:
            Z, r = -A[a], R[a]
        else:
            Z, r = 2.0 * A[a], 2.0 * R[a]
    else:
        _, _, a, b, f, _, _ = ins
        if A[a] is None or A[b] is None:  # one operand a constant: only the centre moves
            if A[a] is None:
                Z = -A[b] if f is i_sub else A[b].copy()
                Z[0] = L[a] + Z[0]
                r = R[b]
            else:
                Z = A[a].copy()
                Z[0] = Z[0] + L[b] if f is i_add else Z[0] - L[b]
                r = R[a]
            r = _rad(r + _G1 * np.abs(Z[0]))
        else:
            Z = A[a] + A[b] if f is i_add else A[a] - A[b]
            r = _rad(R[a] + R[b] + _G1 * _asum(Z))
    return _store_affine(o, Z, r, A, R)


def _store_affine(o, Z, r, A, R, L=None, H=None) -> bool:
    """Store the affine form ``(Z, r)`` of register ``o``; with ``L, H``, also intersect its
    interval with the form's range. Where ``r`` is not finite (overflow or an unbounded
    interval) the form carries no information: it becomes ``0 +- inf`` there, and the
    result is False."""
    bad = ~np.isfinite(r)
    anybad = bool(bad.any())
    if anybad:
        Z = np.where(bad, 0.0, Z)
        r = np.where(bad, _INF, r)
    if L is not None:
        lo_a, hi_a = _aff_range(Z, r)
        L[o] = np.maximum(L[o], lo_a)
        H[o] = np.minimum(H[o], hi_a)
    A[o], R[o] = Z, r
    return not anybad


def _or_mask(flag, mask):
    """``flag | mask`` for a flag that may be None (all True)."""
    return None if flag is None else (flag | mask)


def _affine_select(o, data, L, H, A, R, ns, B):
    """Affine form of ``c ? p : q``: ``p`` or ``q`` where ``c`` is decided, else their midpoint
    plus half their difference as remainder."""
    nz, z, Aa, Ra, La, Ab, Rb, Lb = data
    Za, ra = (Aa, Ra) if Aa is not None else _aff_of([None], [0.0], La, 0, ns, B)
    Zb, rb = (Ab, Rb) if Ab is not None else _aff_of([None], [0.0], Lb, 0, ns, B)
    Zd = Za - Zb
    Zm = 0.5 * Za + 0.5 * Zb
    rm = _rad(0.5 * (ra + rb) + 0.5 * (_asum(Zd) + ra + rb) + _G1 * (_asum(Zm) + _asum(Zd)))
    nzb, zb = np.broadcast_to(nz, (B,)), np.broadcast_to(z, (B,))
    Z = np.where(nzb, Za, np.where(zb, Zb, Zm))
    r = np.where(nzb, ra, np.where(zb, rb, rm))
    return _store_affine(o, Z, r, A, R, L, H)


def _affine_step(ins, kind, pre, L, H, A, R, ns, B):
    """Affine form of the register ``ins`` writes, then intersect its interval with it.

    ``pre``: the inputs' intervals ``(lo_a, hi_a[, lo_b, hi_b])`` before the instruction ran
    (its output register may be one of its inputs); ``L, H`` hold its interval result.
    """
    o = ins[1]
    Z = r = None
    if kind == "copy":
        A[o], R[o] = A[ins[2]], R[ins[2]]
        return bool(np.all(np.isfinite(R[o])))
    if kind == "mulc":
        _, _, a, c = ins
        if A[a] is None:
            A[o], R[o] = None, 0.0
            return True
        Z = c * A[a]
        r = _rad(abs(c) * R[a] + _G1 * _asum(Z))
    elif kind == "divc":
        _, _, a, c = ins
        if A[a] is None:
            A[o], R[o] = None, 0.0
            return True
        Z = A[a] / c
        r = _rad(R[a] / abs(c) + _G1 * _asum(Z))
    elif kind == "bin":
        _, _, a, b, f, _, _ = ins
        if A[a] is None and A[b] is None:
            A[o], R[o] = None, 0.0
            return True
        if f is i_add or f is i_sub:
            Za, ra = _aff_of(A, R, pre[0], a, ns, B)
            Zb, rb = _aff_of(A, R, pre[2], b, ns, B)
            Z = Za + Zb if f is i_add else Za - Zb
            r = _rad(ra + rb + _G1 * _asum(Z))
        elif f is i_mul:
            Za, ra = _aff_of(A, R, pre[0], a, ns, B)
            Zb, rb = _aff_of(A, R, pre[2], b, ns, B)
            x0, y0 = Za[0], Zb[0]
            Z = x0 * Zb + y0 * Za
            Z[0] = x0 * y0
            Ra, Rb = _rad(_asum(Za[1:]) + ra), _rad(_asum(Zb[1:]) + rb)
            err = _G2 * (np.abs(x0) * _asum(Zb[1:]) + np.abs(y0) * _asum(Za[1:])) + _G1 * np.abs(Z[0])
            r = _rad(np.abs(x0) * rb + np.abs(y0) * ra + Ra * Rb + err)
        elif f is i_fmax or f is i_fmin:
            Za, ra = _aff_of(A, R, pre[0], a, ns, B)
            Zb, rb = _aff_of(A, R, pre[2], b, ns, B)
            Zd = Za - Zb
            rd = _rad(ra + rb + _G1 * _asum(Zd))
            dl, dh = i_sub(pre[0], pre[1], pre[2], pre[3])
            al, ah = _aff_range(Zd, rd)
            dl, dh = np.maximum(dl, al), np.minimum(dh, ah)
            Zr, rr = _aff_relu(Zd, rd, dl, dh)
            # fmax = b + relu(a - b), fmin = a - relu(a - b)
            Z = Zb + Zr if f is i_fmax else Za - Zr
            r = _rad((rb if f is i_fmax else ra) + rr + _G1 * _asum(Z))
        elif f is i_div:
            # a / b = a * (1 / b), 1 / b by the linearisation of inv
            Za, ra = _aff_of(A, R, pre[0], a, ns, B)
            Zb, rb = _aff_of(A, R, pre[2], b, ns, B)
            Zi, ri = _aff_taylor(Zb, rb, np.broadcast_to(pre[2], (B,)), np.broadcast_to(pre[3], (B,)), i_inv, _d_inv)
            x0, y0 = Za[0], Zi[0]
            Z = x0 * Zi + y0 * Za
            Z[0] = x0 * y0
            Ra, Ri = _rad(_asum(Za[1:]) + ra), _rad(_asum(Zi[1:]) + ri)
            err = _G2 * (np.abs(x0) * _asum(Zi[1:]) + np.abs(y0) * _asum(Za[1:])) + _G1 * np.abs(Z[0])
            r = _rad(np.abs(x0) * ri + np.abs(y0) * ra + Ra * Ri + err)
        else:  # comparisons, pow, hypot, and/or: the interval
            Z, r = _aff_from_interval(L[o], H[o], ns, B)
    elif kind == "un":
        _, _, a, f, _, _ = ins
        if A[a] is None:
            A[o], R[o] = None, 0.0
            return True
        Za, ra = A[a], R[a]
        la, ha = np.broadcast_to(pre[0], (B,)), np.broadcast_to(pre[1], (B,))
        if f is i_neg:
            Z, r = -Za, ra
        elif f is i_twice:
            Z, r = 2.0 * Za, 2.0 * ra
        elif f is i_sq:
            x0 = Za[0]
            Ra = _rad(_asum(Za[1:]) + ra)  # rounded up: it bounds |x - x0|
            Z = 2.0 * x0 * Za
            Z[0] = x0 * x0 + 0.5 * (Ra * Ra)
            r = _rad(2.0 * np.abs(x0) * ra + 0.5 * (Ra * Ra) + _G2 * (_asum(Z) + Ra * Ra))
        elif f is i_fabs:
            Z, r = _aff_abs(Za, ra, la, ha)
        elif f in _DERIVATIVES:
            Z, r = _aff_taylor(Za, ra, la, ha, f, _DERIVATIVES[f])
        else:  # sign, floor, ceil, not: the interval
            Z, r = _aff_from_interval(L[o], H[o], ns, B)
    elif kind == "constpow":
        _, _, a, c = ins
        if A[a] is None:
            A[o], R[o] = None, 0.0
            return True
        la, ha = np.broadcast_to(pre[0], (B,)), np.broadcast_to(pre[1], (B,))

        def fI(l, h):
            return i_constpow(l, h, c)

        def dI(l, h):
            pl, ph = i_constpow(l, h, c - 1.0)[:2]
            return i_mulc(pl, ph, c)

        Z, r = _aff_taylor(A[a], R[a], la, ha, fI, dI)
    elif kind == "ifz":
        c, y = ins[2], ins[3]
        nz = _nonzero(pre[0], pre[1])
        Zf, rf = _aff_from_interval(L[o], H[o], ns, B)
        if A[y] is None:
            Z, r = Zf, rf
        else:
            nzb = np.broadcast_to(nz, (B,))
            Z = np.where(nzb, A[y], Zf)
            r = np.where(nzb, R[y], rf)
    elif kind == "lepair":
        Z, r = _aff_from_interval(L[o], H[o], ns, B)
    else:  # pragma: no cover
        raise AssertionError(kind)
    return _store_affine(o, Z, r, A, R, L, H)


# ---------------------------------------------------------------------------- op tables
def _ca():
    import casadi as ca

    return ca


# name -> (arity, function, returns a defined-flag, is discontinuous)
def _op_table() -> dict[str, tuple[int, Callable, bool, bool]]:
    return {
        "OP_ADD": (2, i_add, False, False),
        "OP_SUB": (2, i_sub, False, False),
        "OP_MUL": (2, i_mul, False, False),
        "OP_DIV": (2, i_div, True, False),
        "OP_FMAX": (2, i_fmax, False, False),
        "OP_FMIN": (2, i_fmin, False, False),
        "OP_POW": (2, i_pow, True, False),
        "OP_HYPOT": (2, i_hypot, False, False),
        "OP_LT": (2, i_lt, True, True),
        "OP_LE": (2, i_le, True, True),
        "OP_EQ": (2, i_eq, True, True),
        "OP_NE": (2, i_ne, True, True),
        "OP_AND": (2, i_and, True, True),
        "OP_OR": (2, i_or, True, True),
        "OP_NEG": (1, i_neg, False, False),
        "OP_TWICE": (1, i_twice, False, False),
        "OP_SQ": (1, i_sq, False, False),
        "OP_SQRT": (1, i_sqrt, True, False),
        "OP_INV": (1, i_inv, True, False),
        "OP_FABS": (1, i_fabs, False, False),
        "OP_SIGN": (1, i_sign, False, True),
        "OP_FLOOR": (1, i_floor, False, True),
        "OP_CEIL": (1, i_ceil, False, True),
        "OP_NOT": (1, i_not, True, True),
        "OP_EXP": (1, i_exp, False, False),
        "OP_EXPM1": (1, i_expm1, False, False),
        "OP_LOG": (1, i_log, True, False),
        "OP_LOG1P": (1, i_log1p, True, False),
        "OP_TANH": (1, i_tanh, False, False),
        "OP_SINH": (1, i_sinh, False, False),
        "OP_COSH": (1, i_cosh, False, False),
        "OP_SIN": (1, i_sin, False, False),
        "OP_COS": (1, i_cos, False, False),
        "OP_ATAN": (1, i_atan, False, False),
        "OP_ASINH": (1, i_asinh, False, False),
        "OP_ASIN": (1, i_asin, True, False),
        "OP_ACOS": (1, i_acos, True, False),
        "OP_ATANH": (1, i_atanh, True, False),
        "OP_ACOSH": (1, i_acosh, True, False),
    }


#: The CasADi operations the evaluator covers (plus OP_CONSTPOW with any exponent).
COVERED_OPS: tuple[str, ...] = tuple(
    sorted(set(_op_table()) | {"OP_INPUT", "OP_OUTPUT", "OP_CONST", "OP_ASSIGN", "OP_CONSTPOW", "OP_IF_ELSE_ZERO"})
)


@dataclasses.dataclass
class IntervalResult:
    """Enclosures of every output over ``B`` boxes.

    Attributes:
        lo, hi: one array per output, shape ``(numel_out, B)`` (column-major entries, as
            ``casadi.DM.full().ravel(order="F")``).
        defined: one boolean array per output, same shape: no operation feeding that entry
            left its domain on the box (see the module docstring).
        continuous: one boolean array per output: no discontinuous operation feeding that
            entry is undecided on the box (the entry is a continuous function on the box).
        forms: with affine forms, one ``(Z, r)`` per output: ``Z`` of shape ``(numel_out,
            1 + n_sym, B)`` (centre, then one coefficient per input entry, whose noise symbol
            spans the box's half-width), ``r`` of shape ``(numel_out, B)`` the remainder: each
            entry lies in ``Z[:, 0] + sum_j Z[:, j] eps_j +- r`` for some ``eps`` in
            ``[-1, 1]^n_sym`` shared by all entries of all outputs; ``None`` otherwise.
    """

    lo: list[np.ndarray]
    hi: list[np.ndarray]
    defined: list[np.ndarray]
    continuous: list[np.ndarray]
    forms: list[tuple[np.ndarray, np.ndarray]] | None = None


class IntervalFunction:
    """Interval evaluator of a ``casadi.Function`` (SX, or MX expanded to SX).

    Args:
        fn: the function; any number of dense or sparse inputs and outputs.
        affine: besides the interval, propagate through every operation a first-order
            affine form ``z0 + sum_j z_j eps_j +- r`` in one noise symbol ``eps_j in [-1, 1]``
            per input entry (reduced affine arithmetic: each nonlinear operation's error goes
            into the remainder ``r``, rounding errors of the coefficients too), and keep the
            intersection of the two enclosures. This removes the dependency problem to first
            order (the bound of ``x - x`` is 0, of a network's output its linearisation's range
            plus a second-order remainder); it costs about 2-3x an interval pass. Nonlinear
            operations use a mean-value linearisation ``f(t*) + alpha (x - t*)`` with ``alpha``
            the midpoint of the interval of ``f'`` over the input's range and the remainder
            ``max |f' - alpha| max |x - t*|``; ``fabs``, ``fmax`` and ``fmin`` use the chord
            relaxations of ``|t|`` and ``max(t, 0)``; a selection ``c ? p : q`` takes ``p`` or
            ``q`` where ``c`` is decided and their midpoint +- half their difference where not;
            the other discontinuous operations fall back to the interval. Linear operations
            (``+ -``, negation, scaling by a constant) keep only the affine form; their interval
            is its range, taken when a nonlinear operation needs it. Remainders add up in
            absolute value through every layer of a network (the "wrapping effect"), so the
            forms loosen faster than linearly with the box width.

    Raises:
        UnsupportedOpError: the function uses an operation outside :data:`COVERED_OPS`; the
            message names it (``OP_...``) and lists the covered ones.
    """

    def __init__(self, fn: Any, affine: bool = False) -> None:
        ca = _ca()
        self.affine = bool(affine)
        if not isinstance(fn, ca.Function):
            raise InvalidInputError(f"IntervalFunction needs a casadi.Function, got {type(fn).__name__}")
        if not fn.is_a("SXFunction"):
            try:
                fn = fn.expand()
            except Exception as exc:  # pragma: no cover - casadi's message is specific
                raise InvalidInputError(f"cannot expand {fn.name()!r} to an SX function: {exc}") from exc
        self.fn = fn
        self.n_in, self.n_out = fn.n_in(), fn.n_out()
        self._in_pos = [np.asarray(fn.sparsity_in(k).find(), dtype=int) for k in range(self.n_in)]
        self._out_pos = [np.asarray(fn.sparsity_out(k).find(), dtype=int) for k in range(self.n_out)]
        self._in_numel = [int(fn.numel_in(k)) for k in range(self.n_in)]
        self._out_numel = [int(fn.numel_out(k)) for k in range(self.n_out)]
        self._n_sym = int(sum(self._in_numel))
        self.op_counts: dict[str, int] = {}
        self._compile()

    # ------------------------------------------------------------------ compilation
    def _compile(self) -> None:
        ca = _ca()
        fn = self.fn
        id_name = {getattr(ca, k): k for k in dir(ca) if k.startswith("OP_")}
        table = _op_table()
        prog: list[tuple] = []
        const_of: dict[int, float] = {}  # register -> constant it currently holds
        vid_of: dict[int, int] = {}  # register -> value id of its current content
        origin: dict[int, tuple] = {}  # value id -> (op name, input value ids)
        ifz_at: dict[int, int] = {}  # value id of an if_else_zero -> its index in prog
        n_slots = 0
        next_vid = 0
        unsupported: dict[str, int] = {}
        for k in range(fn.n_instructions()):
            op = fn.instruction_id(k)
            name = id_name.get(op, f"OP_<{op}>")
            self.op_counts[name] = self.op_counts.get(name, 0) + 1
            ins = list(fn.instruction_input(k))
            outs = list(fn.instruction_output(k))
            if name == "OP_OUTPUT":
                prog.append(("out", ins[0], outs[0], outs[1]))
                continue
            o = outs[0]
            in_vids = tuple(vid_of.get(i, -1) for i in ins) if name != "OP_INPUT" else ()
            vid = next_vid
            next_vid += 1
            new_const = None
            if name == "OP_INPUT":
                prog.append(("in", o, ins[0], ins[1]))
            elif name == "OP_CONST":
                c = float(fn.instruction_constant(k))
                if math.isfinite(c):
                    prog.append(("const", o, c))
                    new_const = c
                else:  # e.g. 1/0 folded by casadi: not a real number; the box is flagged undefined
                    lo_c, hi_c = {True: (_MAX, _INF), False: (-_INF, -_MAX)}[c > 0] if not math.isnan(c) else (-_INF, _INF)
                    prog.append(("cbad", o, lo_c, hi_c))
            elif name == "OP_ASSIGN":
                prog.append(("copy", o, ins[0]))
                new_const = const_of.get(ins[0])
            elif name == "OP_IF_ELSE_ZERO":
                prog.append(("ifz", o, ins[0], ins[1], None))
                ifz_at[vid] = len(prog) - 1
            elif name == "OP_CONSTPOW":
                if ins[1] in const_of:
                    prog.append(("constpow", o, ins[0], const_of[ins[1]]))
                else:
                    prog.append(("bin", o, ins[0], ins[1], i_pow, True, False))
            elif name in table:
                arity, f, has_d, disc = table[name]
                if arity == 1:
                    prog.append(("un", o, ins[0], f, has_d, disc))
                else:
                    a, b = ins[0], ins[1]
                    ca_, cb = const_of.get(a), const_of.get(b)
                    if name == "OP_MUL" and a == b:
                        prog.append(("un", o, a, i_sq, False, False))
                    elif name == "OP_ADD" and a == b:
                        prog.append(("un", o, a, i_twice, False, False))
                    elif name == "OP_SUB" and a == b:
                        prog.append(("const", o, 0.0))
                    elif name == "OP_MUL" and (ca_ is not None) != (cb is not None):
                        c, x = (ca_, b) if ca_ is not None else (cb, a)
                        prog.append(("mulc", o, x, c))
                    elif name == "OP_DIV" and cb is not None and ca_ is None and cb != 0.0:
                        prog.append(("divc", o, a, cb))
                    elif name == "OP_ADD" and self._is_le_pair(origin, in_vids):
                        prog.append(("lepair", o, a, b))
                    elif name == "OP_ADD" and self._is_select(origin, in_vids):
                        # c ? p : q written by casadi as (c ? p : 0) + (!c ? q : 0): a selection
                        t, f_ = self._is_select(origin, in_vids)
                        slots = []
                        for v_ in (t, f_):
                            j = ifz_at[v_]
                            if prog[j][4] is None:
                                prog[j] = prog[j][:4] + (n_slots,)
                                n_slots += 1
                            slots.append(prog[j][4])
                        prog.append(("sel", o, slots[0], slots[1]))
                    else:
                        prog.append(("bin", o, a, b, f, has_d, disc))
            else:
                unsupported[name] = unsupported.get(name, 0) + 1
            if name == "OP_ASSIGN" and in_vids and in_vids[0] in origin:
                vid = in_vids[0]  # a copy is the same value
            else:
                origin[vid] = (name, in_vids) if name != "OP_CONST" else (name, (float(fn.instruction_constant(k)),))
            vid_of[o] = vid
            if new_const is None:
                const_of.pop(o, None)
            else:
                const_of[o] = new_const
        if unsupported:
            listed = ", ".join(f"{n} (x{c})" for n, c in sorted(unsupported.items()))
            raise UnsupportedOpError(
                f"the interval evaluator does not cover {listed} used by {fn.name()!r}; "
                f"covered operations: {', '.join(COVERED_OPS)}"
            )
        self._prog = prog
        self._n_work = int(fn.sz_w())
        self._n_slots = n_slots

    @staticmethod
    def _is_le_pair(origin: dict[int, tuple], in_vids: tuple) -> bool:
        """Whether the sum is ``(a <= b) + (b <= a)`` (CasADi's derivative of fmax / fmin)."""
        if len(in_vids) != 2:
            return False
        u, v = origin.get(in_vids[0]), origin.get(in_vids[1])
        if u is None or v is None or u[0] != "OP_LE" or v[0] != "OP_LE":
            return False
        return u[1] == (v[1][1], v[1][0]) and -1 not in u[1]

    @staticmethod
    def _is_select(origin: dict[int, tuple], in_vids: tuple):
        """``(t, f)`` value ids when the sum is ``(c ? p : 0) + (!c ? q : 0)``, else None."""
        if len(in_vids) != 2:
            return None
        u, v = origin.get(in_vids[0]), origin.get(in_vids[1])
        if u is None or v is None or u[0] != "OP_IF_ELSE_ZERO" or v[0] != "OP_IF_ELSE_ZERO":
            return None
        for (t, ot), (f, of) in (((in_vids[0], u), (in_vids[1], v)), ((in_vids[1], v), (in_vids[0], u))):
            neg = origin.get(of[1][0])
            if neg is not None and neg[0] == "OP_NOT" and neg[1][0] == ot[1][0] and ot[1][0] != -1:
                return t, f
        return None

    # ------------------------------------------------------------------ evaluation
    def _inputs(self, lo: Any, hi: Any) -> tuple[list[np.ndarray], list[np.ndarray], int]:
        if self.n_in == 1 and not isinstance(lo, (list, tuple)):
            lo, hi = [lo], [hi]
        if len(lo) != self.n_in or len(hi) != self.n_in:
            raise DimensionError(f"{self.fn.name()!r} has {self.n_in} inputs; got {len(lo)} lower and {len(hi)} upper bounds")
        L, H, B = [], [], None
        for k, (l, h) in enumerate(zip(lo, hi)):
            l = np.asarray(l, dtype=np.float64)
            h = np.asarray(h, dtype=np.float64)
            if l.ndim == 1:
                l, h = l[:, None], h[:, None]
            if l.shape != h.shape or l.ndim != 2 or l.shape[0] != self._in_numel[k]:
                raise DimensionError(
                    f"input {k} of {self.fn.name()!r} needs bounds of shape ({self._in_numel[k]}, B); got {l.shape} and {h.shape}"
                )
            if B is None:
                B = l.shape[1]
            elif l.shape[1] != B:
                raise DimensionError(f"every input needs the same number of boxes; got {B} and {l.shape[1]}")
            if not (np.all(np.isfinite(l)) and np.all(np.isfinite(h))):
                raise InvalidInputError("box bounds must be finite")
            if np.any(l > h):
                raise InvalidInputError("every box needs lo <= hi")
            L.append(l)
            H.append(h)
        return L, H, int(B or 0)

    def __call__(self, lo: Any, hi: Any, affine: bool | None = None, _trace: list | None = None) -> IntervalResult:
        """Enclosures on ``B`` boxes.

        Args:
            lo, hi: for a one-input function, arrays of shape ``(numel_in, B)`` (or
                ``(numel_in,)`` for one box); otherwise a list of such arrays, one per input.
            affine: also propagate first-order affine forms (see the class docstring);
                default: the ``affine`` given to the constructor.
        """
        Lin, Hin, B = self._inputs(lo, hi)
        fpu_check()
        aff = self.affine if affine is None else bool(affine)
        nw = self._n_work
        L: list[Any] = [0.0] * nw  # interval bounds; None: not computed yet (affine mode)
        H: list[Any] = [0.0] * nw
        D: list[Any] = [None] * nw  # defined flags, None: everywhere
        C: list[Any] = [None] * nw  # continuous flags, None: everywhere
        A: list[Any] = [None] * nw  # affine coefficients (1 + n_sym, B), None for a constant
        R: list[Any] = [0.0] * nw  # affine remainder radius (B,)
        F: list[bool] = [True] * nw  # the affine form is bounded on every box
        S: list[Any] = [None] * self._n_slots  # stashed branches of selections
        ns = self._n_sym
        offsets = np.cumsum([0] + self._in_numel)[:-1]
        out_lo = [np.zeros((m, B)) for m in self._out_numel]
        out_hi = [np.zeros((m, B)) for m in self._out_numel]
        out_d = [np.ones((m, B), dtype=bool) for m in self._out_numel]
        out_c = [np.ones((m, B), dtype=bool) for m in self._out_numel]
        in_pos, out_pos = self._in_pos, self._out_pos
        forms = [(np.zeros((m, ns + 1, B)), np.zeros((m, B))) for m in self._out_numel] if aff else None
        with np.errstate(all="ignore"):
            for ins in self._prog:
                kind = ins[0]
                if aff:
                    regs = _INPUT_REGS[kind](ins)
                    if _is_linear(ins) and any(A[j] is not None for j in regs) and all(F[j] for j in regs):
                        # affine form only; its interval is taken from it when an operation needs it
                        o = ins[1]
                        F[o] = _affine_linear(ins, kind, A, R, L, ns, B)
                        L[o] = H[o] = None
                        if len(regs) == 1:
                            D[o], C[o] = D[regs[0]], C[regs[0]]
                        else:
                            D[o], C[o] = _land(D[regs[0]], D[regs[1]]), _land(C[regs[0]], C[regs[1]])
                        if _trace is not None:
                            lo_a, hi_a = _aff_range(A[o], R[o])
                            _trace.append((ins, lo_a.copy(), hi_a.copy()))
                        continue
                    for j in regs:
                        if L[j] is None:
                            L[j], H[j] = _aff_range(A[j], R[j])
                    if kind not in ("const", "cbad", "in", "out", "sel"):
                        # the output register may be one of the inputs: keep the inputs' intervals
                        pre = tuple(v for j in regs for v in (L[j], H[j]))
                if kind == "mulc":
                    _, o, a, c = ins
                    L[o], H[o] = i_mulc(L[a], H[a], c)
                    D[o], C[o] = D[a], C[a]
                elif kind == "bin":
                    _, o, a, b, f, has_d, disc = ins
                    if has_d:
                        lo_, hi_, d = f(L[a], H[a], L[b], H[b])
                        if disc:
                            D[o] = _land(D[a], D[b])
                            C[o] = _land(_land(C[a], C[b]), d)
                        else:
                            D[o] = _land(_land(D[a], D[b]), d)
                            C[o] = _land(C[a], C[b])
                    else:
                        lo_, hi_ = f(L[a], H[a], L[b], H[b])
                        D[o], C[o] = _land(D[a], D[b]), _land(C[a], C[b])
                    L[o], H[o] = lo_, hi_
                elif kind == "un":
                    _, o, a, f, has_d, disc = ins
                    if has_d:
                        lo_, hi_, d = f(L[a], H[a])
                        if disc:
                            D[o], C[o] = D[a], _land(C[a], d)
                        else:
                            D[o], C[o] = _land(D[a], d), C[a]
                    else:
                        lo_, hi_ = f(L[a], H[a])
                        D[o] = D[a]
                        C[o] = _land(C[a], _false_where(lo_ != hi_)) if disc else C[a]
                    L[o], H[o] = lo_, hi_
                elif kind == "const":
                    _, o, c = ins
                    L[o] = H[o] = c
                    D[o] = C[o] = None
                elif kind == "cbad":
                    _, o, lo_c, hi_c = ins
                    L[o], H[o] = np.full(B, lo_c), np.full(B, hi_c)
                    D[o], C[o] = np.zeros(B, dtype=bool), None
                elif kind == "in":
                    _, o, k, nz = ins
                    p = in_pos[k][nz]
                    L[o], H[o] = Lin[k][p], Hin[k][p]
                    D[o] = C[o] = None
                elif kind == "out":
                    _, a, k, nz = ins
                    p = out_pos[k][nz]
                    out_lo[k][p], out_hi[k][p] = L[a], H[a]
                    if aff:
                        if A[a] is None:
                            forms[k][0][p, 0] = L[a]
                        else:
                            forms[k][0][p], forms[k][1][p] = A[a], R[a]
                    if D[a] is not None:
                        out_d[k][p] = D[a]
                    if C[a] is not None:
                        out_c[k][p] = C[a]
                elif kind == "ifz":
                    _, o, c, y, slot = ins
                    if slot is not None:  # a branch of a selection: keep what the selection needs
                        S[slot] = (L[c], H[c], D[c], C[c], L[y], H[y], D[y], C[y], A[y], R[y])
                    lo_, hi_, nz, z = i_if_else_zero(L[c], H[c], L[y], H[y])
                    dy, cy = D[y], C[y]
                    # defined: the condition is, and y is wherever it may be taken
                    dd = None if dy is None else (dy | z)
                    # continuous: the condition is decided, and y is where it is taken
                    decided = nz | z
                    cc = _land(_false_where(~decided), None if cy is None else (cy | z))
                    D[o] = _land(D[c], dd)
                    C[o] = _land(C[c], cc)
                    L[o], H[o] = lo_, hi_
                elif kind == "divc":
                    _, o, a, c = ins
                    L[o], H[o] = i_divc(L[a], H[a], c)
                    D[o], C[o] = D[a], C[a]
                elif kind == "sel":
                    _, o, st, sf = ins
                    Lc, Hc, Dc, Cc, La, Ha, Da, Ca, Aa, Ra = S[st]
                    Lb, Hb, Db, Cb, Ab, Rb = S[sf][4:]
                    nz, z = _nonzero(Lc, Hc), _zero(Lc, Hc)
                    L[o] = np.where(nz, La, np.where(z, Lb, np.minimum(La, Lb)))
                    H[o] = np.where(nz, Ha, np.where(z, Hb, np.maximum(Ha, Hb)))
                    D[o] = _land(Dc, _land(_or_mask(Da, z), _or_mask(Db, nz)))
                    C[o] = _land(_land(Cc, _false_where(~(nz | z))), _land(_or_mask(Ca, z), _or_mask(Cb, nz)))
                    sel_data = (nz, z, Aa, Ra, La, Ab, Rb, Lb)
                elif kind == "lepair":
                    _, o, a, b = ins
                    lo_, hi_ = i_add(L[a], H[a], L[b], H[b])
                    L[o], H[o] = np.maximum(lo_, 1.0), np.minimum(hi_, 2.0)
                    D[o], C[o] = _land(D[a], D[b]), _land(C[a], C[b])
                elif kind == "constpow":
                    _, o, a, c = ins
                    lo_, hi_, d = i_constpow(L[a], H[a], c)
                    L[o], H[o] = lo_, hi_
                    D[o], C[o] = _land(D[a], d), C[a]
                elif kind == "copy":
                    _, o, a = ins
                    L[o], H[o], D[o], C[o] = L[a], H[a], D[a], C[a]
                else:  # pragma: no cover - compile() only emits the kinds above
                    raise AssertionError(kind)
                if aff and kind != "out":
                    o = ins[1]
                    F[o] = True
                    if kind == "const":
                        A[o], R[o] = None, 0.0
                    elif kind == "cbad":
                        A[o], R[o] = _aff_from_interval(L[o], H[o], ns, B)
                        F[o] = False
                    elif kind == "sel":
                        F[o] = _affine_select(o, sel_data, L, H, A, R, ns, B)
                    elif kind == "in":
                        _, o, k, nz = ins
                        Z = np.zeros((ns + 1, B))
                        cen = 0.5 * L[o] + 0.5 * H[o]
                        Z[0] = cen
                        Z[1 + offsets[k] + in_pos[k][nz]] = round_up_sum(np.maximum(H[o] - cen, cen - L[o]))
                        A[o], R[o] = Z, np.zeros(B)
                    else:
                        F[o] = _affine_step(ins, kind, pre, L, H, A, R, ns, B)
                if _trace is not None and kind != "out":
                    _trace.append((ins, np.broadcast_to(L[ins[1]], (B,)).copy(), np.broadcast_to(H[ins[1]], (B,)).copy()))
        return IntervalResult(out_lo, out_hi, out_d, out_c, forms)

    def point(self, X: np.ndarray) -> IntervalResult:
        """Enclosures at points: ``X`` of shape ``(numel_in, B)`` (one-input functions)."""
        return self(X, X)


def interval_eval(fn: Any, lo: Any, hi: Any) -> list[tuple[np.ndarray, np.ndarray]]:
    """``[(lo_k, hi_k) for each output k]`` of ``fn`` on the boxes ``[lo, hi]`` (see
    :class:`IntervalFunction`; compile once with it when evaluating repeatedly)."""
    res = IntervalFunction(fn)(lo, hi)
    return list(zip(res.lo, res.hi))


def covered_ops() -> tuple[str, ...]:
    """The names of the CasADi operations covered (``OP_...``)."""
    return COVERED_OPS


# ---------------------------------------------------------------------------- helpers
def i_dot(al: Sequence, ah: Sequence, bl: Sequence, bh: Sequence) -> tuple[np.ndarray, np.ndarray]:
    """``sum_i [a_i] [b_i]`` over the first axis, rounded outward (for callers' forms)."""
    lo, hi = i_mul(al[0], ah[0], bl[0], bh[0])
    for i in range(1, len(al)):
        pl, ph = i_mul(al[i], ah[i], bl[i], bh[i])
        lo, hi = i_add(lo, hi, pl, ph)
    return lo, hi


def mignitude(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``min |x|`` over ``[lo, hi]`` (0 where the interval holds 0)."""
    return np.where((lo <= 0) & (hi >= 0), 0.0, np.minimum(np.abs(lo), np.abs(hi)))


# ---------------------------------------------------------------------------- graph rewrite
def smooth_softplus(fn: Any) -> tuple[Any, int]:
    """Rebuild ``fn`` with lyapcert's stable softplus ``fmax(z, 0) + log1p(exp(-|z|))``
    written as ``log1p(exp(z))``; returns ``(function, number of rewrites)``.

    The two are the same function in real arithmetic, but CasADi differentiates the first
    piece by piece: ``d/dz = [z >= 0] - sign(z) exp(-|z|) / (1 + exp(-|z|))``, two jumps that
    cancel only in exact arithmetic, so the interval of the derivative on any box where
    ``z`` changes sign is ``[-0.5, 1.5]`` instead of ``[0.5 +- ...]``, however small the box --
    and the gradient of a REF energy (softplus of its ``beta`` network) is then loose along
    whole curves. The rewritten graph's derivative is the smooth ``exp(z) / (1 + exp(z))``.
    (For ``z > 709`` ``exp`` overflows: the interval bounds stay sound, only loose.)
    Everything else is rebuilt as it was.
    """
    ca = _ca()
    if not isinstance(fn, ca.Function):
        raise InvalidInputError(f"smooth_softplus needs a casadi.Function, got {type(fn).__name__}")
    if not fn.is_a("SXFunction"):
        fn = fn.expand()
    id_name = {getattr(ca, k): k for k in dir(ca) if k.startswith("OP_")}
    ins_sym = [ca.SX.sym(fn.name_in(k), fn.sparsity_in(k)) for k in range(fn.n_in())]
    outs_nz: list[list[Any]] = [[ca.SX(0)] * fn.nnz_out(k) for k in range(fn.n_out())]
    w: dict[int, Any] = {}
    vid_of: dict[int, int] = {}
    node: dict[int, Any] = {}
    origin: dict[int, tuple] = {}
    rewrites = 0
    for k in range(fn.n_instructions()):
        op = fn.instruction_id(k)
        name = id_name.get(op, "")
        i = list(fn.instruction_input(k))
        o = list(fn.instruction_output(k))
        if name == "OP_OUTPUT":
            outs_nz[o[0]][o[1]] = w[i[0]]
            continue
        if name == "OP_INPUT":
            e = ins_sym[i[0]].nz[i[1]]
            org = (name, ())
        elif name == "OP_CONST":
            c = float(fn.instruction_constant(k))
            e = ca.SX(c)
            org = (name, (c,))
        elif name == "OP_ASSIGN":
            w[o[0]], vid_of[o[0]] = w[i[0]], vid_of[i[0]]
            continue
        else:
            vids = tuple(vid_of[j] for j in i)
            org = (name, vids)
            e = None
            if name == "OP_ADD":
                z = _softplus_argument(origin, vids)
                if z is not None:
                    e = ca.log1p(ca.exp(node[z]))
                    rewrites += 1
            if e is None:
                e = ca.SX.binary(op, w[i[0]], w[i[1]]) if len(i) == 2 else ca.SX.unary(op, w[i[0]])
        vid = k
        w[o[0]], vid_of[o[0]], node[vid], origin[vid] = e, vid, e, org
    outs = [ca.SX(fn.sparsity_out(k), ca.vertcat(*outs_nz[k]) if outs_nz[k] else ca.SX(0, 1)) for k in range(fn.n_out())]
    new = ca.Function(fn.name() + "_smooth", ins_sym, outs, fn.name_in(), fn.name_out())
    return new, rewrites


def _softplus_argument(origin: dict[int, tuple], vids: tuple):
    """The value id of ``z`` when ``vids`` are ``fmax(z, 0)`` and ``log1p(exp(-|z|))``."""
    for a, b in ((vids[0], vids[1]), (vids[1], vids[0])):
        u, v = origin.get(a), origin.get(b)
        if u is None or v is None or u[0] != "OP_FMAX" or v[0] != "OP_LOG1P":
            continue
        args = u[1]
        zero = [j for j in args if origin.get(j, ("",))[0] == "OP_CONST" and origin[j][1][0] == 0.0]
        if not zero:
            continue
        z = args[1] if args[0] == zero[0] else args[0]
        e = origin.get(v[1][0])
        if e is None or e[0] != "OP_EXP":
            continue
        n = origin.get(e[1][0])
        if n is None or n[0] != "OP_NEG":
            continue
        f = origin.get(n[1][0])
        if f is not None and f[0] == "OP_FABS" and f[1][0] == z:
            return z
    return None
