"""The learned field in the data's units as one CasADi Function, and its serialised form.

The model works in scaled coordinates ``x_s = (x - target) / scale`` (:mod:`lyapcert.data`);
time is not rescaled. :func:`data_units_function` folds the scaling in:

    f(x)     = scale * f_s(x_s)            (velocities scale like positions)
    V(x)     = V_s(x_s)                    (V is a function of the scaled state)
    gradV(x) = gradV_s(x_s) / scale        (chain rule: d x_s / d x = 1 / scale)
    Vdot(x)  = gradV(x) . f(x) = gradV_s(x_s) . f_s(x_s)

``Vdot`` is invariant: it is taken from the scaled graph as the model computes it. The
Function is built from the model's MX twin (:meth:`~lyapcert.dynamics.StableDynamics.casadi_function`),
inlined, so its numbers are the twin's: the energies' ordinary formulas, valid up to
``far_threshold`` (see :mod:`lyapcert.export.metadata`).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from .. import atomic
from ..atomic import atomic_path
from ..dynamics import StableDynamics

#: The inputs and outputs of every exported function, in order.
INPUTS = ("x",)
OUTPUTS = ("f", "V", "gradV", "Vdot")


def data_units_function(model: StableDynamics, target: Any, scale: float, name: str, symbol: str = "MX") -> Any:
    """``casadi.Function(name, [x], [f, V, gradV, Vdot])`` in the data's units (module docstring).

    ``symbol`` is ``"MX"`` (matrix graph: compact C, one loop per layer) or ``"SX"`` (scalar
    graph: every multiply written out).
    """
    kind = getattr(ca, symbol)
    scaled = model.casadi_function(symbol)
    x = kind.sym("x", model.dim, 1)
    xs = (x - ca.DM(np.asarray(target, dtype=float).reshape(-1, 1))) / float(scale)
    f_s, v, g_s, vdot = scaled.call([xs], True, False)  # always inline: one flat graph
    return ca.Function(name, [x], [float(scale) * f_s, v, g_s / float(scale), vdot], list(INPUTS), list(OUTPUTS))


def save_casadi(
    function: Any, meta: dict[str, Any], out_dir: Path, name: str
) -> tuple[dict[str, Path], dict[str, Any]]:
    """Write ``<name>.casadi`` (``Function.save``; ``casadi.Function.load`` reads it back) and
    its metadata ``<name>.casadi.json`` into ``out_dir``; returns their paths and that metadata."""
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f"{name}.casadi"
    with atomic_path(path) as tmp:
        function.save(str(tmp))
    meta = {**meta, "files": {"function": path.name}}
    meta_path = atomic.write_text(out_dir / f"{name}.casadi.json", json.dumps(meta, indent=2, sort_keys=True) + "\n")
    return {"function": path, "metadata": meta_path}, meta


def casadi_evaluator(path: Path) -> Any:
    """A function ``x (N, n) -> {f, V, gradV, Vdot}`` evaluating the saved Function at each row."""
    function = ca.Function.load(str(path))

    def evaluate(points: np.ndarray) -> dict[str, np.ndarray]:
        pts = np.asarray(points, dtype=float)
        outs = function.map(pts.shape[0])(pts.T)
        return {
            "f": np.array(outs[0]).T,
            "V": np.array(outs[1]).ravel(),
            "gradV": np.array(outs[2]).T,
            "Vdot": np.array(outs[3]).ravel(),
        }

    return evaluate
