"""An export checked against the model it came from, on points in and around the data.

:func:`check_points` draws states in the data's units: uniformly in the run's data box padded
by half its width on every side (the unit box of the scaled coordinates when the run saved no
box), plus a shell close to the target (``|x_s|`` log-uniform in ``[R_MIN, 10 R_MIN]``), none
inside the ball ``|x_s| < R_MIN`` (:data:`R_MIN` = 0.01, the audit's excluded ball).
:func:`reference_terms` evaluates the torch model there, in the data's units
(:mod:`lyapcert.export.casadi_export` gives the maths), and :func:`relative_errors` compares:
for each quantity the largest over the points of its error over its scale at that point,

    f, V, gradV:  |got - ref|_inf / |ref|_inf          (per point; |.|_inf over the entries)
    Vdot:         |got - ref| / S,   S = |gradV|_1 |f|_inf + |f|_1 |gradV|_inf   (of ref),

and the check passes when every one is at most the format's tolerance ``tol``
(:data:`TOLERANCES`).

**Why Vdot has its own scale.** ``Vdot = gradV . f = sum_i g_i f_i`` passes through zero
(the summands cancel where the field turns along a level set), so an error relative to
``|Vdot|`` is unbounded there whatever the export's accuracy: three of four ordinary fits
failed a 1e-12 check with Vdot errors of ~1e-12 relative to a near-zero Vdot. Both sides
compute the same dot product of their own ``g`` and ``f``. If each of those is within ``tol``
of the model (``|dg|_inf <= tol |g|_inf``, ``|df|_inf <= tol |f|_inf``, which the check verifies
for ``f`` and ``gradV``), then

    |got - ref| <= sum_i (|g_i| |df_i| + |f_i| |dg_i| + |dg_i| |df_i|) + 2 gamma_n sum_i |g_i f_i|
               <= tol S + tol^2 n |g|_inf |f|_inf + 2 gamma_n S / 2,      gamma_n = n u / (1 - n u),

(``u = 2^-53``; the dot products' own rounding, Higham's bound, both sides), so
``|got - ref| / S <= tol (1 + tol n + gamma_n / tol)``: a Vdot error larger than ``tol`` in this
scale is not explained by the accuracy of ``f`` and ``gradV`` and fails the check, while an
export that is as accurate as its ``f`` and ``gradV`` passes wherever ``Vdot`` cancels.
(The ``tol^2`` and ``gamma_n`` terms are below ``1e-14 tol`` for ``n <= 1000``: not worth a
separate allowance.) ``S`` is zero only where ``gradV = 0`` or ``f = 0``, at the target, which
the check leaves out; there the error is taken as is.

**Why a ball is left out.** ``o(x) = N(x) - N(0)`` (the centred network, :mod:`lyapcert.dynamics`)
cancels about ``|N(0)| / |o(x)| ~ 1 / |x_s|`` digits near the target in any summation order:
torch's matrix products and CasADi's loops differ there by ``~2e-16 / |x_s|`` relative in ``f``
and ``Vdot`` (2e-12 at ``|x_s| = 1e-3``, 1.5e-13 at 1e-2), a property of the field's formula, not
of an export. At the target itself ``V = 0``, ``gradV = 0`` and ``Vdot = 0`` exactly; ``f`` is 0 in
the ONNX export and ``N_casadi(0) - N_torch(0)``, a rounding error (~1e-16 ``scale |N(0)|``), in the C
and CasADi exports, whose twin subtracts torch's ``N(0)`` as a constant.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from ..data import pad_box
from ..dynamics import StableDynamics
from .casadi_export import OUTPUTS

#: What each export format must achieve: the largest error of any quantity over its scale
#: (:func:`relative_errors`). C and CasADi evaluate the same float64 formulas as torch in
#: another summation order (a few ulps per operation, amplified by the network's conditioning);
#: ONNX Runtime's kernels (exp, tanh, fused products) differ from torch's by more.
TOLERANCES = {"c": 1e-12, "casadi": 1e-12, "onnx": 1e-9}
#: The radius (scaled coordinates) of the ball around the target left out of the check.
R_MIN = 1e-2


def check_points(
    info: dict[str, Any], dim: int, target: np.ndarray, scale: float, n: int = 500, seed: int = 0
) -> np.ndarray:
    """``(n, dim)`` states in the data's units (module docstring)."""
    rng = np.random.default_rng(seed)
    extent = info.get("data_box")
    lo, hi = -np.ones(dim), np.ones(dim)
    if isinstance(extent, dict) and len(extent.get("lo", ())) == dim and len(extent.get("hi", ())) == dim:
        lo, hi = pad_box(extent["lo"], extent["hi"], 0.5)
    box = rng.uniform(lo, hi, size=(n - max(n // 5, 1), dim))
    box = box[np.linalg.norm(box, axis=1) >= R_MIN]
    n_near = n - len(box)
    d = rng.normal(size=(n_near, dim))
    near = d / np.linalg.norm(d, axis=1, keepdims=True) * R_MIN * np.exp(rng.uniform(0, np.log(10), (n_near, 1)))
    return target + scale * np.vstack([box, near])


def reference_terms(
    model: StableDynamics, points: np.ndarray, target: np.ndarray, scale: float
) -> dict[str, np.ndarray]:
    """``f, V, gradV, Vdot`` of the torch model at ``points`` (data units), in the data's units."""
    xs = torch.as_tensor((np.asarray(points, dtype=float) - target) / scale, dtype=model.dtype)
    with torch.no_grad():
        t = model.terms(xs)
    return {
        "f": scale * t["f"].numpy(),
        "V": t["V"].numpy(),
        "gradV": t["gradV"].numpy() / scale,
        "Vdot": t["Vdot"].numpy(),
    }


def error_scales(ref: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Per quantity and point, the scale its error is measured in (module docstring):
    ``|ref|_inf`` for ``f``, ``V``, ``gradV``; ``S = |gradV|_1 |f|_inf + |f|_1 |gradV|_inf``
    for ``Vdot``, the size of its summands."""
    n = len(ref["V"])
    scales = {key: np.abs(np.asarray(ref[key], dtype=float).reshape(n, -1)).max(axis=1) for key in OUTPUTS}
    g = np.abs(np.asarray(ref["gradV"], dtype=float).reshape(n, -1))
    f = np.abs(np.asarray(ref["f"], dtype=float).reshape(n, -1))
    scales["Vdot"] = g.sum(axis=1) * f.max(axis=1) + f.sum(axis=1) * g.max(axis=1)
    return scales


def relative_errors(got: dict[str, np.ndarray], ref: dict[str, np.ndarray]) -> dict[str, float]:
    """Per quantity, the largest per-point error over its scale (:func:`error_scales`, module
    docstring); ``inf`` where ``got`` is not finite but ``ref`` is."""
    out = {}
    scales = error_scales(ref)
    for key in OUTPUTS:
        a = np.asarray(got[key], dtype=float).reshape(len(ref[key]), -1)
        b = np.asarray(ref[key], dtype=float).reshape(len(ref[key]), -1)
        size = scales[key]
        err = np.abs(a - b).max(axis=1)
        rel = np.where(size > 0, err / np.where(size > 0, size, 1.0), err)
        out[key] = float(np.where(np.isfinite(rel), rel, np.inf).max())
    return out


def check_export(
    evaluate: Callable[[np.ndarray], dict[str, np.ndarray]],
    model: StableDynamics,
    info: dict[str, Any],
    target: np.ndarray,
    scale: float,
    fmt: str,
    n: int = 500,
    seed: int = 0,
) -> dict[str, Any]:
    """``evaluate`` (an export's ``x (N, n) -> {f, V, gradV, Vdot}``) against ``model`` on
    :func:`check_points`: the errors, the tolerance of ``fmt`` (:data:`TOLERANCES`) and whether
    every error is within it."""
    points = check_points(info, model.dim, target, scale, n, seed)
    errors = relative_errors(evaluate(points), reference_terms(model, points, target, scale))
    tol = TOLERANCES[fmt]
    return {
        "points": int(len(points)),
        "seed": seed,
        "max_relative_error": errors,
        "tolerance": tol,
        "passed": all(e <= tol for e in errors.values()),
    }
