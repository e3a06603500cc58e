"""Bind a certificate to the model the user holds, not only to its CasADi twin.

The interval proofs of :func:`~lyapcert.verify.certify` and
:func:`~lyapcert.verify.certify_global` are about the twin: the SX graph rebuilt from the
model's weights. Three things can make the twin differ from what the user runs, and each
is checked here before a verdict is given:

* **non-finite weights** (a diverged training): :func:`nonfinite_tensors` names them, and the
  certifiers refuse the model (Eq. 9 never looks at the network ``o``, so NaN weights in
  ``o`` would otherwise pass);
* **a modified field**: a method replaced on the instance, or a forward hook or pre-hook
  registered on any submodule or globally (:func:`field_modifications`). Eq. 9 is a
  statement about :class:`~lyapcert.dynamics.StableDynamics`' own Eq. 5, so such a field
  is certified through the bound of its ``Vdot`` instead (the ``direct`` route);
* **a twin that computes something else** (a wrong closed-form gradient, a torch ``V`` that
  differs from its ``_casadi``, a user ``casadi.Function`` whose SX expansion simplified a
  term away): :func:`twin_mismatch` evaluates the model as the user calls it --
  ``energy(x)``, autograd of it, ``field(x)`` through ``__call__`` (hooks included) -- and
  the twin at the same points, and returns the first point where they differ.

The last check is by samples: a mismatch confined to a set the samples miss is not seen.
The certifiers sample every proved leaf and the whole domain; what was sampled is reported.
"""

from __future__ import annotations

import dataclasses
import inspect
from typing import Any

import numpy as np
import torch
from torch.nn.modules import module as torch_module

from .problem import Problem

#: Relative tolerance of the twin check: ``|model - twin| <= RTOL (|twin| + scale)``.
RTOL = 1e-8
#: Methods of StableDynamics whose replacement on the instance changes what it computes.
FIELD_METHODS = ("forward", "terms", "terms_points", "to_casadi", "rho", "nominal", "denominator", "guard_term")


@dataclasses.dataclass(frozen=True)
class TwinMismatch:
    """The first sampled point where the model and its twin differ: the quantity, the point,
    the model's and the twin's value there, and how many points were compared."""

    quantity: str
    point: list[float]
    model: list[float]
    twin: list[float]
    n_compared: int

    def describe(self) -> str:
        return (
            f"twin mismatch: {self.quantity} at x = {np.array2string(np.array(self.point), precision=6)} is "
            f"{np.array2string(np.array(self.model), precision=6)} for the model but "
            f"{np.array2string(np.array(self.twin), precision=6)} for its CasADi twin"
        )


def nonfinite_tensors(*modules: Any) -> list[str]:
    """Names of the parameters and buffers of the torch ``modules`` that hold NaN or inf."""
    bad = []
    for m in modules:
        if not isinstance(m, torch.nn.Module):
            continue
        named = list(m.named_parameters()) + list(m.named_buffers())
        bad += [f"{type(m).__name__}.{name}" for name, t in named if not bool(torch.isfinite(t).all())]
    return bad


def _defined_by_lyapcert(method: Any, name: str) -> bool:
    """Whether ``method`` (looked up on the field's class) is StableDynamics' own ``name``."""
    fn = getattr(method, "__func__", method)
    return (
        getattr(fn, "__module__", None) == "lyapcert.dynamics"
        and getattr(fn, "__qualname__", None) == f"StableDynamics.{name}"
    )


def field_modifications(field: Any) -> list[str]:
    """How a StableDynamics instance departs from its class as lyapcert defines it: methods set
    on the instance, methods of the class replaced (a subclass's override or a patch of
    ``StableDynamics`` itself), and forward (pre-)hooks on it, on any submodule, or registered
    globally."""
    out = [f"{name} replaced on the instance" for name in FIELD_METHODS if name in vars(field)]
    out += [
        f"{name} of {type(field).__name__} is not StableDynamics' own"
        for name in FIELD_METHODS
        if name not in vars(field) and not _defined_by_lyapcert(inspect.getattr_static(type(field), name, None), name)
    ]
    for name, m in field.named_modules():
        hooks = len(m._forward_hooks) + len(m._forward_pre_hooks)
        if hooks:
            out.append(f"{hooks} forward hook(s) on {name or type(field).__name__}")
    n_global = len(torch_module._global_forward_hooks) + len(torch_module._global_forward_pre_hooks)
    if n_global:
        out.append(f"{n_global} global forward hook(s)")
    return out


def twin_mismatch(prob: Problem, X: np.ndarray, eq5: bool = False) -> TwinMismatch | None:
    """Compare the model as called (``V``, ``gradV`` and, with a field, ``f``) with the twin's
    SX expressions at the rows of ``X``; the first mismatch, or ``None``.

    ``eq5``: the proof uses only the twin's ``V`` and ``gradV`` (Eq. 9, which holds for any
    network ``o``), so ``f`` is compared with Eq. 5 rebuilt from the twin's ``V``, ``gradV`` and
    the field's own ``o`` -- much cheaper than the twin's full graph through ``o``.

    NaN or inf on one side only is a mismatch; both non-finite is left to the certifier
    (the point then fails its condition anyway).
    """
    X = np.atleast_2d(np.asarray(X, dtype=np.float64))
    if not X.shape[0]:
        return None
    if eq5:
        v, g = prob.V_function_sx().map(X.shape[0], "thread", 2)(X.T)
        twin = {"V": np.array(v).ravel(), "gradV": np.array(g).T}
        twin["f"] = eq5_field(prob.field, X, twin["V"], twin["gradV"])
    else:
        twin = prob.casadi_terms(X)
    model = model_terms(prob, X)
    for q in ("V", "gradV", "f"):
        if q not in model:
            continue
        a, b = np.asarray(model[q]).reshape(X.shape[0], -1), np.asarray(twin[q]).reshape(X.shape[0], -1)
        scale = np.nanmax(np.abs(np.where(np.isfinite(b), b, 0)), axis=0, initial=0.0) + 1e-300
        with np.errstate(invalid="ignore", over="ignore"):
            close = (np.abs(a - b) <= RTOL * (np.abs(b) + scale)) | (~np.isfinite(a) & ~np.isfinite(b))
        bad = np.flatnonzero(~close.all(axis=1))
        if bad.size:
            i = int(bad[0])
            return TwinMismatch(q, X[i].tolist(), a[i].tolist(), b[i].tolist(), int(X.shape[0]))
    return None


def eq5_field(field: Any, X: np.ndarray, V: np.ndarray, G: np.ndarray) -> np.ndarray:
    """Eq. 5 at ``X`` from given ``V`` and ``gradV`` and the field's own network ``o``."""
    with torch.no_grad():
        x = torch.as_tensor(X, dtype=torch.float64)
        v, g = torch.as_tensor(V, dtype=torch.float64), torch.as_tensor(G, dtype=torch.float64)
        o = field.nominal(x.to(field.dtype)).to(torch.float64)
        rho = field.rho(x, v)
        push = torch.relu((o * g).sum(-1) + rho) / field.denominator(x, v, (g * g).sum(-1))
        return (o - push.unsqueeze(-1) * g).numpy()


def model_terms(prob: Problem, X: np.ndarray) -> dict[str, np.ndarray]:
    """``V``, ``gradV`` (and ``f``) of the model as the user calls it: ``energy(x)`` and its
    autograd gradient for a torch energy, ``field(x)`` through ``__call__``; the original
    ``casadi.Function`` / ``to_casadi`` otherwise (:meth:`Problem.recheck`)."""
    if not prob.torch_energy:
        out = prob.recheck(X)
        return {k: out[k] for k in ("V", "gradV", "f") if k in out}
    xt = torch.as_tensor(X, dtype=prob.energy.dtype).requires_grad_(True)
    with torch.enable_grad():
        v = prob.energy(xt)
        (g,) = torch.autograd.grad(v.sum(), xt)
    out = {"V": v.detach().to(torch.float64).numpy(), "gradV": g.to(torch.float64).numpy()}
    if prob.has_field and prob.torch_field:
        with torch.no_grad():
            out["f"] = prob.field(torch.as_tensor(X, dtype=prob.field.dtype)).to(torch.float64).numpy()
    elif prob.has_field:
        out["f"] = prob.recheck(X)["f"]
    return out


#: The unit roundoff of float64.
UNIT_ROUNDOFF = 2.0**-53


def _eq9_terms(prob: Problem, X: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(Vdot + rho, the rounding bound e of Vdot + rho, rho)`` of the float64 field at ``X``
    (:func:`float64_margin` states the bound)."""
    field = prob.field
    with torch.no_grad():
        t = field.terms(torch.as_tensor(X, dtype=field.dtype))
    o, g, rho, vdot = (t[k].to(torch.float64).numpy() for k in ("o", "gradV", "rho", "Vdot"))
    a = np.einsum("ij,ij->i", o, g)
    err = 4 * (prob.n + 2) * UNIT_ROUNDOFF * (np.linalg.norm(o, axis=1) * np.linalg.norm(g, axis=1) + np.abs(a) + rho)
    return vdot + rho, err, rho


def float64_margin(prob: Problem, X: np.ndarray) -> str:
    """What Eq. 9 leaves in float64, measured at ``X``: the field computes ``Vdot = -rho + e``
    with ``|e| <= 4 (n + 2) u (|o| |gradV| + |a| + rho)`` (``u = 2^-53``, ``a = o . gradV``;
    a standard bound for the two dot products and the update ``o - p gradV``). Returns a note
    with the largest ``e / rho`` bound and the largest float64 ``(Vdot + rho) / rho`` seen."""
    excess, err, rho = _eq9_terms(prob, X)
    with np.errstate(divide="ignore", invalid="ignore"):
        bound = float(np.nanmax(err / rho)) if X.shape[0] else float("nan")
        seen = float(np.nanmax(excess / rho)) if X.shape[0] else float("nan")
    return (
        f"float64 margin: Eq. 9 gives Vdot <= -rho in real arithmetic; the float64 field's rounding is at most "
        f"{bound:.2g} rho on {X.shape[0]} samples (largest (Vdot + rho) / rho seen: {seen:.2g})"
    )


@dataclasses.dataclass(frozen=True)
class Eq9Contradiction:
    """A sampled point of a leaf proved by Eq. 9 where the float64 field has ``Vdot + rho``
    above what rounding can explain: the proof is about another field than the one computed."""

    point: list[float]
    excess: float
    bound: float
    rho: float
    n_compared: int

    def describe(self) -> str:
        return (
            f"the proof contradicts the model: at x = {np.array2string(np.array(self.point), precision=6)} in a "
            f"leaf proved by Eq. 9 the float64 field has Vdot + rho = {self.excess:.3g} (rho = {self.rho:.3g}), "
            f"above its rounding bound {self.bound:.3g}; Eq. 9's guard or terms are not the field's "
            f"({self.n_compared} proved points compared)"
        )


def eq9_contradiction(prob: Problem, X: np.ndarray) -> Eq9Contradiction | None:
    """The first row of ``X`` (points of leaves proved by Eq. 9) where the float64 field's
    ``Vdot + rho`` exceeds its rounding bound (:func:`float64_margin`), or None.

    Eq. 9 proves ``Vdot <= -rho`` for the field as the certifier reads it (its guard, its
    ``rho``); if the model computes something else -- a method patched on the class, a guard
    the certifier misread -- the samples show it, and no verdict may rest on the proof."""
    X = np.atleast_2d(np.asarray(X, dtype=np.float64))
    if not X.shape[0]:
        return None
    excess, err, rho = _eq9_terms(prob, X)
    with np.errstate(invalid="ignore"):
        bad = np.flatnonzero(~(excess <= err))
    if not bad.size:
        return None
    i = int(bad[np.argmax(np.nan_to_num(excess[bad] - err[bad], nan=np.inf))])
    return Eq9Contradiction(X[i].tolist(), float(excess[i]), float(err[i]), float(rho[i]), int(X.shape[0]))
