"""The functions and methods of :func:`~lyapcert.verify.from_torch`, bound by torch's own signatures.

A call's arguments are bound to the parameter names of the callable's real signature
(``torch.fx.operator_schemas.normalize_function``: torch's schema for builtins, the Python
signature otherwise), never by position. :data:`ARGUMENTS` says, for every covered op, what is
done with each parameter: read (``HANDLED``) or accepted at one value only (anything else is
refused by name and value); a parameter the table does not list is refused, so that a torch
version that adds one cannot be misread silently. ``tests/verify/convert/test_from_torch.py`` plants a
non-default value of every parameter of every covered callable and checks that the rebuilt
function equals torch's at random points or that the call is refused.
"""

from __future__ import annotations

import inspect
import operator
import typing
from collections.abc import Callable
from typing import Any

import casadi as ca
import torch
import torch.nn.functional as F
from torch.fx.operator_schemas import normalize_function

from ...errors import UnsupportedTorchError


def softplus(x: Any, beta: float = 1.0, threshold: float = 20.0) -> Any:
    """torch's Softplus: ``log1p(exp(beta x)) / beta``, and ``x`` itself where ``beta x > threshold``."""
    bx = beta * x
    return ca.if_else(bx > threshold, x, ca.log1p(ca.exp(bx)) / beta)


def sigmoid(x: Any) -> Any:
    return 1.0 / (1.0 + ca.exp(-x))


def leaky_relu(x: Any, slope: float = 0.01) -> Any:
    return ca.fmax(x, 0) + slope * ca.fmin(x, 0)


def elu(x: Any, alpha: float = 1.0) -> Any:
    return ca.if_else(x > 0, x, alpha * ca.expm1(x))


def clamp(x: Any, lo: Any = None, hi: Any = None) -> Any:
    """torch.clamp / Hardtanh: ``min(max(x, lo), hi)`` (``hi`` wins where ``lo > hi``, as in torch)."""
    y = x if lo is None else ca.fmax(x, float(lo))
    return y if hi is None else ca.fmin(y, float(hi))


#: Elementwise functions of one tensor without parameters, by torch's names.
UNARY: dict[str, Callable[[Any], Any]] = {
    "tanh": ca.tanh,
    "sigmoid": sigmoid,
    "relu": lambda x: ca.fmax(x, 0),
    "exp": ca.exp,
    "log": ca.log,
    "log1p": ca.log1p,
    "sqrt": ca.sqrt,
    "abs": ca.fabs,
    "sin": ca.sin,
    "cos": ca.cos,
    "square": lambda x: x * x,
    "neg": lambda x: -x,
    "silu": lambda x: x * sigmoid(x),
    "softsign": lambda x: x / (1.0 + ca.fabs(x)),
}

HANDLED = "handled"
_IN = {"input": HANDLED}
_INPLACE = {"input": HANDLED, "inplace": HANDLED}  # inplace: see the converter's mutation rule
#: For each covered op (by canonical name): each parameter of torch's signature, ``HANDLED``
#: or ``("only", value)``.
ARGUMENTS: dict[str, dict[str, Any]] = {
    **{name: _IN for name in UNARY if name not in ("relu", "silu")},
    "relu": _INPLACE,
    "silu": _INPLACE,
    "add": {"input": HANDLED, "other": HANDLED, "alpha": HANDLED},
    "sub": {"input": HANDLED, "other": HANDLED, "alpha": HANDLED},
    "mul": {"input": HANDLED, "other": HANDLED},
    "div": {"input": HANDLED, "other": HANDLED, "rounding_mode": ("only", None)},
    "pow": {"input": HANDLED, "exponent": HANDLED},
    "matmul": {"input": HANDLED, "other": HANDLED},
    "softplus": {"input": HANDLED, "beta": HANDLED, "threshold": HANDLED},
    "leaky_relu": {"input": HANDLED, "negative_slope": HANDLED, "inplace": HANDLED},
    "elu": {"input": HANDLED, "alpha": HANDLED, "inplace": HANDLED},
    "hardtanh": {"input": HANDLED, "min_val": HANDLED, "max_val": HANDLED, "inplace": HANDLED},
    "clamp": {"input": HANDLED, "min": HANDLED, "max": HANDLED},
    "sum": {"input": HANDLED, "dim": HANDLED, "keepdim": HANDLED, "dtype": ("only", None)},
    "mean": {"input": HANDLED, "dim": HANDLED, "keepdim": HANDLED, "dtype": ("only", None)},
    "cat": {"tensors": HANDLED, "dim": HANDLED},
    "linear": {"input": HANDLED, "weight": HANDLED, "bias": HANDLED},
}

#: Covered functions, by identity (never by name: a user function called ``relu`` is not torch's).
FUNCTIONS: dict[Any, str] = {
    **{
        getattr(torch, n): n
        for n in (*UNARY, "add", "sub", "mul", "div", "pow", "matmul", "clamp", "sum", "mean", "cat")
        if n not in ("silu", "softsign")
    },
    torch.true_divide: "div",
    torch.clip: "clamp",
    F.relu: "relu",
    F.tanh: "tanh",
    F.sigmoid: "sigmoid",
    F.silu: "silu",
    F.softsign: "softsign",
    F.softplus: "softplus",
    F.leaky_relu: "leaky_relu",
    F.elu: "elu",
    F.hardtanh: "hardtanh",
    F.linear: "linear",
}
#: Python operators (bound by their own signature ``(a, b)``), as the op of that meaning.
OPERATORS: dict[Any, tuple[str, tuple[str, ...]]] = {
    operator.add: ("add", ("input", "other")),
    operator.sub: ("sub", ("input", "other")),
    operator.mul: ("mul", ("input", "other")),
    operator.truediv: ("div", ("input", "other")),
    operator.pow: ("pow", ("input", "exponent")),
    operator.matmul: ("matmul", ("input", "other")),
    operator.neg: ("neg", ("input",)),
}
#: Covered tensor methods (``x.add(y)`` binds as ``torch.add(x, y)``); a trailing ``_`` is in place.
METHODS = tuple(sorted(n for n in ARGUMENTS if hasattr(torch.Tensor, n) and hasattr(torch, n)))


def _type_of(a: Any) -> Any:
    if isinstance(a, (ca.SX, ca.DM, ca.MX)):
        return torch.Tensor
    if isinstance(a, (list, tuple)):
        if a and all(isinstance(b, (ca.SX, ca.DM, ca.MX)) for b in a):
            return typing.List[torch.Tensor]  # noqa: UP006 (torch matches typing.List)
        return typing.List[int]  # noqa: UP006
    return type(a)


def bind(target: Any, args: list, kwargs: dict, what: str) -> tuple[str, dict[str, Any]]:
    """``(op, {parameter: value})`` of a call of ``target`` (a function, an operator, or a
    method name), bound by the real signature, with every parameter checked against
    :data:`ARGUMENTS`."""
    if target in OPERATORS:
        op, names = OPERATORS[target]
        inspect.signature(target).bind(*args, **kwargs)  # raises on a wrong arity
        bound = dict(zip(names, args))
    else:
        if isinstance(target, str):
            op = target
            target = getattr(torch, target)
        else:
            op = FUNCTIONS[target]
        try:
            norm = normalize_function(
                target,
                tuple(args),
                dict(kwargs),
                arg_types=tuple(_type_of(a) for a in args),
                kwarg_types={k: _type_of(v) for k, v in kwargs.items()},
                normalize_to_only_use_kwargs=True,
            )
        except Exception as exc:  # noqa: BLE001 (torch raises RuntimeError, TypeError, ValueError, ...)
            raise UnsupportedTorchError(
                f"from_torch: {what}: its arguments do not bind to torch's signature "
                f"({type(exc).__name__}: {str(exc).splitlines()[0][:160]})"
            ) from None
        if norm is None:
            raise UnsupportedTorchError(f"from_torch: {what}: its arguments do not bind to torch's signature")
        bound = dict(norm.kwargs)
    rules = ARGUMENTS[op]
    for name, value in bound.items():
        rule = rules.get(name)
        if rule is None or (rule != HANDLED and value is not rule[1]):
            expected = "" if rule is None else f" (only {rule[1]!r} is covered)"
            raise UnsupportedTorchError(f"from_torch: {what} with {name}={value!r} is not covered{expected}")
    return op, bound


def _feature_axis(dim: Any, what: str) -> None:
    if isinstance(dim, (tuple, list)) and len(dim) == 1:
        dim = dim[0]
    if isinstance(dim, bool) or dim not in (-1, 1):
        raise UnsupportedTorchError(
            f"from_torch: {what} over dim={dim!r} is not covered (only the feature axis, -1 or 1)"
        )


def _number(v: Any, what: str) -> float | None:
    if v is None or (isinstance(v, (int, float)) and not isinstance(v, bool)):
        return v
    raise UnsupportedTorchError(f"from_torch: {what} must be a Python number; got {type(v).__name__}")


def _real(v: Any, what: str) -> float:
    """A parameter that must be a number (None too is refused, by name)."""
    number = _number(v, what)
    if number is None:
        raise UnsupportedTorchError(f"from_torch: {what} must be a Python number; got NoneType")
    return float(number)


def times(a: Any, b: Any) -> Any:
    if isinstance(a, (int, float)) or isinstance(b, (int, float)):
        return a * b
    return ca.times(a, b)


def divide(a: Any, b: Any) -> Any:
    if isinstance(b, (int, float)) or isinstance(a, (int, float)):
        return a / b
    return ca.rdivide(a, b)


def power(a: Any, p: Any) -> Any:
    if isinstance(p, bool) or not isinstance(p, (int, float)):
        raise UnsupportedTorchError("from_torch: pow needs a constant exponent (a Python number)")
    return a * a if p == 2 else ca.power(a, p)


def apply(op: str, b: dict[str, Any], what: str) -> Any:
    """The value of op ``op`` on bound arguments ``b``."""
    x: Any = b.get("input")  # None for cat (its operands are "tensors")
    if op in ("add", "sub"):
        other = b["other"] if b.get("alpha", 1) == 1 else times(_number(b["alpha"], "alpha"), b["other"])
        return x + other if op == "add" else x - other
    if op == "mul":
        return times(x, b["other"])
    if op == "div":
        return divide(x, b["other"])
    if op == "pow":
        return power(x, b["exponent"])
    if op == "matmul":
        if isinstance(b["other"], (ca.SX, ca.MX)):
            raise UnsupportedTorchError(
                f"from_torch: {what} with the state as its right operand is not covered (only x @ W, W a constant)"
            )
        return ca.mtimes(x, b["other"])
    if op in UNARY:
        return UNARY[op](x)
    if op == "softplus":
        return softplus(x, _real(b["beta"], "beta"), _real(b["threshold"], "threshold"))
    if op == "leaky_relu":
        return leaky_relu(x, _real(b["negative_slope"], "negative_slope"))
    if op == "elu":
        return elu(x, _real(b["alpha"], "alpha"))
    if op == "hardtanh":
        return clamp(x, _number(b["min_val"], "min_val"), _number(b["max_val"], "max_val"))
    if op == "clamp":
        return clamp(x, _number(b["min"], "clamp min"), _number(b["max"], "clamp max"))
    if op in ("sum", "mean"):
        _feature_axis(b.get("dim"), what)
        s = ca.sum2(x)
        return s / x.shape[1] if op == "mean" else s
    if op == "cat":
        _feature_axis(b["dim"], what)
        return ca.horzcat(*b["tensors"])
    y = ca.mtimes(x, b["weight"].T)  # linear
    return y if b["bias"] is None else y + b["bias"]
