"""``from_torch(module, dim)``: a plain ``torch.nn.Module`` as a CasADi function, for the verifiers.

The peers' certificates (LyZNet, fossil, alpha-beta-CROWN) are torch networks. This converter
traces the module with ``torch.fx`` and rebuilds its graph as an SX expression of one
input ``x`` (a batch of one row, ``(1, dim)``), with the weights as the float64 numbers they
are, under :func:`~lyapcert.verify.core.problem.faithful_sx` (no on-the-fly simplification). The
result is a ``casadi.Function`` ``R^dim -> R^m`` (``m = 1``: an energy ``V``; ``m = dim``: a field
``f``) that :func:`~lyapcert.verify.certify` and :func:`~lyapcert.verify.largest_sublevel`
accept. Covered, as far as they act on the feature axis of a ``(batch, features)`` tensor:

* layers (:data:`LAYERS`, by exact class): ``Linear``, ``Tanh``, ``ReLU``, ``Sigmoid``,
  ``Softplus`` (with its ``beta`` and ``threshold``, as torch computes it), ``LeakyReLU``,
  ``ELU``, ``SiLU``, ``Softsign``, ``Hardtanh`` (and ``ReLU6``), ``Identity``, ``Flatten`` (its
  default dims), ``Dropout`` in eval mode, and ``Sequential`` or any module whose ``forward``
  traces into these; each constructor argument is read or refused (:data:`LAYER_ARGUMENTS`);
* functions and methods (:mod:`.from_torch_ops`, matched by identity, never by name): ``+ - *
  / **`` (constant exponents), ``@`` with a constant matrix, ``add sub`` (with ``alpha``),
  ``mul div`` (no ``rounding_mode``), ``tanh sigmoid relu exp log log1p sqrt abs sin cos square
  neg clamp``, ``sum`` and ``mean`` over the last axis, ``cat`` on the last axis, column
  indexing ``x[:, i]`` and ``x[:, a:b]``, and ``torch.nn.functional``'s ``linear relu softplus
  tanh sigmoid silu softsign leaky_relu elu hardtanh``; every argument bound to its name by
  torch's own signature and read or refused by name;
* in-place forms (``x.add_(y)``, ``inplace=True``) only where nothing reads the mutated
  tensor (or a tensor it is a view of) afterwards;
* constants: parameters and buffers (``get_attr``) and Python numbers.

Anything else raises :class:`~lyapcert.errors.UnsupportedTorchError` naming the node (its
module path and type, or the function or method, and the argument) and listing what is
covered. The rebuilt function is compared with the module itself (a float64 copy) at
``check_points`` random points of ``check_box`` and refused when they differ (:data:`RTOL`);
that comparison is a sample (:mod:`.conversion_check`), the op-by-op reading is the argument.
"""

from __future__ import annotations

import copy
import operator
from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np
import torch

from ...errors import DimensionError, InvalidInputError, UnsupportedTorchError
from ..core.conversion_check import attach_recheck, first_mismatch, sample_box
from ..core.problem import faithful_sx
from ..core.report_base import tag_source
from .torch_ops import (
    FUNCTIONS,
    METHODS,
    OPERATORS,
    UNARY,
    apply,
    bind,
    clamp,
    elu,
    leaky_relu,
    sigmoid,
    softplus,
)

#: Relative tolerance of the check against the module: ``|module - twin| <= RTOL (|twin| + scale)``.
RTOL = 1e-9
#: The layers covered, by exact class, with what is done with each constructor argument
#: (``None``: read or irrelevant to the value; a value: only that one is covered).
LAYER_ARGUMENTS: dict[type, dict[str, Any]] = {
    torch.nn.Linear: {},
    torch.nn.modules.linear.NonDynamicallyQuantizableLinear: {},
    torch.nn.Tanh: {},
    torch.nn.ReLU: {},
    torch.nn.Sigmoid: {},
    torch.nn.Softplus: {},
    torch.nn.LeakyReLU: {},
    torch.nn.ELU: {},
    torch.nn.SiLU: {},
    torch.nn.Softsign: {},
    torch.nn.Hardtanh: {},
    torch.nn.ReLU6: {},
    torch.nn.Identity: {},
    torch.nn.Flatten: {"start_dim": 1, "end_dim": -1},
    torch.nn.Dropout: {},
}
LAYERS = tuple(sorted({t.__name__ for t in LAYER_ARGUMENTS} - {"NonDynamicallyQuantizableLinear"})) + (
    "Sequential (traced through)",
)
#: The functions and methods covered, by name.
FUNCTION_NAMES = tuple(
    sorted(
        set(FUNCTIONS.values())
        | {op for op, _ in OPERATORS.values()}
        | set(METHODS)
        | {"getitem", "unsqueeze", "reshape", "view", "flatten", "squeeze"}
    )
)
_SHAPES = ("unsqueeze", "reshape", "view", "flatten", "squeeze")
_VIEWS = ("getitem", *_SHAPES, "Identity", "Flatten", "Dropout")


def from_torch(
    module: Any, dim: int, name: str = "torch_module", check_box: Any = None, check_points: int = 256, seed: int = 0
) -> Any:
    """The ``casadi.Function`` ``R^dim -> R^m`` that ``module`` computes on a batch of one row.

    Args:
        module: a ``torch.nn.Module`` mapping ``(batch, dim)`` to ``(batch,)``, ``(batch, 1)``
            or ``(batch, m)``; it is not modified (a float64 copy is traced and checked).
        dim: the state dimension (the module declares none).
        name: the function's name.
        check_box: ``(lo, hi)`` in which the conversion is checked against the module (default
            ``[-1, 1]^dim``; pass the box you will certify on); check_points (256), seed (0):
            how many random points, drawn how.

    Raises:
        UnsupportedTorchError: a layer, function, method or argument value is not covered
            (named in the message).
        InvalidInputError: not a module, tracing failed, or the rebuilt function differs from
            the module at a checked point.
    """
    if not isinstance(module, torch.nn.Module):
        raise InvalidInputError(f"from_torch needs a torch.nn.Module; got {type(module).__name__}")
    if isinstance(dim, bool) or not isinstance(dim, (int, np.integer)) or dim < 1:
        raise DimensionError(f"from_torch needs the state dimension dim >= 1; got {dim!r}")
    if module.training and any(isinstance(m, torch.nn.Dropout) for m in module.modules()):
        raise InvalidInputError(
            "from_torch: the module holds Dropout and is in training mode (random); call module.eval()"
        )
    m64 = copy.deepcopy(module).to(torch.float64).eval()
    try:
        graph = torch.fx.symbolic_trace(m64)
    except Exception as exc:
        raise InvalidInputError(
            f"from_torch: torch.fx cannot trace {type(module).__name__} ({type(exc).__name__}: "
            f"{exc}); data-dependent control flow is not covered"
        ) from exc
    with faithful_sx():
        x = ca.SX.sym("x", int(dim), 1)
        out = _Converter(graph, int(dim)).run(x.T)
        out = ca.SX(out) if not isinstance(out, ca.SX) else out
        fn = ca.Function(name, [x], [ca.reshape(out, out.numel(), 1)])

    def check(box: Any, n: int = check_points, seed: int = seed) -> None:
        _check(m64, fn, int(dim), box, n, seed)

    check(check_box)
    return tag_source(
        attach_recheck(fn, check),
        module_bytes(module, graph, int(dim)),
        "the torch module's weights and code (state_dict, class, traced graph)",
    )


def module_bytes(module: Any, graph: Any, dim: int) -> bytes:
    """A canonical serialisation of what ``module`` computes, for binding the reports about its
    conversion (:func:`~lyapcert.verify.core.report_base.tag_source`): the class's qualified name,
    ``dim``, the module's ``repr`` (layer arguments such as a Softplus ``beta``), the traced
    graph's code (the calls, their keyword arguments and Python constants) and every entry of
    the ``state_dict`` as name, dtype, shape and raw little-endian bytes, in sorted order."""
    cls = type(module)
    parts = [
        f"lyapcert-torch-module/1;{cls.__module__}.{cls.__qualname__};dim={dim}".encode(),
        repr(module).encode(),
        graph.code.encode(),
    ]
    for name, t in sorted(module.state_dict().items()):
        a = t.detach().cpu().contiguous().numpy()
        parts.append(f"{name}:{a.dtype.str}:{a.shape}".encode())
        parts.append(a.astype(a.dtype.newbyteorder("<"), copy=False).tobytes())
    return b"".join(len(p).to_bytes(8, "little") + p for p in parts)


class _Converter:
    """One pass over the nodes of a traced module; each node's value is an SX (or DM) row
    ``(1, k)``, a Python number, or a constant tensor as a DM."""

    def __init__(self, graph: Any, dim: int) -> None:
        self.graph, self.dim = graph, dim
        self.modules = dict(graph.named_modules())
        self.values: dict[str, Any] = {}
        self.order = {node: k for k, node in enumerate(graph.graph.nodes)}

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
                    raise DimensionError(
                        f"from_torch: cannot rebuild node {node.name!r} ({node.op} {node.target}) on a "
                        f"(1, {self.dim}) input: {str(exc).splitlines()[0][:200]}"
                    ) from exc
        raise InvalidInputError("from_torch: the traced graph has no output")  # pragma: no cover

    def _arg(self, a: Any) -> Any:
        if isinstance(a, torch.fx.Node):
            return self.values[a.name]
        if isinstance(a, (tuple, list)):
            return type(a)(self._arg(b) for b in a)
        return a

    def _mutates(self, node: Any, what: str) -> None:
        """An in-place op on ``node.args[0]``: refused if that tensor, or one it is a view or
        alias of, is read after ``node`` (the rebuilt graph would read the value before the
        mutation), or if it is a parameter or buffer (mutated at every call)."""
        target = node.args[0] if node.args else None
        while isinstance(target, torch.fx.Node):
            later = [u for u in target.users if u is not node and self.order[u] > self.order[node]]
            if later or target.op == "get_attr":
                by = f"read afterwards by {later[0].name!r}" if later else "a parameter or buffer"
                raise UnsupportedTorchError(
                    f"from_torch: {what} mutates {target.name!r}, {by}; in-place ops are "
                    f"covered only on tensors nothing reads later"
                )
            target = target.args[0] if self._aliases(target) and target.args else None

    def _aliases(self, node: Any) -> bool:
        """Whether ``node``'s value may share memory with its first argument (a view, an
        in-place op's result, a pass-through layer)."""
        if node.op == "call_module":
            mod = self.modules[node.target]
            return type(mod).__name__ in _VIEWS or bool(getattr(mod, "inplace", False))
        if node.op not in ("call_function", "call_method"):
            return False
        name = getattr(node.target, "__name__", str(node.target))
        return name in _VIEWS or name.endswith("_") or bool(node.kwargs.get("inplace"))

    def _get_attr(self, node: Any) -> Any:
        obj = self.graph
        for part in node.target.split("."):
            obj = getattr(obj, part)
        return _constant(obj)

    def _call_module(self, node: Any) -> Any:
        mod = self.modules[node.target]
        x, kind = self._arg(node.args[0]), type(mod)
        what = f"layer {node.target!r} ({kind.__module__}.{kind.__name__})"
        if kind not in LAYER_ARGUMENTS or len(node.args) != 1 or node.kwargs:
            raise UnsupportedTorchError(f"from_torch: {what} is not covered; covered layers: {', '.join(LAYERS)}")
        for attr, only in LAYER_ARGUMENTS[kind].items():
            if getattr(mod, attr) != only:
                raise UnsupportedTorchError(
                    f"from_torch: {what} with {attr}={getattr(mod, attr)!r} is not covered (only {only!r})"
                )
        if getattr(mod, "inplace", False):
            self._mutates(node, what)
        if isinstance(mod, torch.nn.Linear):
            y = ca.mtimes(x, ca.DM(mod.weight.detach().numpy().T))
            return y + _constant(mod.bias) if mod.bias is not None else y
        simple: dict[str, Callable[[Any], Any]] = {
            "Tanh": ca.tanh,
            "ReLU": UNARY["relu"],
            "Sigmoid": sigmoid,
            "SiLU": UNARY["silu"],
            "Softsign": UNARY["softsign"],
            "Identity": lambda v: v,
            "Flatten": lambda v: v,
            "Dropout": lambda v: v,
        }
        if kind.__name__ in simple:
            return simple[kind.__name__](x)
        if isinstance(mod, torch.nn.Softplus):
            return softplus(x, float(mod.beta), float(mod.threshold))
        if isinstance(mod, torch.nn.LeakyReLU):
            return leaky_relu(x, float(mod.negative_slope))
        if isinstance(mod, torch.nn.ELU):
            return elu(x, float(mod.alpha))
        return clamp(x, float(mod.min_val), float(mod.max_val))  # Hardtanh, ReLU6

    def _call_function(self, node: Any) -> Any:
        target = node.target
        fname = getattr(target, "__name__", str(target))
        what = f"function {getattr(target, '__module__', None) or ''}.{fname}".replace("None.", "")
        args, kwargs = [self._arg(a) for a in node.args], {k: self._arg(v) for k, v in node.kwargs.items()}
        if target is operator.getitem:
            return _columns(args[0], args[1], what)
        if target not in FUNCTIONS and target not in OPERATORS:
            raise UnsupportedTorchError(
                f"from_torch: {what} is not covered; covered functions and methods: "
                f"{', '.join(FUNCTION_NAMES)}; layers: {', '.join(LAYERS)}"
            )
        op, bound = bind(target, args, kwargs, what)
        if bound.get("inplace"):
            self._mutates(node, what)
        return apply(op, bound, what)

    def _call_method(self, node: Any) -> Any:
        args, kwargs = [self._arg(a) for a in node.args], {k: self._arg(v) for k, v in node.kwargs.items()}
        name, what = node.target, f"method .{node.target}()"
        in_place = name.endswith("_") and not name.startswith("_")
        base = name[:-1] if in_place else name
        if (
            base in _SHAPES
            and not in_place
            and _numel(args[0]) == 1
            and not any(isinstance(a, torch.dtype) for a in args)
        ):
            return args[0]
        if base not in METHODS:
            raise UnsupportedTorchError(
                f"from_torch: {what} (args {[type(a).__name__ for a in args]}) is not covered; "
                f"covered functions and methods: {', '.join(FUNCTION_NAMES)}"
            )
        if in_place:
            self._mutates(node, what)
        op, bound = bind(base, args, kwargs, what)
        return apply(op, bound, what)


def _numel(v: Any) -> int:
    return int(v.numel()) if hasattr(v, "numel") and not isinstance(v, torch.Tensor) else 1


def _columns(v: Any, index: Any, what: str) -> Any:
    """``v[:, i]``, ``v[:, a:b]`` or ``v[..., i]`` of a ``(1, k)`` row."""
    if not (isinstance(index, tuple) and len(index) == 2 and (index[0] == slice(None) or index[0] is Ellipsis)):
        raise UnsupportedTorchError(f"from_torch: indexing with {index!r} is not covered (only x[:, i] and x[:, a:b])")
    col, k = index[1], v.shape[1]
    if isinstance(col, int) and not isinstance(col, bool):
        if not -k <= col < k:
            raise UnsupportedTorchError(f"from_torch: {what}: column {col} out of range for {k} columns")
        return v[0, col % k]
    if isinstance(col, slice) and all(
        s is None or (isinstance(s, int) and not isinstance(s, bool)) for s in (col.start, col.stop, col.step)
    ):
        cols = list(range(k))[col]
        if not cols:
            raise UnsupportedTorchError(f"from_torch: {what}: the slice {col} keeps no column")
        return v[0, cols]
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
    try:
        with torch.no_grad():
            ref = m64(torch.as_tensor(X)).reshape(X.shape[0], -1).numpy()
    except RuntimeError as exc:
        raise InvalidInputError(
            f"from_torch: the module fails on a ({X.shape[0]}, {dim}) batch: {str(exc).splitlines()[0][:200]}"
        ) from exc
    got = np.array(fn.map(X.shape[0])(X.T)).T
    if ref.shape != got.shape:
        raise InvalidInputError(
            f"from_torch: the module's output has {ref.shape[1]} entries per row, the rebuilt "
            f"function {got.shape[1]}; expected (batch,), (batch, 1) or (batch, m)"
        )
    i = first_mismatch(ref, got, RTOL)
    if i is not None:
        raise InvalidInputError(
            f"from_torch: the rebuilt function differs from the module at x = {X[i].tolist()}: "
            f"module {ref[i].tolist()}, CasADi {got[i].tolist()}"
        )
