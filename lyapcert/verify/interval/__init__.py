"""Sound interval evaluation of CasADi SX graphs (outward rounded), for :func:`lyapcert.verify.certify`.

``rounding`` (outward rounding and its assumptions), ``ops`` (interval operations), ``affine``
(first-order affine forms), ``instructions`` (the register machine), ``evaluator`` (compiler
and :class:`IntervalFunction`), ``rewrite`` (graph rewrites such as :func:`smooth_softplus`).
"""

from .evaluator import COVERED_OPS, IntervalFunction, UnsupportedOpError, interval_eval
from .ops import i_add, i_constpow, i_dot, i_sq, i_sub
from .rewrite import smooth_softplus
from .rounding import fpu_check, round_down_sum, round_up_sum

__all__ = [
    "COVERED_OPS",
    "IntervalFunction",
    "UnsupportedOpError",
    "fpu_check",
    "i_add",
    "i_constpow",
    "i_dot",
    "i_sq",
    "i_sub",
    "interval_eval",
    "round_down_sum",
    "round_up_sum",
    "smooth_softplus",
]
