"""The target as an equilibrium: ``f(0) = 0`` and ``f`` continuous at ``0``.

Lyapunov's theorem proves the target asymptotically stable only if it is an equilibrium. No
bound on ``V`` or ``Vdot`` away from the target says so (issue 25: ``StableDynamics(center=
False)`` with ``o = (1, 0)`` has ``f(0) = (1, 0)``, a field discontinuous at 0, and was
"proved"), so :func:`equilibrium` makes it an obligation of its own:

* **lyapcert's projected field** (Eq. 5, :class:`~lyapcert.dynamics.StableDynamics` with
  Eq. 9 applicable). At ``0``, ``V = 0``, ``gradV = 0``, ``rho = 0`` and ``D = 0``, which the
  field replaces by 1, so ``f(0) = o(0)``. With ``center=True``, ``o(x) = N(x) - N(0)`` and
  ``o(0) = N(0) - N(0) = 0`` exactly in float64 too (the same finite number subtracted from
  itself; the model is evaluated at 0 to confirm it is exactly 0). The CasADi twin subtracts
  the float64 value of ``N(0)`` as a constant, so in real arithmetic its ``o(0)`` is that
  number's rounding error; its interval at 0 is reported. *Continuity at 0*: ``o`` is
  continuous, and with the relative guard ``D >= gamma V^2 / |x|^2`` and ``D >= |gradV|^2``,
  so ``|ReLU(a + rho) gradV / D| <= |o| + rho |gradV| / D <= |o| + rho |x| / (sqrt(gamma) V)``,
  which for ``rho = rho_scale V`` is ``|o| + rho_scale |x| / sqrt(gamma) -> 0``. For ``rho =
  rho_scale |x|^2`` this needs ``V >= m |x|^2`` near 0, not proved here: open. With
  ``center=False``, ``o(0) = N(0)``: proved only if the interval of the twin's ``f`` at the
  point 0 is exactly ``[0, 0]`` (and the model's float64 ``f(0)`` is 0); refuted if the model's
  ``f(0)`` is not 0.
* **any other field**: the interval of ``f`` at the point 0 (exactly ``[0, 0]``: proved;
  excluding 0, or the float64 ``f(0) != 0``: refuted) and on the box ``[-h, h]^n``, where the
  evaluator's *continuous* flag proves ``f`` continuous on the box, hence at 0.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import casadi as ca
import numpy as np

from ..interval import IntervalFunction
from .problem import Problem

#: Half-width of the box around the target on which a general field's continuity is checked.
CONTINUITY_BOX = 1e-6
STATEMENT = "the target is an equilibrium: f(0) = 0, and f is continuous at 0"


@dataclasses.dataclass(frozen=True)
class Equilibrium:
    """``status`` (``proved``, ``refuted``, ``open``), how, and the numbers."""

    status: str
    method: str
    evidence: str


def equilibrium(prob: Problem, projected: bool) -> Equilibrium:
    """The obligation of the module docstring for ``prob``'s field (``projected``: Eq. 9 applies)."""
    n = prob.n
    zero = np.zeros((1, n))
    f_model = np.asarray(prob.recheck(zero)["f"], dtype=np.float64).reshape(n)
    if not np.all(f_model == 0):
        return Equilibrium(
            "refuted", "the model evaluated at x = 0 in float64", f"f(0) = {np.array2string(f_model, precision=6)}"
        )
    if projected and prob.field.center:  # structural (module docstring): the twin's interval is not needed
        return _projected(
            prob, None, None, False, "the twin subtracts N(0) as its float64 value, exact up to that rounding"
        )
    assert prob.f is not None  # recheck gave f above: there is a field
    F = IntervalFunction(ca.Function("f_at_target", [prob.x], [prob.f]))
    at0 = F(zero.T, zero.T)
    lo, hi, defined = at0.lo[0][:, 0], at0.hi[0][:, 0], bool(at0.defined[0].all())
    twin = f"twin's f(0) in [{np.min(lo):.3g}, {np.max(hi):.3g}]"
    if defined and (np.any(lo > 0) or np.any(hi < 0)):
        return Equilibrium("refuted", "interval of the twin's f at x = 0", twin)
    if projected:
        return _projected(prob, lo, hi, defined, twin)
    h = np.full((n, 1), CONTINUITY_BOX)
    box = F(-h, h)
    exact = defined and np.all(lo == 0) and np.all(hi == 0)
    continuous = bool(box.defined[0].all() and box.continuous[0].all())
    how = "interval of the twin's f at x = 0 and its continuity flag on [-h, h]^n, h = " + f"{CONTINUITY_BOX:g}"
    if exact and continuous:
        return Equilibrium("proved", how, "f(0) = 0 exactly; f continuous on the box")
    return Equilibrium(
        "open",
        how,
        (
            "f(0) not exactly 0 in real arithmetic"
            if not exact
            else "continuity on the box not proved (a comparison or if_else undecided there)"
        )
        + "; "
        + twin,
    )


def _projected(prob: Problem, lo: Any, hi: Any, defined: bool, twin: str) -> Equilibrium:
    field = prob.field
    if field.guard_mode != "relative":
        return Equilibrium("open", "Eq. 5 at the target", "the absolute guard: continuity at 0 not covered")
    if field.rho_mode != "energy":
        return Equilibrium(
            "open",
            "Eq. 5 at the target",
            "rho = rho_scale |x|^2: continuity at 0 needs V >= m |x|^2 near the target, not proved; " + twin,
        )
    cont = "continuous at 0: |f| <= 2 |o| + rho_scale |x| / sqrt(gamma) (relative guard, rho = rho_scale V)"
    if field.center:
        return Equilibrium(
            "proved",
            "by construction: center=True gives o(x) = N(x) - N(0), so f(0) = o(0) = 0 "
            "(float64 model: exactly 0); " + cont,
            twin,
        )
    if defined and np.all(lo == 0) and np.all(hi == 0):
        return Equilibrium("proved", "interval of the twin's f at x = 0 (center=False); " + cont, "f(0) = 0 exactly")
    return Equilibrium("open", "center=False: f(0) = N(0), not exactly 0 in real arithmetic", twin)
