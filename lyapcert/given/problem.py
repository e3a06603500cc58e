"""A given system ``x' = f(x)`` on a box, resolved once from what the user hands over.

:func:`given_problem` accepts the field three ways and turns each into the same
:class:`GivenProblem`:

* a ``casadi.Function`` ``R^n -> R^n`` (one input ``(n, 1)``, one output ``(n, 1)``): the proof
  uses it as it is; the simulation evaluates it through ``Function.map``;
* a torch callable (an ``nn.Module`` or a plain function of a ``(batch, n)`` float64 tensor
  returning ``(batch, n)``): the proof uses :func:`~lyapcert.verify.from_torch` of it (checked
  against the callable on the box), the simulation calls it in float64;
* a system name of the registry :mod:`lyapcert.given.systems` (``systems.get(name)``: its
  ``field_casadi``, ``field_torch``, ``domain``, ``dim``); the domain defaults to the system's.

Refused in one line each, before any work: a box that is not ``(lo, hi)`` of the field's
dimension, a box that does not hold the equilibrium ``0`` strictly inside, a field that is not
at rest at ``0`` (``|f(0)|_inf > ZERO_TOL``; a certificate of the target needs it), a field
that is NaN or infinite at a sampled point of the box (a grid of ``CHECK_POINTS`` points and
the box's corners), and a torch callable whose output is not ``(batch, n)``.

The field's CasADi function is tagged with the SHA-256 of its serialisation
(:func:`~lyapcert.verify.core.report_base.tag_source`), so that a sublevel report about an
energy and this field is bound to both (:func:`~lyapcert.verify.core.report_base.binding`).
"""

from __future__ import annotations

import dataclasses
import importlib
from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np
import torch

from ..errors import DimensionError, InvalidInputError, UnknownNameError
from ..verify import from_torch
from ..verify.core.report_base import tag_source

#: ``|f(0)|_inf`` above this refuses the field (the target must be an equilibrium).
ZERO_TOL = 1e-12
#: Points of the box at which the field must be finite (plus the corners).
CHECK_POINTS = 4096
#: Points per ``casadi.Function.map`` call of the simulation.
CHUNK = 20000


@dataclasses.dataclass
class GivenProblem:
    """The field and its box, checked: ``field_casadi`` (tagged with its hash, for the proof),
    ``field_np`` (a float64 ``(N, n) -> (N, n)`` evaluator, for the simulation), ``lo``/``hi``,
    ``dim``, ``name`` (the system's, or how it was given), ``source`` (``"casadi"``,
    ``"torch"`` or ``"name"``) and ``jacobian`` (``df/dx`` at 0, for the linearisation)."""

    field_casadi: Any
    field_np: Callable[[np.ndarray], np.ndarray]
    lo: np.ndarray
    hi: np.ndarray
    dim: int
    name: str
    source: str
    jacobian: np.ndarray

    @property
    def domain(self) -> tuple[list[float], list[float]]:
        return self.lo.tolist(), self.hi.tolist()


def system(name: str) -> Any:
    """``lyapcert.given.systems.get(name)`` (the registry of the peer systems)."""
    try:
        systems = importlib.import_module("lyapcert.given.systems")
    except ImportError as exc:  # pragma: no cover - the registry ships with the package
        raise UnknownNameError(f"no system registry to look {name!r} up in ({exc})") from None
    return systems.get(name)


def given_problem(field: Any, domain: Any = None) -> GivenProblem:
    """Resolve ``field`` (a ``casadi.Function``, a torch callable or a system name) and its box
    ``domain = (lo, hi)`` (default: the named system's) into a checked :class:`GivenProblem`."""
    if isinstance(field, str):
        sysobj = system(field)
        dom = sysobj.domain if domain is None else domain
        lo, hi = _box(dom, int(sysobj.dim))
        fc = sysobj.field_casadi
        _casadi_dim(fc, int(sysobj.dim))
        fnp = getattr(sysobj, "field_numpy", None) or _torch_np(sysobj.field_torch, lo.size)
        prob = _finish(fc, fnp, lo, hi, field, "name")
    elif isinstance(field, ca.Function):
        n = _casadi_dim(field, None)
        lo, hi = _box(domain, n)
        prob = _finish(field, _casadi_np(field), lo, hi, field.name(), "casadi")
    elif callable(field):
        if domain is None:
            raise InvalidInputError(
                "a torch field needs its box: fit_certificate(f, domain=(lo, hi)); its dimension comes from the box"
            )
        lo, hi = _box(domain, None)
        fnp = _torch_np(field, lo.size)
        _output_shape(fnp, lo, hi)
        module = field if isinstance(field, torch.nn.Module) else _Wrapped(field)
        fc = from_torch(module, lo.size, name="f", check_box=(lo, hi), check_points=512)
        prob = _finish(fc, fnp, lo, hi, getattr(field, "__name__", type(field).__name__), "torch")
    else:
        raise InvalidInputError(
            f"the field must be a casadi.Function, a torch callable or a system name; got {type(field).__name__}"
        )
    return prob


class _Wrapped(torch.nn.Module):
    """A plain torch function as a module, so that :func:`from_torch` can trace it."""

    def __init__(self, fn: Callable[[torch.Tensor], torch.Tensor]) -> None:
        super().__init__()
        self.fn = fn

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.fn(x)


def _box(domain: Any, n: int | None) -> tuple[np.ndarray, np.ndarray]:
    if domain is None:
        raise InvalidInputError("the box is missing: give domain=(lo, hi) with lo < 0 < hi in every coordinate")
    try:
        lo, hi = (np.asarray(v, dtype=np.float64).reshape(-1) for v in domain)
    except (TypeError, ValueError):
        raise InvalidInputError(f"the domain must be (lo, hi), two vectors; got {domain!r}") from None
    if lo.size != hi.size or (n is not None and lo.size != n):
        raise DimensionError(
            f"the box has lo of {lo.size} and hi of {hi.size} coordinates, the field {n if n else lo.size}; "
            "give lo and hi of the field's dimension"
        )
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise InvalidInputError(f"the box must be finite; got lo = {lo.tolist()}, hi = {hi.tolist()}")
    if not np.all((lo < 0) & (hi > 0)):
        k = int(np.flatnonzero(~((lo < 0) & (hi > 0)))[0])
        raise InvalidInputError(
            f"the box must hold the equilibrium 0 strictly inside; coordinate {k} spans [{lo[k]:g}, {hi[k]:g}]: "
            "shift the state so that the equilibrium is at 0, or widen the box"
        )
    return lo, hi


def _casadi_dim(fn: ca.Function, n: int | None) -> int:
    shape_in, shape_out = fn.size_in(0) if fn.n_in() else (0, 0), fn.size_out(0) if fn.n_out() else (0, 0)
    m = shape_in[0] * shape_in[1]
    if fn.n_in() != 1 or fn.n_out() != 1 or 1 not in shape_in or shape_out[0] * shape_out[1] != m:
        raise DimensionError(
            f"the field {fn.name()!r} must map one (n, 1) input to one (n, 1) output; got {fn.n_in()} inputs "
            f"{shape_in} and {fn.n_out()} outputs {shape_out}"
        )
    if n is not None and m != n:
        raise DimensionError(f"the field {fn.name()!r} has dimension {m}, the system declares {n}")
    return int(m)


def _casadi_np(fn: ca.Function) -> Callable[[np.ndarray], np.ndarray]:
    maps: dict[int, ca.Function] = {}

    def evaluate(X: np.ndarray) -> np.ndarray:
        out = np.empty_like(X)
        for s in range(0, len(X), CHUNK):
            block = X[s : s + CHUNK]
            if len(block) not in maps:
                maps[len(block)] = fn.map(len(block))
            out[s : s + CHUNK] = np.asarray(maps[len(block)](block.T)).T
        return out

    return evaluate


def _torch_np(fn: Callable[[torch.Tensor], torch.Tensor], n: int) -> Callable[[np.ndarray], np.ndarray]:
    def evaluate(X: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            out = fn(torch.as_tensor(X, dtype=torch.float64))
        return np.asarray(out.detach().cpu().numpy(), dtype=np.float64).reshape(len(X), n)

    return evaluate


def _output_shape(fnp: Callable[[np.ndarray], np.ndarray], lo: np.ndarray, hi: np.ndarray) -> None:
    try:
        fnp(np.stack([lo, hi]) * 0.5)
    except (ValueError, RuntimeError, TypeError, IndexError) as exc:
        raise DimensionError(
            f"the torch field must map a (batch, {lo.size}) float64 tensor to (batch, {lo.size}); calling it on "
            f"two points of the box failed: {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
        ) from None


def _finish(
    fc: ca.Function, fnp: Callable[[np.ndarray], np.ndarray], lo: np.ndarray, hi: np.ndarray, name: str, source: str
) -> GivenProblem:
    n = lo.size
    f0 = np.asarray(fc(np.zeros(n)), dtype=np.float64).ravel()
    if not np.all(np.isfinite(f0)) or np.max(np.abs(f0)) > ZERO_TOL:
        raise InvalidInputError(
            f"the field is not at rest at the target 0: f(0) = {np.array2string(f0, precision=6)}, expected 0 "
            f"(|f(0)| <= {ZERO_TOL:g}); shift the state so that the equilibrium is at 0"
        )
    rng = np.random.default_rng(0)
    corners = np.array(np.meshgrid(*zip(lo, hi, strict=True))).reshape(n, -1).T
    X = np.concatenate([rng.uniform(lo, hi, (CHECK_POINTS, n)), corners])
    Fx = fnp(X)
    bad = ~np.all(np.isfinite(Fx), axis=1)
    if bad.any():
        p = X[np.flatnonzero(bad)[0]]
        raise InvalidInputError(
            f"the field is not finite at x = {np.array2string(p, precision=6)} in the box (f = "
            f"{np.array2string(Fx[np.flatnonzero(bad)[0]], precision=6)}); give a field finite on the box, "
            "or a smaller box"
        )
    x = ca.SX.sym("x", n)
    J = np.asarray(ca.Function("J", [x], [ca.jacobian(fc(x), x)])(np.zeros(n)), dtype=np.float64)
    tag_source(fc, fc.serialize().encode("utf-8"), "the field's CasADi serialisation")
    return GivenProblem(fc, fnp, lo, hi, n, name, source, J)
