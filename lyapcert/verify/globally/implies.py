"""What a proved global certificate implies, for the routes of the box and sublevel proofs.

A :class:`~lyapcert.verify.GlobalCertificate` whose every obligation is proved says, for the
function the CasADi twin computes in real arithmetic with the model's float64 weights (the
statement the box and sublevel proofs make too):

* ``positive_definite``: ``V(0) = 0 < V(x)`` for every ``x != 0``;
* ``decrease`` (Eq. 9 from ``positive_definite``, ``guard_inactive`` and ``guard``):
  ``Vdot = gradV . f <= -rho(x) < 0`` for every ``x != 0``, with the field's own relative guard
  ``gamma V^2 / |x|^2`` and its ``rho`` (``rho_scale V`` or ``rho_scale |x|^2``);
* ``radially_unbounded``, ``equilibrium`` (``f(0) = 0``, ``f`` continuous at the target),
  ``smoothness`` (``V`` in C1 away from the target) and ``binding`` (the model as called equals
  its twin on samples ``|x|`` log-uniform in ``[rho0, rho_inf]``): the target is globally
  asymptotically stable.

It is about the model at hand only when :func:`unusable` finds nothing: the field is lyapcert's
projected :class:`~lyapcert.dynamics.StableDynamics` on the certified energy itself
(:func:`~lyapcert.verify.core.preconditions.projected_field_check`: same object, no override,
hook or patch), the certificate is proved with every obligation of :data:`REQUIRED` proved and
none open or refuted (a ``conversion`` obligation, always open, excludes it), its
``model_sha256`` is the model's, its dimension the model's and its ``gamma`` the field's relative
guard. :func:`global_route` makes the certificate (or checks a given one) and says whether it
applies; what follows from it for a box or a sublevel set is argued where it is used
(:mod:`lyapcert.verify.boxproof.route`, :mod:`lyapcert.verify.sublevel.proof`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from typing import Any

from ...errors import InvalidInputError
from ..core.preconditions import projected_field_check
from ..core.problem import Problem
from ..core.report_base import binding, check_binding
from .families import exact_family
from .proof import VERDICT_GLOBAL, GlobalCertificate, certify_global

#: The obligations a global certificate must hold, all proved, for the route: what the
#: implications use (module docstring).
REQUIRED = (
    "binding",
    "guard",
    "equilibrium",
    "smoothness",
    "positive_definite",
    "radially_unbounded",
    "guard_inactive",
    "decrease",
)
#: The global proof's own time budget when a route makes it (its general search, for energies
#: no family argument covers): at most this, and at most the caller's ``time_limit``.
GLOBAL_TIME_LIMIT = 30.0


@dataclasses.dataclass
class GlobalRoute:
    """What the global route found: ``certificate`` (the proved global certificate the verdict
    rests on, or ``None``: the box engine decides), and ``summary``, the report's ``global_route``
    (``taken``, ``reason``, and, when a certificate was made or given, its verdict, hash,
    obligations)."""

    certificate: GlobalCertificate | None
    summary: dict[str, Any]


def obligations_sha256(cert: GlobalCertificate) -> str:
    """SHA-256 of the certificate's obligations as JSON (keys sorted): what the route rests on."""
    text = json.dumps([o.as_dict() for o in cert.obligations], sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def unusable(cert: GlobalCertificate, prob: Problem) -> str:
    """Why the proved-looking ``cert`` does not imply the box statement for ``prob``, or ``""``."""
    status = {o.name: o.status for o in cert.obligations}
    if not (cert.proved and cert.verdict == VERDICT_GLOBAL):
        return f"the global proof does not hold ({cert.verdict})"
    missing = [name for name in REQUIRED if status.get(name) != "proved"]
    if missing or "conversion" in status or any(s != "proved" for s in status.values()):
        return f"the global certificate does not prove {', '.join(missing) or 'all its obligations'}"
    if cert.dim != prob.n:
        return f"the global certificate is about dimension {cert.dim}, the model has {prob.n}"
    guard = prob.guard
    if guard is None or guard.mode != "relative" or cert.gamma != guard.value:
        return f"the global certificate's gamma {cert.gamma:g} is not the field's relative guard ({guard})"
    own = binding(prob.energy, prob.field)["model_sha256"]
    if own is None or cert.model_sha256 != own:
        return "the global certificate is not about these weights (model_sha256 differs)"
    return ""


def global_route(prob: Problem, opt: dict[str, Any], given: Any) -> GlobalRoute:
    """Try the route (module docstring): the global certificate ``given`` (checked) or a fresh
    :func:`~lyapcert.verify.certify_global` of the field (with the caller's ``seed`` and at most
    its ``time_limit``), when ``opt["global_route"]`` and Eq. 9's field is the certified energy's.

    Raises:
        InvalidInputError: ``given`` is not a GlobalCertificate.
        StaleReportError: ``given`` is about other weights than the model's.
    """
    if given is not None and not isinstance(given, GlobalCertificate):
        raise InvalidInputError(
            f"global_certificate must be a GlobalCertificate (certify_global(model) or GlobalCertificate.load); "
            f"got {type(given).__name__}"
        )
    if not opt["global_route"]:
        return GlobalRoute(None, {"taken": False, "reason": "global_route=False: the engine alone decides"})
    ok, why = projected_field_check(prob) if prob.has_field else (False, "no field (positivity alone)")
    if not ok:
        return GlobalRoute(None, {"taken": False, "reason": f"not lyapcert's projected field on this energy: {why}"})
    family = exact_family(prob.energy) if prob.torch_energy else None
    if given is None and getattr(family, "global_argument", None) is None:  # never proved: not worth its time
        return GlobalRoute(
            None,
            {
                "taken": False,
                "reason": "the energy is no registered family with a global argument: certify_global's general "
                "search leaves |x| < rho0 and |x| > rho_inf open, so it never proves",
            },
        )
    if given is not None:
        check_binding(
            given.model_sha256, binding(prob.energy, prob.field)["model_sha256"], "global_certificate", "certify_global"
        )
        cert = given
    else:
        limit = min(GLOBAL_TIME_LIMIT, opt["time_limit"])
        cert = certify_global((prob.energy, prob.field), time_limit=limit, seed=opt["seed"])
    why = unusable(cert, prob)
    summary = {
        "taken": not why,
        "reason": why
        or "certify_global proved global asymptotic stability (positive_definite and decrease on R^n minus the target)",
        "reused": given is not None,
        "verdict": cert.verdict,
        "format": cert.FORMAT,
        "model_sha256": cert.model_sha256,
        "obligations": [{"name": o.name, "status": o.status, "method": o.method} for o in cert.obligations],
        "obligations_sha256": obligations_sha256(cert),
        "seconds": float(cert.seconds),
    }
    return GlobalRoute(None if why else cert, summary)
