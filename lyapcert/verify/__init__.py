"""Falsification of Lyapunov certificates: search hard for counterexamples.

``audit(energy, field, domain)`` evaluates the conditions of a Lyapunov certificate on a
dense grid, refines the worst points with IPOPT, re-checks every counterexample in float64
with the original model and returns an :class:`AuditReport`. It is a search, not a proof:
when nothing is found the verdict says exactly that.

``certify(energy, field, domain, r_min)`` is the proof: interval branch and bound over the
CasADi graph (:class:`IntervalFunction`, outward rounded), box by box over the domain minus
the ball ``|x| < r_min``; it returns a :class:`CertificateReport` whose verdict is
"certified on D minus B(r_min)" only when every box was proved.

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
from .conditions import CONDITIONS
from .domain import domain_from_demos
from .interval import COVERED_OPS, IntervalFunction, UnsupportedOpError, interval_eval

__all__ = [
    "AuditReport",
    "CONDITIONS",
    "COVERED_OPS",
    "CertificateReport",
    "ConditionResult",
    "Counterexample",
    "DEFAULTS",
    "IntervalFunction",
    "UnsupportedOpError",
    "VERDICT_CERTIFIED",
    "VERDICT_FOUND",
    "VERDICT_NONE",
    "audit",
    "certify",
    "domain_from_demos",
    "interval_eval",
]
