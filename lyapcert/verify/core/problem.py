"""Normalise what the user gives to :func:`lyapcert.verify.audit` into one problem.

Inputs may be lyapcert torch objects (an :class:`~lyapcert.energies.Energy`, including a
user's subclass, and a :class:`~lyapcert.dynamics.StableDynamics`), any object with a
``to_casadi(x)`` method, or plain ``casadi.Function`` objects (``R^n -> R`` for the energy,
``R^n -> R^n`` for the field). Everything is rebuilt as CasADi SX expressions of one column
symbol ``x`` of shape ``(n, 1)``::

    V(x),  gradV = casadi.gradient(V, x),  f(x),  Vdot = gradV . f

Three evaluators come out of a :class:`Problem`:

* :meth:`Problem.grid_terms` -- batched float64 evaluation of ``V, gradV, f, Vdot`` for the
  grid stage, with torch (``model.terms``) when the inputs are lyapcert torch models, else a
  ``casadi.Function.map(N, 'thread', 2)`` of the SX expressions (``benchmarks/bench_verify.py``
  compares the two);
* the SX expressions themselves, from which the local stage builds its IPOPT problems;
* :meth:`Problem.recheck` -- the *original* model in float64 (torch for lyapcert objects, the
  user's ``casadi.Function`` or ``to_casadi`` otherwise), used on every reported point.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import casadi as ca
import numpy as np
import torch

from ...dynamics import FIELD_OPTIONS, GUARD_MODES, RADIUS_SQ_FLOOR, StableDynamics
from ...energies import Energy
from ...energies.base import numpy_weights
from ...errors import DimensionError, InvalidInputError, LyapcertError
from ..interval.graph import faithful_sx  # re-exported: every verifier builds its graphs under it

#: Points per batch of the CasADi grid evaluator (``Function.map``).
CASADI_CHUNK = 2000
#: Points per batch of the torch grid evaluator.
TORCH_CHUNK = 20000


@dataclasses.dataclass(frozen=True)
class Guard:
    """The guard ``G`` of a StableDynamics field (Eq. 5 divides by ``max(|gradV|^2, G)``).

    ``mode``: ``"absolute"`` (``G = value``) or ``"relative"`` (``G = value V^2 / |x|^2``,
    ``value = gamma``); see :mod:`lyapcert.dynamics`. The guarantee ``Vdot <= -rho`` holds
    where ``|gradV|^2 >= G``. Both are checked when a guard is made (a mode other than these
    two, a value that is not a finite number ``> 0``, a ``gamma > 1`` raise), so that every
    branch on ``mode`` below is exhaustive: the certifier can never read a misspelt mode as
    the other one, whatever the field does with it.
    """

    mode: str
    value: float

    def __post_init__(self) -> None:
        FIELD_OPTIONS["guard_mode"](self.mode)
        FIELD_OPTIONS["gamma" if self.mode == "relative" else "guard"](self.value)

    @classmethod
    def of(cls, field: Any) -> Guard | None:
        """The guard of a StableDynamics-like field (read through its validated options), or
        ``None`` for a field with neither ``guard_mode`` nor ``guard``.

        Raises:
            UnknownNameError: ``guard_mode`` is not ``"relative"`` or ``"absolute"``.
            InvalidInputError: the guard's value (``gamma`` or ``guard``) is not a finite number
                ``> 0`` (``gamma``: in ``(0, 1]``).
        """
        if not (hasattr(field, "guard_mode") or hasattr(field, "guard")):
            return None
        mode = getattr(field, "guard_mode", "absolute")
        key = "gamma" if mode == "relative" else "guard"
        value: Any = getattr(field, key, None)  # whatever the field holds: checked below
        if mode in GUARD_MODES and isinstance(value, (int, float)) and not isinstance(value, bool):
            try:
                return cls(mode, float(value))
            except LyapcertError as exc:
                raise type(exc)(f"the field's {exc}; set a valid {key} on it (or refit)") from None
        return cls(mode, value)  # raises, naming what is wrong

    def term(self, X: np.ndarray, V: np.ndarray) -> np.ndarray:
        """``G`` at the rows of ``X`` given ``V`` there (numpy, float64)."""
        if self.mode == "absolute":
            return np.full(np.shape(V), self.value)
        q = np.asarray(V) / np.sqrt(np.maximum(np.einsum("ij,ij->i", X, X), RADIUS_SQ_FLOOR))
        return self.value * q * q

    def describe(self) -> str:
        if self.mode == "absolute":
            return f"guard = {self.value:g}"
        return f"G = gamma V^2 / |x|^2, gamma = {self.value:g}"


def _is_casadi_function(obj: Any) -> bool:
    return isinstance(obj, ca.Function)


def _is_torch_energy(obj: Any) -> bool:
    return isinstance(obj, Energy)


def _is_stable_dynamics(obj: Any) -> bool:
    return isinstance(obj, StableDynamics)


def _describe(obj: Any) -> str:
    if obj is None:
        return "none"
    if _is_casadi_function(obj):
        return f"casadi.Function {obj.name()!r}"
    if _is_torch_energy(obj):
        return f"{type(obj).__name__} (lyapcert energy {obj.family!r}, torch)"
    if _is_stable_dynamics(obj):
        return f"StableDynamics around {type(obj.energy).__name__} (lyapcert, torch)"
    return f"{type(obj).__name__} (to_casadi)"


def _function_dim(fn: Any, what: str) -> int:
    if fn.n_in() != 1:
        raise InvalidInputError(
            f"the {what} casadi.Function must have exactly one input x; {fn.name()!r} has {fn.n_in()}"
        )
    if fn.n_out() < 1:
        raise InvalidInputError(f"the {what} casadi.Function {fn.name()!r} has no output")
    return int(fn.numel_in(0))


def _call_function(fn: Any, x: Any) -> Any:
    """``fn(x)[0]`` with ``x`` reshaped to the function's input shape."""
    return fn.call([ca.reshape(x, fn.size1_in(0), fn.size2_in(0))])[0]


def _output_expr(obj: Any, x: Any, rows: int, what: str, kinds: str, mapping: str) -> Any:
    """The output of ``obj`` (a ``casadi.Function`` or an object with ``to_casadi``) at the
    symbol ``x`` as an SX column of ``rows`` entries.

    ``what``, ``kinds``, ``mapping``: the input's name, the accepted kinds besides those two
    and the map it must be, for the error messages.
    """
    if _is_casadi_function(obj):
        out = _call_function(obj, x)
    elif hasattr(obj, "to_casadi"):
        out = obj.to_casadi(x)
    else:
        raise InvalidInputError(
            f"the {what} must be {kinds}, an object with to_casadi(x) or a casadi.Function; got {type(obj).__name__}"
        )
    if not isinstance(out, ca.SX):
        out = ca.SX(out)
    if out.numel() != rows:
        raise DimensionError(f"the {what} must {mapping}; its output has shape {out.shape}")
    return ca.reshape(out, rows, 1)


class Problem:
    """An energy and (optionally) a field, normalised to SX expressions of one symbol.

    Attributes:
        n: state dimension.
        x: the SX column symbol ``(n, 1)``.
        V, gradV: SX expressions of the energy and its gradient.
        f, Vdot: SX expressions of the field and of ``gradV . f`` (``None`` without a field).
        guard: the field's division guard (a :class:`Guard`) or ``None``.
    """

    def __init__(self, energy: Any, field: Any = None) -> None:
        if field is None and (_is_stable_dynamics(energy) or (hasattr(energy, "model") and hasattr(energy, "demos"))):
            energy, field = None, energy
        if hasattr(field, "model") and hasattr(field, "demos") and not _is_casadi_function(field):
            field = field.model  # a FittedModel: its field (the domain is handled by audit)
        if energy is None:
            if field is not None and hasattr(field, "energy"):
                energy = field.energy
            else:
                raise InvalidInputError(
                    "audit needs an energy: a lyapcert Energy, an object with to_casadi(x), or a "
                    "casadi.Function R^n -> R (energy=None is only allowed with a StableDynamics field)"
                )
        self.energy, self.field = energy, field
        self.energy_description, self.field_description = _describe(energy), _describe(field)
        self.n = n = self._dimension()
        self.x = x = ca.SX.sym("x", n, 1)
        with faithful_sx():
            self.V = _output_expr(energy, x, 1, "energy", "a lyapcert Energy", "be scalar (R^n -> R)")
            self.gradV = ca.gradient(self.V, x)
            self.f = (
                _output_expr(field, x, n, "field", "a StableDynamics", f"map R^{n} -> R^{n}")
                if field is not None
                else None
            )
            self.Vdot = ca.dot(self.gradV, self.f) if self.f is not None else None
        self.guard = Guard.of(field) if field is not None and not _is_casadi_function(field) else None
        outs = [self.V, self.gradV] + ([self.f, self.Vdot] if self.f is not None else [])
        self.terms_function = ca.Function("audit_terms", [x], outs)
        self._maps: dict[tuple[int, str], Any] = {}
        self._recheck_fns: dict[str, Any] = {}
        self._v_fn: Any = None

    # ------------------------------------------------------------------ normalisation
    def _dimension(self) -> int:
        dims = []
        for obj, what in ((self.energy, "energy"), (self.field, "field")):
            if obj is None:
                continue
            if _is_casadi_function(obj):
                dims.append((_function_dim(obj, what), what))
            elif getattr(obj, "dim", None) is not None:
                dims.append((int(obj.dim), what))
        if not dims:
            raise InvalidInputError(
                "cannot tell the state dimension: give a casadi.Function or an object with a .dim attribute"
            )
        n = dims[0][0]
        for d, what in dims[1:]:
            if d != n:
                raise DimensionError(f"the energy has dimension {n} but the {what} has dimension {d}")
        if n < 1:
            raise DimensionError(f"state dimension must be >= 1, got {n}")
        return n

    # ------------------------------------------------------------------ properties
    @property
    def has_field(self) -> bool:
        return self.f is not None

    def vdot_expr(self) -> ca.SX:
        """:attr:`Vdot`, for a stage that runs only with a field (``None`` there would be a bug)."""
        assert self.Vdot is not None, "a stage that needs a field ran without one"
        return self.Vdot

    def field_guard(self) -> Guard:
        """:attr:`guard`, for a stage that runs only with one (the guard condition, the Eq. 9 route)."""
        assert self.guard is not None, "a stage that needs the field's guard ran without one"
        return self.guard

    @property
    def torch_energy(self) -> bool:
        return _is_torch_energy(self.energy)

    @property
    def torch_field(self) -> bool:
        return _is_stable_dynamics(self.field)

    @property
    def torch_available(self) -> bool:
        """Whether the grid can be evaluated with torch (lyapcert energy, StableDynamics or no field)."""
        return self.torch_energy and (self.field is None or self.torch_field)

    # ------------------------------------------------------------------ grid evaluation
    def grid_terms(self, X: np.ndarray, backend: str = "auto") -> tuple[dict[str, np.ndarray], str]:
        """``V (N,), gradV (N, n), f (N, n), Vdot (N,)`` at the rows of ``X``, float64.

        ``backend``: ``"torch"``, ``"casadi"`` or ``"auto"`` (torch when available).
        Returns the arrays and the backend used.
        """
        if backend not in ("auto", "torch", "casadi"):
            raise InvalidInputError(f"grid backend must be 'auto', 'torch' or 'casadi', got {backend!r}")
        if backend == "torch" and not self.torch_available:
            raise InvalidInputError(
                "the torch grid backend needs a lyapcert Energy and a StableDynamics field (or none)"
            )
        if backend == "auto":
            backend = "torch" if self.torch_available else "casadi"
        if backend == "torch":
            return self._torch_terms(X, TORCH_CHUNK), "torch"
        return self.casadi_terms(X), "casadi map (thread, 2)"

    def casadi_terms(self, X: np.ndarray, chunk: int = CASADI_CHUNK, mode: str = "thread") -> dict[str, np.ndarray]:
        """The SX expressions evaluated on ``X`` with ``Function.map(chunk, mode, 2)``."""
        X = np.asarray(X, dtype=np.float64)
        N = X.shape[0]
        chunk = max(1, min(chunk, N))
        key = (chunk, mode)
        if key not in self._maps:
            self._maps[key] = (
                self.terms_function.map(chunk, mode, 2) if mode == "thread" else self.terms_function.map(chunk, mode)
            )
        F = self._maps[key]
        parts: list[list[np.ndarray]] = [[] for _ in range(self.terms_function.n_out())]
        for start in range(0, N, chunk):
            block = X[start : start + chunk]
            m = block.shape[0]
            if m < chunk:
                block = np.vstack([block, np.repeat(block[-1:], chunk - m, axis=0)])
            outs = F(block.T)
            outs = outs if isinstance(outs, (list, tuple)) else [outs]
            for k, o in enumerate(outs):
                parts[k].append(np.array(o)[:, :m])
        res = [np.concatenate(p, axis=1) for p in parts]
        out = {"V": res[0][0], "gradV": res[1].T}
        if self.has_field:
            out["f"], out["Vdot"] = res[2].T, res[3][0]
        return out

    def _torch_terms(self, X: np.ndarray, chunk: int) -> dict[str, np.ndarray]:
        dtype = self.energy.dtype
        out: dict[str, list[np.ndarray]] = {"V": [], "gradV": [], "f": [], "Vdot": []}
        with torch.no_grad():
            for start in range(0, X.shape[0], chunk):
                xt = torch.as_tensor(X[start : start + chunk], dtype=dtype)
                if self.field is not None and self.field.energy is self.energy:
                    t = self.field.terms(xt)
                    v, g, f, vd = t["V"], t["gradV"], t["f"], t["Vdot"]
                else:
                    v, g = self.energy.value_and_grad(xt, method="auto")
                    if self.field is not None:
                        f = self.field(xt)
                        vd = (f * g).sum(-1)
                for key, val in (("V", v), ("gradV", g)) + ((("f", f), ("Vdot", vd)) if self.field is not None else ()):
                    out[key].append(val.detach().to(torch.float64).numpy())
        return {k: np.concatenate(v) for k, v in out.items() if v}

    # ------------------------------------------------------------------ re-check
    def recheck(self, X: np.ndarray) -> dict[str, np.ndarray]:
        """``V, gradV, f, Vdot`` at ``X`` with the *original* models, float64.

        Torch for lyapcert objects (autograd for the energy's gradient, ``model.terms`` for a
        StableDynamics built on the same energy), the user's ``casadi.Function`` (its
        gradient by CasADi AD of the original function) or ``to_casadi`` otherwise.
        """
        X = np.atleast_2d(np.asarray(X, dtype=np.float64))
        if X.shape[0] == 0:
            empty = {"V": np.zeros(0), "gradV": np.zeros((0, self.n))}
            if self.has_field:
                empty.update(f=np.zeros((0, self.n)), Vdot=np.zeros(0))
            return empty
        if self.torch_energy:
            xt = torch.as_tensor(X, dtype=self.energy.dtype)
            if self.torch_field and self.field.energy is self.energy:
                t = self.field.terms(xt)
                return {k: t[k].detach().to(torch.float64).numpy() for k in ("V", "gradV", "f", "Vdot")}
            v, g = self.energy.value_and_grad(xt)
            out = {"V": v.detach().to(torch.float64).numpy(), "gradV": g.detach().to(torch.float64).numpy()}
        else:
            v, g = self._recheck_casadi("energy", X)
            out = {"V": v[:, 0], "gradV": g}
        if self.has_field:
            if self.torch_field:
                with torch.no_grad():
                    f = self.field(torch.as_tensor(X, dtype=self.field.dtype)).to(torch.float64).numpy()
            else:
                (f,) = self._recheck_casadi("field", X)
            out["f"] = f
            out["Vdot"] = np.einsum("ij,ij->i", out["gradV"], f)
        return out

    def _recheck_casadi(self, which: str, X: np.ndarray) -> tuple[np.ndarray, ...]:
        if which not in self._recheck_fns:
            obj = self.energy if which == "energy" else self.field
            xm: Any  # MX to call a casadi.Function, SX for to_casadi: ca.Function takes one kind or the other
            if _is_casadi_function(obj):
                xm = ca.MX.sym("x", self.n, 1)
                out = _call_function(obj, xm)
            else:  # an object with to_casadi: its own expression is the original
                xm = ca.SX.sym("x", self.n, 1)
                out = obj.to_casadi(xm)
            if which == "energy":
                out = ca.reshape(out, 1, 1)
                fn = ca.Function("recheck_V", [xm], [out, ca.gradient(out, xm)])
            else:
                fn = ca.Function("recheck_f", [xm], [ca.reshape(out, self.n, 1)])
            self._recheck_fns[which] = fn
        fn = self._recheck_fns[which]
        F = fn.map(X.shape[0], "serial")
        outs = F(X.T)
        outs = outs if isinstance(outs, (list, tuple)) else [outs]
        return tuple(np.array(o).T for o in outs)

    # ------------------------------------------------------------------ structure of Eq. 5
    def stable_dynamics_pieces(self, symbol: str = "SX") -> dict[str, Any] | None:
        """The smooth pieces of ``Vdot`` for a StableDynamics field, or ``None``.

        With ``a = o . gradV_f``, ``rho`` and ``w = |gradV_f|^2 / max(|gradV_f|^2, guard)``,
        Eq. 5 gives ``Vdot = gradV . o`` where the projection is inactive (``a + rho <= 0``)
        and ``Vdot = gradV . o - (a + rho) / max(|gradV_f|^2, guard) (gradV . gradV_f)`` where
        it is active. ``Vdot`` itself has a kink on ``a + rho = 0``, where its maximum usually
        lies, and IPOPT stalls there; each piece is smooth (up to the guard) and IPOPT
        converges on it. The rebuilt ``f`` is checked against the field's own ``to_casadi``
        at random points; on any mismatch ``None`` is returned (the generic search is used).

        ``symbol="MX"`` builds the network ``o`` with dense MX matrix products (the energy
        stays an SX function called on the MX symbol); ``"SX"`` expands it to scalar
        operations.
        """
        field = self.field
        if not self.torch_field or not self.torch_energy:
            return None
        needed = ("net", "center", "rho_mode", "rho_scale", "denominator_casadi", "energy")
        if not all(hasattr(field, k) for k in needed):
            return None
        xs = ca.SX.sym("x", self.n, 1)
        va = self.V_function_sx()
        if field.energy is self.energy:
            vf = va
        else:
            v_f = field.energy.to_casadi(xs)
            vf = ca.Function("Vf", [xs], [v_f, ca.gradient(v_f, xs)])
        x = getattr(ca, symbol).sym("x", self.n, 1)
        V, g = va(x)
        Vf, gf = (V, g) if vf is va else vf(x)
        o = field.net.casadi(x)
        if field.center:
            with torch.no_grad():
                o0 = field.net(torch.zeros(1, self.n, dtype=field.dtype))[0]
            o = o - ca.DM(numpy_weights(o0))
        rho = field.rho_scale * (Vf if field.rho_mode == "energy" else ca.dot(x, x))
        a = ca.dot(o, gf)
        g2 = ca.dot(gf, gf)
        denom = field.denominator_casadi(x, Vf, g2)
        f_rebuilt = o - ca.fmax(a + rho, 0) / denom * gf
        # check the rebuilt field against the original expression before trusting it
        check = ca.Function("check", [x], [f_rebuilt])
        rng = np.random.default_rng(12345)
        pts = rng.normal(size=(16, self.n))
        ref = self.casadi_terms(pts, chunk=16, mode="serial")["f"]
        got = np.array(check.map(16)(pts.T)).T
        if not np.all(np.isfinite(got)) or np.max(np.abs(got - ref)) > 1e-9 * (1 + np.max(np.abs(ref))):
            return None
        gdot_o = ca.dot(g, o)
        return {
            "x": x,
            "switch": a + rho,  # >= 0: projection active
            "inactive": gdot_o,
            "active": gdot_o - (a + rho) / denom * ca.dot(g, gf),
        }

    def V_function_sx(self) -> Any:
        """``casadi.Function('V', [x], [V, gradV])`` of the normalised SX expressions."""
        if self._v_fn is None:
            self._v_fn = ca.Function("V", [self.x], [self.V, self.gradV])
        return self._v_fn
