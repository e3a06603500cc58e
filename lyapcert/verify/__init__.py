"""Verification of Lyapunov certificates: falsify, prove on a box, on a region of attraction and on R^n, convert.

The package is cut into rooms, one activity each; ``lyapcert.verify`` gathers their public
functions (import from here, not from the rooms):

* ``falsify/`` -- ``audit(energy, field, domain)`` evaluates the conditions of a Lyapunov
  certificate on a dense grid, refines the worst points with IPOPT, re-checks every
  counterexample in float64 and returns an :class:`AuditReport`. A search, not a proof: when
  nothing is found the verdict says exactly that.
* ``boxproof/`` -- ``certify(energy, field, domain, r_min)`` is the proof on a box: interval
  branch and bound over the CasADi graph (:class:`IntervalFunction`, outward rounded) over
  the domain minus the ball ``|x| < r_min``; it returns a :class:`CertificateReport` whose
  verdict is "certified on D minus B(r_min)" only when every box was proved.
* ``sublevel/`` -- ``certify_sublevel(V, f, SublevelSet(c, within=box))`` proves
  ``{x in box : V(x) <= c}`` a region of attraction and ``largest_sublevel(V, f, box)`` finds
  the largest such ``c`` with the set's volume; both return a :class:`SublevelReport`.
* ``globally/`` -- ``certify_global(model)`` proves a projected field (Eq. 5 with the relative
  guard) globally asymptotically stable on all of ``R^n``: a :class:`GlobalCertificate` lists
  every obligation and how it was discharged (each family's declared ``global_argument``, or
  the general search).
* ``convert/`` -- ``from_torch(module, dim)`` and ``from_onnx(path)`` turn a plain
  ``torch.nn.Module`` or an ONNX file into the CasADi function the verifiers take.
* ``core/`` -- what they share (problem, domain, binding, norms, boxes, bounders, report
  base, guards, preconditions of Eq. 9); ``interval/`` -- the outward-rounded arithmetic.
  ``core`` imports only ``interval``; the activities import only ``core`` and ``interval``
  (tests/cross/test_layout.py holds them to it).

::

    import casadi as ca, numpy as np
    from lyapcert.verify import audit
    x = ca.SX.sym("x", 2)
    A = np.array([[-1.0, 2.0], [-2.0, -1.0]]); P = np.eye(2)
    V = ca.Function("V", [x], [x.T @ P @ x]); f = ca.Function("f", [x], [A @ x])
    report = audit(V, f, domain=([-1, -1], [1, 1]))
    print(report.to_text())
"""

from .boxproof.proof import certify
from .boxproof.report import VERDICT_CERTIFIED, CertificateReport
from .convert.from_onnx import from_onnx
from .convert.from_torch import from_torch
from .core.domain import Box, SublevelSet, domain_from_demos
from .falsify.audit import audit
from .falsify.conditions import CONDITIONS
from .falsify.options import DEFAULTS
from .falsify.report import VERDICT_FOUND, VERDICT_NONE, AuditReport, ConditionResult, Counterexample
from .globally.proof import VERDICT_GLOBAL, GlobalCertificate, Obligation, certify_global
from .interval import COVERED_OPS, IntervalFunction, UnsupportedOpError, interval_eval
from .sublevel.proof import certify_sublevel, largest_sublevel
from .sublevel.report import VERDICT_SUBLEVEL, SublevelReport

__all__ = [
    "Box",
    "AuditReport",
    "CONDITIONS",
    "COVERED_OPS",
    "CertificateReport",
    "ConditionResult",
    "Counterexample",
    "DEFAULTS",
    "GlobalCertificate",
    "IntervalFunction",
    "Obligation",
    "SublevelReport",
    "SublevelSet",
    "UnsupportedOpError",
    "VERDICT_CERTIFIED",
    "VERDICT_FOUND",
    "VERDICT_GLOBAL",
    "VERDICT_NONE",
    "VERDICT_SUBLEVEL",
    "audit",
    "certify",
    "certify_global",
    "certify_sublevel",
    "domain_from_demos",
    "from_onnx",
    "from_torch",
    "interval_eval",
    "largest_sublevel",
]
