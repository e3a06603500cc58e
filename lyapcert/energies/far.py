"""Far from the target: ``V`` and ``gradV`` in power-of-two scaled arithmetic.

Every family's ``V`` grows like a power of ``|x|`` (``|x|^2`` for QF, ``|x|^(2d)`` for SOS), so
beyond ``|x| ~ 1e154`` the plain formulas overflow *inside* the computation: a square becomes
``inf`` and then meets a zero (``0 * inf``), its own negative (``inf - inf``) or itself
(``inf / inf``), and the result is NaN although ``V`` itself is just too large (``+inf``) and
most of ``gradV`` is representable. Autograd cannot be rescued by rewriting the forward: the
cotangent of an overflowing square is itself ``inf`` and turns every exact zero of the
gradient into NaN.

The remedy is the one of ``hypot``. Write ``x = 2^k u`` with ``k`` the binary exponent of
``max_i |x_i|``, so that ``1/2 <= max_i |u_i| < 1`` (exact: a power of two only shifts the
exponent). A family rewrites ``V`` and ``gradV`` as sums of terms ``c_j(u) 2^(p_j k)``, each
coefficient ``c_j`` computed from ``u`` alone (no overflow), and :func:`sum_pow2` adds them at
the exponent of the largest: ``V = 2^K sum_j c_j 2^(p_j k - K)`` is then exact up to a few
rounding errors, ``+inf`` exactly when it exceeds the float range, and an exactly zero
gradient entry stays 0. :func:`mul_pow2` multiplies by ``2^n`` for any integer ``n`` (even
``n > 1024``) without forming ``2^n``.

The base class (:class:`~lyapcert.energies.Energy`) evaluates rows with
``max_i |x_i| > far_threshold`` this way (:func:`far_threshold`) and every other row by the
family's ordinary formulas, untouched; :class:`FarValue` attaches the far rows' gradient to
autograd.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch


def max_exponent(dtype: torch.dtype) -> int:
    """``e`` with ``2^(e-1) <= finfo.max < 2^e``: 1024 for float64, 128 for float32."""
    return math.frexp(torch.finfo(dtype).max)[1]


def far_threshold(dtype: torch.dtype, power: int) -> float:
    """``2^((3/4) e_max / power)``: below it a quantity growing like ``|x|^power`` stays under
    ``2^(3 e_max / 4)`` (``2^768`` in float64), leaving ``2^(e_max / 4)`` for the weights."""
    e = max_exponent(dtype)
    return 2.0 ** ((e - e // 4) // int(power))


def exponent(v: torch.Tensor) -> torch.Tensor:
    """The binary exponent ``e`` of ``v = m 2^e`` with ``1/2 <= |m| < 1`` (int64; 0 for ``v = 0``)."""
    return torch.frexp(v)[1].to(torch.int64)


def mul_pow2(v: torch.Tensor, n: torch.Tensor | int) -> torch.Tensor:
    """``v 2^n`` for finite ``v`` and any integer ``n`` (broadcast), correctly rounded.

    ``+-inf`` where the product overflows, 0 where it underflows, never NaN. ``|n|`` is first
    clamped to ``2 e_max + 60`` (beyond, every finite non-zero ``v`` overflows or underflows
    anyway), then ``2^n`` is applied as three factors of the same sign, each representable
    (at most ``2^704`` in float64); the partial products move monotonically from ``v`` to the
    result, so none overflows or underflows before the last.
    """
    n = torch.as_tensor(n, device=v.device)
    e = max_exponent(v.dtype)
    n = n.to(torch.int64).clamp(-(2 * e + 60), 2 * e + 60)
    a = torch.div(n, 3, rounding_mode="trunc")
    b = torch.div(n - a, 2, rounding_mode="trunc")
    return v * pow2(a, v.dtype) * pow2(b, v.dtype) * pow2(n - a - b, v.dtype)


def pow2(n: torch.Tensor, dtype: torch.dtype) -> torch.Tensor:
    """``2^n`` for integers ``n`` in the exponent range of ``dtype`` (``exp2`` is exact there)."""
    return torch.exp2(n.to(dtype))


def scale_rows(x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``(u, k)`` with ``x = 2^k u`` row by row, ``k`` (shape ``(N,)``) the exponent of
    ``max_i |x_i|``, so ``1/2 <= max_i |u_i| < 1`` for a non-zero row. Exact, except that
    coordinates below ``2^(k - 1074)`` underflow (they are negligible next to the largest)."""
    k = exponent(x.abs().amax(-1))
    return mul_pow2(x, -k.unsqueeze(-1)), k


def sum_pow2_parts(terms: Sequence[tuple[torch.Tensor, torch.Tensor | int]], rows: bool = False):
    """``(m, K)`` with ``sum_j c_j 2^(n_j) = m 2^K``: ``K`` the largest exponent among the
    non-zero terms (element by element, or per row, shared by the last axis, if ``rows``),
    ``m`` the sum taken at that exponent (``|m| < len(terms)``)."""
    floor = -(4 * max_exponent(terms[0][0].dtype))
    tops = []
    for c, n in terms:
        e = torch.where(c == 0, floor, exponent(c) + torch.as_tensor(n, device=c.device))
        tops.append(e.amax(-1, keepdim=True) if rows else e)
    K = tops[0]
    for top in tops[1:]:
        K = torch.maximum(K, top)
    m = sum(mul_pow2(c, torch.as_tensor(n, device=c.device) - K) for c, n in terms)
    return m, K


def sum_pow2(terms: Sequence[tuple[torch.Tensor, torch.Tensor | int]]) -> torch.Tensor:
    """``sum_j c_j 2^(n_j)`` as a float: each term is scaled to the largest exponent before
    the addition (:func:`sum_pow2_parts`), so nothing overflows unless the sum does, and a sum
    of exactly-zero terms is 0. ``n_j`` broadcast against ``c_j`` (a per-row exponent as
    ``(N, 1)``)."""
    m, K = sum_pow2_parts(terms)
    return mul_pow2(m, K)


def clamp_finite(v: torch.Tensor) -> torch.Tensor:
    """``v`` with ``+-inf`` replaced by ``+-finfo.max``: the input of a network that saturates."""
    big = torch.finfo(v.dtype).max
    return v.clamp(-big, big)


class FarValue(torch.autograd.Function):
    """``V`` of far rows, computed without autograd, with its gradient attached.

    ``FarValue.apply(x, v, g)`` returns ``v``; its backward gives ``x`` the cotangent
    ``dL/dV * g`` (0 where ``dL/dV = 0``, even against an infinite ``g``). The far rows have no
    gradient with respect to the weights and a zero second derivative: training happens on
    the data, ``|x| <= 1``, far below the threshold.
    """

    @staticmethod
    def forward(ctx, x: torch.Tensor, v: torch.Tensor, g: torch.Tensor) -> torch.Tensor:
        ctx.save_for_backward(g)
        return v.clone()

    @staticmethod
    def backward(ctx, dv: torch.Tensor):
        (g,) = ctx.saved_tensors
        dv = dv.unsqueeze(-1)
        return torch.where(dv == 0, torch.zeros_like(g), dv * g), None, None
