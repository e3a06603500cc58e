"""Falsification of Lyapunov certificates: search hard for counterexamples.

``audit(energy, field, domain)`` evaluates the conditions of a Lyapunov certificate on a
dense grid, refines the worst points with IPOPT, re-checks every counterexample in float64
with the original model and returns an :class:`AuditReport`. It is a search, not a proof:
when nothing is found the verdict says exactly that.

``certify(energy, field, domain, r_min)`` is the proof: interval branch and bound over the
CasADi graph (:class:`IntervalFunction`, outward rounded), box by box over the domain minus
the ball ``|x| < r_min``; it returns a :class:`CertificateReport` whose verdict is
"certified on D minus B(r_min)" only when every box was proved.

``certify(V, f, domain=SublevelSet(c, within=box))`` proves ``{x in box : V(x) <= c}`` a region
of attraction (invariant, ``V > 0`` and ``Vdot < 0`` on it minus the ball), and
``largest_sublevel(V, f, box)`` finds the largest such ``c`` with the set's volume; both return
a :class:`SublevelReport`. ``from_torch(module, dim)`` turns a plain ``torch.nn.Module`` (the
peers' networks), and ``from_onnx(path)`` an ONNX file, into the CasADi function these take.

``certify_global(model)`` proves a projected field (Eq. 5 with the relative guard) globally
asymptotically stable on all of ``R^n``: it returns a :class:`GlobalCertificate` that lists
every obligation and how it was discharged, and says "globally asymptotically stable
(proved)" only when all were.

::

    import casadi as ca, numpy as np
    from lyapcert.verify import audit
    x = ca.SX.sym("x", 2)
    A = np.array([[-1.0, 2.0], [-2.0, -1.0]]); P = np.eye(2)
    V = ca.Function("V", [x], [x.T @ P @ x]); f = ca.Function("f", [x], [A @ x])
    report = audit(V, f, domain=([-1, -1], [1, 1]))
    print(report.to_text())
"""

from .audit import audit
from .audit_options import DEFAULTS
from .audit_report import VERDICT_FOUND, VERDICT_NONE, AuditReport, ConditionResult, Counterexample
from .certificate_report import VERDICT_CERTIFIED, CertificateReport
from .certify import certify
from .certify_global import VERDICT_GLOBAL, GlobalCertificate, Obligation, certify_global
from .conditions import CONDITIONS
from .domain import Box, SublevelSet, domain_from_demos
from .from_onnx import from_onnx
from .from_torch import from_torch
from .interval import COVERED_OPS, IntervalFunction, UnsupportedOpError, interval_eval
from .sublevel import certify_sublevel, largest_sublevel
from .sublevel_report import VERDICT_SUBLEVEL, SublevelReport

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
