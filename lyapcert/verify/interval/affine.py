"""First-order affine forms over ``B`` boxes at once (reduced affine arithmetic).

A form is ``(Z, r)``: ``Z`` of shape ``(1 + n_sym, B)`` -- ``Z[0]`` the centre, ``Z[1:]`` the
coefficients of the noise symbols ``eps_j in [-1, 1]``, one per input entry -- and a remainder
radius ``r`` of shape ``(B,)``; on each box it encloses every value in ``Z[0] + sum_j Z[j]
eps_j +- r``. Linear operations act on the coefficients; each nonlinear operation puts its
error into ``r``:

* a product ``x y`` is ``x0 y + y0 x - x0 y0`` plus ``Rx Ry`` (``Rx = sum_j |x_j| + rx`` the
  form's radius), a square ``x^2`` is ``2 x0 x - x0^2`` shifted by ``Rx^2 / 2`` +- ``Rx^2 / 2``;
* a smooth ``f`` uses the mean-value linearisation ``f(t*) + alpha (x - t*)`` around ``t* =
  clip(x0, a, b)`` (``[a, b]`` the range of ``x``), ``alpha`` the midpoint of the interval of
  ``f'`` over ``[a, b]``, remainder ``max |f' - alpha| max |x - t*|``;
* ``|t|`` and ``max(t, 0)`` (thus ``fmax``, ``fmin``) use their chord relaxations on ``[a, b]``;
* a selection ``c ? p : q`` takes ``p`` or ``q`` where ``c`` is decided and their midpoint +-
  half their difference where not.

Rounding: every coefficient computed with a single rounding is off by at most 2^-53 of its
magnitude, so ``_G1 * |Z|`` is added to ``r``; a coefficient made of two products and a sum
uses ``_G2`` times the magnitudes of its terms; every radius is a sum of nonnegative terms,
each with at most a couple of roundings, inflated by ``_INFL`` (covering ~30 roundings of
2^-53) plus ``TINY`` (underflow), see :func:`radius`.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .ops import (
    i_acos,
    i_acosh,
    i_add,
    i_asin,
    i_asinh,
    i_atan,
    i_atanh,
    i_constpow,
    i_cos,
    i_cosh,
    i_exp,
    i_expm1,
    i_inv,
    i_log,
    i_log1p,
    i_mulc,
    i_neg,
    i_sin,
    i_sinh,
    i_sq,
    i_sqrt,
    i_sub,
    i_tanh,
)
from .rounding import TINY, round_down, round_down_sum, round_up, round_up_sum

_G1 = 2.0**-52
_G2 = 2.0**-50
_INFL = 1.0 + 2.0**-48


# ---------------------------------------------------------------------------- building blocks
def radius(s):
    """A sum ``s`` of nonnegative terms, rounded up (inflated by ``_INFL``, plus ``TINY``)."""
    return s * _INFL + TINY


def abs_sum(Z):
    """``sum_j |Z[j]|`` over the first axis."""
    return np.abs(Z).sum(axis=0)


def form_range(Z, r):
    """The interval ``Z[0] +- (sum_j |Z[j]| + r)`` of a form, rounded outward."""
    S = radius(abs_sum(Z[1:]) + r)
    return round_down_sum(Z[0] - S), round_up_sum(Z[0] + S)


def interval_form(lo, hi, n_sym, B):
    """The form of an interval: no noise terms, centre and radius (inf if unbounded)."""
    lo = np.broadcast_to(lo, (B,))
    hi = np.broadcast_to(hi, (B,))
    fin = np.isfinite(lo) & np.isfinite(hi)
    mid = np.where(fin, 0.5 * lo + 0.5 * hi, 0.0)
    rad = np.where(fin, radius(np.maximum(round_up_sum(hi - mid), round_up_sum(mid - lo))), np.inf)
    Z = np.zeros((n_sym + 1, B))
    Z[0] = mid
    return Z, rad


def constant_form(value, n_sym, B):
    """The form of a constant ``value``: the centre, no noise terms, no remainder."""
    Z = np.zeros((n_sym + 1, B))
    Z[0] = value
    return Z, np.zeros(B)


def input_form(lo, hi, symbol, n_sym, B):
    """The form of an input entry in ``[lo, hi]``: its centre plus its half-width times its
    own noise symbol (row ``symbol`` of ``Z``), no remainder."""
    Z = np.zeros((n_sym + 1, B))
    cen = 0.5 * lo + 0.5 * hi
    Z[0] = cen
    Z[symbol] = round_up_sum(np.maximum(hi - cen, cen - lo))
    return Z, np.zeros(B)


# ---------------------------------------------------------------------------- linear operations
def scaled_form(Z, r, c):
    """``c x`` for a constant ``c``."""
    Zc = c * Z
    return Zc, radius(abs(c) * r + _G1 * abs_sum(Zc))


def divided_form(Z, r, c):
    """``x / c`` for a nonzero constant ``c``."""
    Zc = Z / c
    return Zc, radius(r / abs(c) + _G1 * abs_sum(Zc))


def sum_form(Za, ra, Zb, rb, subtract: bool):
    """``a + b`` (or ``a - b``) of two forms."""
    Z = Za - Zb if subtract else Za + Zb
    return Z, radius(ra + rb + _G1 * abs_sum(Z))


def shifted_form(Z, r, c, subtract: bool, constant_first: bool):
    """``x + c``, ``x - c`` (``constant_first`` False) or ``c + x``, ``c - x`` (True) for a
    constant ``c``: only the centre moves."""
    if constant_first:
        Zs = -Z if subtract else Z.copy()
        Zs[0] = c + Zs[0]
    else:
        Zs = Z.copy()
        Zs[0] = Zs[0] - c if subtract else Zs[0] + c
    return Zs, radius(r + _G1 * np.abs(Zs[0]))


# ---------------------------------------------------------------------------- nonlinear operations
def product_form(Za, ra, Zb, rb):
    """``a b``: ``x0 b + y0 a - x0 y0`` plus ``Ra Rb`` in the remainder."""
    x0, y0 = Za[0], Zb[0]
    Z = x0 * Zb + y0 * Za
    Z[0] = x0 * y0
    Ra, Rb = radius(abs_sum(Za[1:]) + ra), radius(abs_sum(Zb[1:]) + rb)
    err = _G2 * (np.abs(x0) * abs_sum(Zb[1:]) + np.abs(y0) * abs_sum(Za[1:])) + _G1 * np.abs(Z[0])
    return Z, radius(np.abs(x0) * rb + np.abs(y0) * ra + Ra * Rb + err)


def square_form(Z, r):
    """``x^2``: ``2 x0 x - x0^2`` shifted by ``Rx^2 / 2``, remainder ``Rx^2 / 2``."""
    x0 = Z[0]
    Rx = radius(abs_sum(Z[1:]) + r)  # rounded up: it bounds |x - x0|
    Zs = 2.0 * x0 * Z
    Zs[0] = x0 * x0 + 0.5 * (Rx * Rx)
    return Zs, radius(2.0 * np.abs(x0) * r + 0.5 * (Rx * Rx) + _G2 * (abs_sum(Zs) + Rx * Rx))


def linear_relaxation(Zx, rx, lam, mu, nu):
    """``lam x + mu +- nu`` for arrays ``lam, mu, nu >= 0`` (a linear relaxation)."""
    Z = lam * Zx
    Z[0] = Z[0] + mu
    r = radius(np.abs(lam) * rx + nu + _G2 * (abs_sum(Z) + np.abs(mu)))
    return Z, r


def mean_value_form(Zx, rx, a, b, fI, dI):
    """``f(x)`` by the mean-value linearisation around ``t* = clip(x0, a, b)``; ``fI`` and
    ``dI`` are the interval extensions of ``f`` and ``f'``, ``[a, b]`` the range of ``x``."""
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
    r = radius(np.abs(alpha) * rx + dm * dt + frad + _G2 * (abs_sum(Z) + np.abs(f0) + np.abs(alpha * shift)))
    return Z, r


def relu_form(Zd, rd, a, b):
    """``max(t, 0)`` of the form ``d`` with range ``[a, b]`` (the chord where ``a < 0 < b``)."""
    lam = np.where(a >= 0, 1.0, np.where(b <= 0, 0.0, np.clip(b / (b - a), 0.0, 1.0)))
    straddle = (a < 0) & (b > 0)
    k1 = round_up(-lam * a)
    k2 = round_up(round_up_sum(1.0 - lam) * b)
    kappa = np.where(straddle, np.maximum(np.maximum(k1, k2), 0.0), 0.0)
    return linear_relaxation(Zd, rd, lam, 0.5 * kappa, 0.5 * kappa)


def abs_form(Zx, rx, a, b):
    """``|t|`` of the form ``x`` with range ``[a, b]`` (the chord where ``a < 0 < b``)."""
    straddle = (a < 0) & (b > 0)
    lam = np.where(a >= 0, 1.0, np.where(b <= 0, -1.0, np.clip((b + a) / (b - a), -1.0, 1.0)))
    k1 = round_up_sum(b - round_down(lam * b))
    k2 = round_up_sum(-a - round_down(lam * a))
    kappa = np.where(straddle, np.maximum(np.maximum(k1, k2), 0.0), 0.0)
    return linear_relaxation(Zx, rx, lam, 0.5 * kappa, 0.5 * kappa)


def extremum_form(Za, ra, Zb, rb, diff_lo, diff_hi, maximum: bool):
    """``fmax(a, b) = b + max(a - b, 0)`` or ``fmin(a, b) = a - max(a - b, 0)``;
    ``[diff_lo, diff_hi]`` an interval of ``a - b`` (intersected with its form's range)."""
    Zd, rd = sum_form(Za, ra, Zb, rb, subtract=True)
    al, ah = form_range(Zd, rd)
    Zr, rr = relu_form(Zd, rd, np.maximum(diff_lo, al), np.minimum(diff_hi, ah))
    Z = Zb + Zr if maximum else Za - Zr
    return Z, radius((rb if maximum else ra) + rr + _G1 * abs_sum(Z))


def quotient_form(Za, ra, Zb, rb, b_lo, b_hi):
    """``a / b = a (1 / b)``, ``1 / b`` by the mean-value linearisation of ``inv`` over the
    range ``[b_lo, b_hi]`` of ``b``."""
    Zi, ri = mean_value_form(Zb, rb, b_lo, b_hi, i_inv, _d_inv)
    return product_form(Za, ra, Zi, ri)


def select_form(nz, z, Za, ra, Zb, rb, B):
    """``c ? a : b``: ``a`` where ``c`` is surely nonzero (``nz``), ``b`` where surely zero
    (``z``), else the midpoint of the two plus half their difference as remainder."""
    Zd = Za - Zb
    Zm = 0.5 * Za + 0.5 * Zb
    rm = radius(0.5 * (ra + rb) + 0.5 * (abs_sum(Zd) + ra + rb) + _G1 * (abs_sum(Zm) + abs_sum(Zd)))
    nzb, zb = np.broadcast_to(nz, (B,)), np.broadcast_to(z, (B,))
    return np.where(nzb, Za, np.where(zb, Zb, Zm)), np.where(nzb, ra, np.where(zb, rb, rm))


def power_form(Z, r, a, b, c):
    """``x ** c`` for a constant ``c``, by the mean-value linearisation (``f' = c x^(c-1)``)."""

    def fI(l, h):
        return i_constpow(l, h, c)

    def dI(l, h):
        pl, ph = i_constpow(l, h, c - 1.0)[:2]
        return i_mulc(pl, ph, c)

    return mean_value_form(Z, r, a, b, fI, dI)


def smooth_form(f, Z, r, a, b):
    """``f(x)`` for a smooth interval function ``f`` of :data:`DERIVATIVES`."""
    return mean_value_form(Z, r, a, b, f, DERIVATIVES[f])


# ---------------------------------------------------------------------------- derivatives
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
    sl, sh = i_sq(l, h)
    return i_add(sl, sh, 1.0, 1.0)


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


#: interval function -> interval of its derivative (for the mean-value linearisation)
DERIVATIVES: dict[Callable, Callable] = {
    i_exp: _d_exp,
    i_expm1: _d_exp,
    i_tanh: _d_tanh,
    i_log: _d_log,
    i_log1p: _d_log1p,
    i_sqrt: _d_sqrt,
    i_inv: _d_inv,
    i_sin: _d_sin,
    i_cos: _d_cos,
    i_atan: _d_atan,
    i_asinh: _d_asinh,
    i_asin: _d_asin,
    i_acos: _d_acos,
    i_atanh: _d_atanh,
    i_acosh: _d_acosh,
    i_sinh: lambda l, h: i_cosh(l, h),
    i_cosh: lambda l, h: i_sinh(l, h),
}
