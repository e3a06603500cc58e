"""Sound interval evaluation of CasADi SX graphs (outward rounded), for :func:`lyapcert.verify.certify`."""

from .evaluator import (
    COVERED_OPS,
    IntervalFunction,
    UnsupportedOpError,
    fpu_check,
    i_add,
    i_constpow,
    i_dot,
    i_sq,
    i_sub,
    interval_eval,
    round_down_sum,
    round_up_sum,
    smooth_softplus,
)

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
