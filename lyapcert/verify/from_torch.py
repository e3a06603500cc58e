"""``from_torch(module, dim)``: a plain ``torch.nn.Module`` as a CasADi function, for the verifiers.

The peers' certificates (LyZNet, fossil, alpha-beta-CROWN) are torch networks. This converter
traces the module with ``torch.fx`` and rebuilds its graph as an SX expression of one
input ``x`` (a batch of one row, ``(1, dim)``), with the weights as the float64 numbers they
are, under :func:`~lyapcert.verify.problem.faithful_sx` (no on-the-fly simplification). The
result is a ``casadi.Function`` ``R^dim -> R^m`` (``m = 1``: an energy ``V``; ``m = dim``: a field
``f``) that :func:`~lyapcert.verify.certify` and :func:`~lyapcert.verify.largest_sublevel`
accept. Covered, as far as they act on the feature axis of a ``(batch, features)`` tensor:

* layers (:data:`LAYERS`): ``Linear``, ``Tanh``, ``ReLU``, ``Sigmoid``, ``Softplus`` (with its
  ``beta`` and ``threshold``, as torch computes it), ``LeakyReLU``, ``ELU``, ``SiLU``,
  ``Softsign``, ``Hardtanh``, ``Identity``, ``Flatten``, ``Dropout`` in eval mode, and
  ``Sequential`` or any module whose ``forward`` traces into these;
* functions and methods (:data:`FUNCTIONS`): ``+ - * / **`` (constant exponents), ``@`` with
  a constant matrix, ``tanh sigmoid relu exp log log1p sqrt abs sin cos square neg``, ``sum``
  and ``mean`` over the last axis, ``cat`` on the last axis, column indexing ``x[:, i]`` and
  ``x[:, a:b]``, and ``torch.nn.functional``'s ``linear relu softplus tanh sigmoid leaky_relu``;
* constants: parameters and buffers (``get_attr``) and Python numbers.

Anything else raises :class:`~lyapcert.errors.UnsupportedTorchError` naming the node (its
module path and type, or the function or method) and listing what is covered. The rebuilt
function is compared with the module itself (a float64 copy) at ``check_points`` random points
of ``check_box`` and refused when they differ (:data:`RTOL`), so that what is certified is what
the module computes.
"""

from __future__ import annotations

import copy
from typing import Any, Callable

import casadi as ca
import numpy as np
import torch

from ..errors import DimensionError, InvalidInputError, UnsupportedTorchError
from .conversion_check import first_mismatch, sample_box
from .problem import faithful_sx

#: Relative tolerance of the check against the module: ``|module - twin| <= RTOL (|twin| + scale)``.
RTOL = 1e-9


def _softplus(x: Any, beta: float = 1.0, threshold: float = 20.0) -> Any:
    """torch's Softplus: ``log1p(exp(beta x)) / beta``, and ``x`` itself where ``beta x > threshold``."""
    bx = beta * x
    return ca.if_else(bx > threshold, x, ca.log1p(ca.exp(bx)) / beta)


def _sigmoid(x: Any) -> Any:
    return 1.0 / (1.0 + ca.exp(-x))


def _leaky(x: Any, slope: float = 0.01) -> Any:
    return ca.fmax(x, 0) + slope * ca.fmin(x, 0)


def _elu(x: Any, alpha: float = 1.0) -> Any:
    return ca.if_else(x > 0, x, alpha * ca.expm1(x))


#: Elementwise functions of one tensor, by the names torch and its tensors use.
UNARY: dict[str, Callable[[Any], Any]] = {
    "tanh": ca.tanh, "sigmoid": _sigmoid, "relu": lambda x: ca.fmax(x, 0), "exp": ca.exp, "log": ca.log,
    "log1p": ca.log1p, "sqrt": ca.sqrt, "abs": ca.fabs, "sin": ca.sin, "cos": ca.cos, "square": lambda x: x * x,
    "neg": lambda x: -x, "softplus": _softplus, "leaky_relu": _leaky, "elu": _elu,
    "silu": lambda x: x * _sigmoid(x), "softsign": lambda x: x / (1.0 + ca.fabs(x)),
}
#: The layers covered, by class name.
LAYERS = ("Linear", "Tanh", "ReLU", "Sigmoid", "Softplus", "LeakyReLU", "ELU", "SiLU", "Softsign", "Hardtanh",
          "Identity", "Flatten", "Dropout", "Sequential (traced through)")
#: The functions and methods covered, by name.
FUNCTIONS = tuple(sorted(set(UNARY) | {"add", "sub", "mul", "truediv", "pow", "matmul", "sum", "mean", "cat",
                                         "getitem", "linear", "unsqueeze", "reshape", "view", "flatten", "squeeze"}))


def from_torch(module: Any, dim: int, name: str = "torch_module", check_box: Any = None,
               check_points: int = 256, seed: int = 0) -> Any:
    """The ``casadi.Function`` ``R^dim -> R^m`` that ``module`` computes on a batch of one row.

    Args:
        module: a ``torch.nn.Module`` mapping ``(batch, dim)`` to ``(batch,)``, ``(batch, 1)``
            or ``(batch, m)``; it is not modified (a float64 copy is traced and checked).
        dim: the state dimension (the module declares none).
        name: the function's name.
        check_box: ``(lo, hi)`` in which the conversion is checked against the module (default
            ``[-1, 1]^dim``); check_points (256), seed (0): how many random points, drawn how.

    Raises:
        UnsupportedTorchError: a layer, function or method is not covered (named in the message).
        InvalidInputError: not a module, tracing failed, or the rebuilt function differs from
            the module at a checked point.
    """
    if not isinstance(module, torch.nn.Module):
        raise InvalidInputError(f"from_torch needs a torch.nn.Module; got {type(module).__name__}")
    if isinstance(dim, bool) or not isinstance(dim, (int, np.integer)) or dim < 1:
        raise DimensionError(f"from_torch needs the state dimension dim >= 1; got {dim!r}")
    if module.training and any(isinstance(m, torch.nn.Dropout) for m in module.modules()):
        raise InvalidInputError("from_torch: the module holds Dropout and is in training mode (random); call module.eval()")
    m64 = copy.deepcopy(module).to(torch.float64).eval()
    try:
        graph = torch.fx.symbolic_trace(m64)
    except Exception as exc:
        raise InvalidInputError(f"from_torch: torch.fx cannot trace {type(module).__name__} ({type(exc).__name__}: "
                                f"{exc}); data-dependent control flow is not covered") from exc
    with faithful_sx():
        x = ca.SX.sym("x", int(dim), 1)
        out = _Converter(graph, int(dim)).run(x.T)
        out = ca.SX(out) if not isinstance(out, ca.SX) else out
        fn = ca.Function(name, [x], [ca.reshape(out, out.numel(), 1)])
    _check(m64, fn, int(dim), check_box, check_points, seed)
    return fn


class _Converter:
    """One pass over the nodes of a traced module; each node's value is an SX (or DM) row
    ``(1, k)``, a Python number, or a constant tensor as a DM."""

    def __init__(self, graph: Any, dim: int) -> None:
        self.graph, self.dim = graph, dim
        self.modules = dict(graph.named_modules())
        self.values: dict[str, Any] = {}

    def run(self, x: Any) -> Any:
        for node in self.graph.graph.nodes:
            if node.op == "placeholder":
                self.values[node.name] = x
            elif node.op == "output":
                return self._arg(node.args[0])
            else:
                try:
                    self.values[node.name] = getattr(self, "_" + node.op)(node)
                except (RuntimeError, IndexError, TypeError) as exc:  # casadi's shape checks, mostly
                    raise DimensionError(f"from_torch: cannot rebuild node {node.name!r} ({node.op} {node.target}) on a "
                                         f"(1, {self.dim}) input: {str(exc).splitlines()[0][:200]}") from exc
        raise InvalidInputError("from_torch: the traced graph has no output")  # pragma: no cover

    def _arg(self, a: Any) -> Any:
        if isinstance(a, torch.fx.Node):
            return self.values[a.name]
        if isinstance(a, (tuple, list)):
            return type(a)(self._arg(b) for b in a)
        return a

    def _get_attr(self, node: Any) -> Any:
        obj = self.graph
        for part in node.target.split("."):
            obj = getattr(obj, part)
        return _constant(obj)

    def _call_module(self, node: Any) -> Any:
        mod = self.modules[node.target]
        x = self._arg(node.args[0])
        kind = type(mod).__name__
        if isinstance(mod, torch.nn.Linear):
            y = ca.mtimes(x, ca.DM(mod.weight.detach().numpy().T))
            return y + _constant(mod.bias) if mod.bias is not None else y
        simple = {"Tanh": ca.tanh, "ReLU": UNARY["relu"], "Sigmoid": _sigmoid, "SiLU": UNARY["silu"],
                  "Softsign": UNARY["softsign"], "Identity": lambda v: v, "Flatten": lambda v: v, "Dropout": lambda v: v}
        if kind in simple and type(mod).__module__.startswith("torch.nn"):
            return simple[kind](x)
        if isinstance(mod, torch.nn.Softplus):
            return _softplus(x, float(mod.beta), float(mod.threshold))
        if isinstance(mod, torch.nn.LeakyReLU):
            return _leaky(x, float(mod.negative_slope))
        if isinstance(mod, torch.nn.ELU):
            return _elu(x, float(mod.alpha))
        if isinstance(mod, torch.nn.Hardtanh):
            return ca.fmin(ca.fmax(x, float(mod.min_val)), float(mod.max_val))
        raise UnsupportedTorchError(f"from_torch: layer {node.target!r} ({type(mod).__module__}.{kind}) is not covered; "
                                    f"covered layers: {', '.join(LAYERS)}")

    def _call_function(self, node: Any) -> Any:
        fname = getattr(node.target, "__name__", str(node.target))
        return self._apply(fname, [self._arg(a) for a in node.args], {k: self._arg(v) for k, v in node.kwargs.items()},
                           f"function {getattr(node.target, '__module__', '')}.{fname}")

    def _call_method(self, node: Any) -> Any:
        args = [self._arg(a) for a in node.args]
        return self._apply(node.target, args, {k: self._arg(v) for k, v in node.kwargs.items()}, f"method .{node.target}()")

    def _apply(self, fname: str, args: list, kwargs: dict, what: str) -> Any:
        fname = fname[:-1] if fname.endswith("_") and not fname.startswith("_") else fname  # in-place methods (add_)
        if fname in BINARY:
            return BINARY[fname](args[0], args[1])
        if fname in UNARY and len(args) >= 1:
            return _unary(fname, args, kwargs)
        if fname in ("sum", "mean"):
            return _reduce(fname, args, kwargs, what)
        if fname == "cat":
            _feature_axis(kwargs.get("dim", args[1] if len(args) > 1 else 0), what)
            return ca.horzcat(*args[0])
        if fname == "getitem":
            return _columns(args[0], args[1], what)
        if fname == "linear":
            w, b = args[1], args[2] if len(args) > 2 else kwargs.get("bias")
            y = ca.mtimes(args[0], w.T)
            return y if b is None else y + b
        if fname in ("unsqueeze", "reshape", "view", "flatten", "squeeze") and _numel(args[0]) == 1:
            return args[0]
        raise UnsupportedTorchError(f"from_torch: {what} (args {[type(a).__name__ for a in args]}) is not covered; "
                                    f"covered functions and methods: {', '.join(FUNCTIONS)}; layers: {', '.join(LAYERS)}")


def _numel(v: Any) -> int:
    return int(v.numel()) if hasattr(v, "numel") and not isinstance(v, torch.Tensor) else 1


def _times(a: Any, b: Any) -> Any:
    if isinstance(a, (int, float)) or isinstance(b, (int, float)):
        return a * b
    return ca.times(a, b)


def _power(a: Any, p: Any) -> Any:
    if not isinstance(p, (int, float)):
        raise UnsupportedTorchError("from_torch: pow needs a constant exponent (a Python number)")
    return a * a if p == 2 else ca.power(a, p)


def _divide(a: Any, b: Any) -> Any:
    if isinstance(b, (int, float)) or isinstance(a, (int, float)):
        return a / b
    return ca.rdivide(a, b)


#: Binary operations (operator names and torch names).
BINARY: dict[str, Callable[[Any, Any], Any]] = {
    "add": lambda a, b: a + b, "sub": lambda a, b: a - b, "mul": _times, "truediv": _divide, "div": _divide,
    "pow": _power, "matmul": lambda a, b: ca.mtimes(a, b),
}


def _unary(fname: str, args: list, kwargs: dict) -> Any:
    f = UNARY[fname]
    extra = [a for a in args[1:]] + [v for k, v in kwargs.items() if k in ("beta", "threshold", "negative_slope", "alpha")]
    return f(args[0], *[float(e) for e in extra]) if extra else f(args[0])


def _feature_axis(dim: Any, what: str) -> None:
    if dim not in (-1, 1):
        raise UnsupportedTorchError(f"from_torch: {what} over dim={dim!r} is not covered (only the feature axis, -1 or 1)")


def _reduce(fname: str, args: list, kwargs: dict, what: str) -> Any:
    dim = kwargs.get("dim", args[1] if len(args) > 1 else None)
    if isinstance(dim, (tuple, list)) and len(dim) == 1:
        dim = dim[0]
    _feature_axis(dim, what)
    s = ca.sum2(args[0])
    return s / args[0].shape[1] if fname == "mean" else s


def _columns(v: Any, index: Any, what: str) -> Any:
    """``v[:, i]``, ``v[:, a:b]`` or ``v[..., i]`` of a ``(1, k)`` row."""
    if not (isinstance(index, tuple) and len(index) == 2 and (index[0] == slice(None) or index[0] is Ellipsis)):
        raise UnsupportedTorchError(f"from_torch: indexing with {index!r} is not covered (only x[:, i] and x[:, a:b])")
    col = index[1]
    if isinstance(col, int):
        return v[0, col]
    if isinstance(col, slice):
        return v[0, range(v.shape[1])[col]]
    raise UnsupportedTorchError(f"from_torch: {what} with column index {col!r} is not covered")


def _constant(t: Any) -> Any:
    """A parameter or buffer as a float64 DM: 0-d as a number, 1-d as a row ``(1, k)``."""
    a = t.detach().to(torch.float64).numpy() if isinstance(t, torch.Tensor) else np.asarray(t, dtype=float)
    if a.ndim == 0:
        return float(a)
    if a.ndim == 1:
        return ca.DM(a[None, :])
    if a.ndim == 2:
        return ca.DM(a)
    raise UnsupportedTorchError(f"from_torch: a constant tensor of shape {a.shape} is not covered (at most 2-D)")


def _check(m64: Any, fn: Any, dim: int, check_box: Any, n: int, seed: int) -> None:
    """Refuse the conversion where it differs from the module at random points of the box."""
    X = sample_box(dim, check_box, n, seed)
    with torch.no_grad():
        ref = m64(torch.as_tensor(X)).reshape(X.shape[0], -1).numpy()
    got = np.array(fn.map(X.shape[0])(X.T)).T
    if ref.shape != got.shape:
        raise InvalidInputError(f"from_torch: the module's output has {ref.shape[1]} entries per row, the rebuilt "
                                f"function {got.shape[1]}; expected (batch,), (batch, 1) or (batch, m)")
    i = first_mismatch(ref, got, RTOL)
    if i is not None:
        raise InvalidInputError(f"from_torch: the rebuilt function differs from the module at x = {X[i].tolist()}: "
                                f"module {ref[i].tolist()}, CasADi {got[i].tolist()}")
