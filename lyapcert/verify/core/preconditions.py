"""What the certifiers check about their inputs before any proof (issue 25).

* **Eq. 9 applies** (:func:`projected_field_check`): the field is lyapcert's projected field
  on the certified energy, unmodified, with ``rho_scale`` and ``guard`` above rounding.
* **The energy is C1 where the argument needs it** (:func:`smoothness_check`). Lyapunov's
  theorem as the certifiers use it reads ``Vdot = gradV . f`` along solutions, which needs
  ``gradV`` continuous; and the projected field of Eq. 5 contains ``gradV``, so a field built
  on an energy that is only C0 (REF with ``activation="relu"``: ``gradV`` jumps) is itself
  discontinuous, its solutions are not classical, and neither Eq. 9 nor a bound of
  ``gradV . f`` proves a decrease along them: such a field is refused. The claim read is the
  instance's own (:attr:`lyapcert.energies.Energy.smoothness`, derived from its options); a
  C0 energy with a continuous field of another kind is left to the direct route, whose
  interval of ``gradV . f`` holds every element of Clarke's generalised gradient (the
  nonsmooth Lyapunov theorem for a locally Lipschitz ``V``), and the report says so. An
  energy that is not a lyapcert :class:`~lyapcert.energies.Energy` makes no claim; a user's
  Energy subclass's claim is its own declaration, named in the report.
* **A converted function computes what its source does on the certified domain**
  (:func:`recheck_conversions`). :func:`~lyapcert.verify.from_torch` and
  :func:`~lyapcert.verify.from_onnx` check the rebuilt function on a sample of their own
  ``check_box``; a misread that vanishes there but not on the certified box would be proved.
  So the converted energy and field are re-checked against their source at
  :data:`RECHECK_POINTS` random points of the box to be certified (a sublevel set's bounding
  box), and a mismatch is a refusal naming the point, never a verdict.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ...dynamics import RHO_MODES, StableDynamics
from ...energies import Energy, at_least
from ...errors import InvalidInputError, LyapcertError, MissingCapabilityError
from .binding import field_modifications, nonfinite_tensors
from .conversion_check import RECHECK_ATTRIBUTE, recheck
from .problem import Problem

#: Below this ``rho_scale`` Eq. 9 is not used: the float64 field's ``Vdot = -rho + O(u (|o||gradV| + rho))``
#: leaves ``rho`` under a million ulps of the terms it is computed from (see :func:`float64_margin`).
RHO_SCALE_MIN = 1e-10
#: Points at which a converted energy or field is re-checked against its source on the certified box.
RECHECK_POINTS = 1024


def projected_field_check(prob: Problem) -> tuple[bool, str]:
    """Whether Eq. 9 applies: a StableDynamics on the certified energy, as lyapcert defines it.

    Returns ``(ok, reason)``; ``reason`` says why not.
    """
    if not prob.has_field:
        return False, "no field"
    if not prob.torch_field:
        return False, "the field is not a lyapcert StableDynamics"
    f = prob.field
    if f.energy is not prob.energy:
        return False, "the field projects onto a different energy than the one certified"
    for meth in ("forward", "terms", "terms_points", "to_casadi", "rho", "nominal", "denominator", "guard_term"):
        if getattr(type(f), meth) is not getattr(StableDynamics, meth):
            return False, f"{type(f).__name__} overrides StableDynamics.{meth}, so Eq. 5 may not be what it computes"
    changed = field_modifications(f)
    if changed:
        return False, "the field is modified (" + "; ".join(changed) + "), so Eq. 5 may not be what it computes"
    if prob.guard is None or not (f.rho_scale > 0 and f.guard > 0 and f.rho_mode in RHO_MODES):
        return False, "rho_scale and guard must be > 0"
    if f.rho_scale < RHO_SCALE_MIN:
        return False, (
            f"rho_scale = {f.rho_scale:g} < {RHO_SCALE_MIN:g}: float64 rounding of Eq. 5 can exceed rho, so "
            "Eq. 9's real-arithmetic identity says little about the float64 field"
        )
    return True, ""


def smoothness_of(energy: Any) -> tuple[str | None, str]:
    """``(smoothness, who says so)`` of an energy: a lyapcert Energy's own claim, else ``(None, ...)``."""
    if isinstance(energy, Energy):
        act = energy.config.get("activation")
        return energy.smoothness, (
            f"{type(energy).__name__}.smoothness = {energy.smoothness!r}, the instance's own claim "
            "from its options" + ("" if act is None else f" (activation = {act!r})")
        )
    return None, "no smoothness claim (not a lyapcert Energy)"


def smoothness_check(prob: Problem, who: str) -> list[str]:
    """Refuse a decrease proof that needs C1 where the energy is not (module docstring); the
    notes for the report otherwise.

    Raises:
        MissingCapabilityError: the field is a StableDynamics on an energy that is only C0.
    """
    notes: list[str] = []
    if not prob.has_field:
        return notes
    if prob.torch_field:
        s, said = smoothness_of(prob.field.energy)
        if s is not None and not at_least(s, "C1"):
            raise MissingCapabilityError(
                f"{who}: the field is Eq. 5 on an energy that is only {s} ({said}): gradV jumps, so the field does, "
                "and no decrease along its solutions follows from Eq. 9 or from gradV . f; certify V > 0 alone "
                f"(field=None), or refit with a smooth activation (e.g. activation='tanh')"
            )
    s, said = smoothness_of(prob.energy)
    if s is not None and not at_least(s, "C1"):
        notes.append(
            f"smoothness: V is only {s} ({said}); the decrease is proved for every element of the interval "
            "of gradV, which holds Clarke's generalised gradient (nonsmooth Lyapunov theorem, V locally Lipschitz)"
        )
    elif s is not None:
        notes.append(f"smoothness: V in C1 away from the target ({said})")
    return notes


def converted(prob: Problem) -> list[tuple[str, Any]]:
    """``(what, function)`` for the energy and field that carry a converter's check."""
    return [
        (what, obj)
        for what, obj in (("energy", prob.energy), ("field", prob.field))
        if obj is not None and getattr(obj, RECHECK_ATTRIBUTE, None) is not None
    ]


def recheck_conversions(
    prob: Problem, lo: np.ndarray, hi: np.ndarray, who: str, points: int = RECHECK_POINTS, seed: int = 1
) -> list[str]:
    """Re-check the converted energy and field on the box ``[lo, hi]`` (module docstring);
    the report's notes.

    Raises:
        InvalidInputError: a converted function differs from its source at a point of the box.
    """
    notes = []
    for what, fn in converted(prob):
        box = f"[{', '.join(f'{v:.4g}' for v in lo)}] .. [{', '.join(f'{v:.4g}' for v in hi)}]"
        try:
            recheck(fn, (np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)), points=points, seed=seed)
        except LyapcertError as exc:
            raise InvalidInputError(
                f"{who}: the converted {what} was re-checked against its source on the box {box} "
                f"before any proof: {exc}; nothing is certified (convert it again with "
                "check_box set to this box to see the point, and report the misread op)"
            ) from exc
        notes.append(
            f"conversion: the converted {what} equals its source at {points} random points of the box {box} "
            "(a sample: the op-by-op reading is the argument)"
        )
    return notes


def refuse_nonfinite_weights(prob: Problem) -> None:
    """Raise if any weight of the energy or the field is NaN or inf (a diverged training)."""
    bad = nonfinite_tensors(prob.energy, prob.field)
    if bad:
        shown = ", ".join(bad[:5]) + (f" and {len(bad) - 5} more" if len(bad) > 5 else "")
        raise InvalidInputError(
            f"the model has non-finite weights ({shown}); a certificate of it would be about "
            "numbers it does not compute"
        )
