"""Falsification of Lyapunov certificates: search hard for counterexamples.

``audit(energy, field, domain)`` evaluates the conditions of a Lyapunov certificate on a
dense grid, refines the worst points with IPOPT, re-checks every counterexample in float64
with the original model and returns an :class:`AuditReport`. It is a search, not a proof:
when nothing is found the verdict says exactly that.

::

    import casadi as ca, numpy as np
    from lyapcert.verify import audit
    x = ca.SX.sym("x", 2)
    A = np.array([[-1.0, 2.0], [-2.0, -1.0]]); P = np.eye(2)
    V = ca.Function("V", [x], [x.T @ P @ x]); f = ca.Function("f", [x], [A @ x])
    report = audit(V, f, domain=([-1, -1], [1, 1]))
    print(report.to_text())
"""

from .audit import DEFAULTS, audit, domain_from_demos
from .conditions import CONDITIONS
from .report import VERDICT_FOUND, VERDICT_NONE, AuditReport, ConditionResult, Counterexample

__all__ = [
    "AuditReport",
    "CONDITIONS",
    "ConditionResult",
    "Counterexample",
    "DEFAULTS",
    "VERDICT_FOUND",
    "VERDICT_NONE",
    "audit",
    "domain_from_demos",
]
