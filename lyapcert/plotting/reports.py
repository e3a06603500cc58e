"""The figures of the verification reports as Matplotlib Figures: the audit
(``audit.png``) and the certificate (``certificate.png``) that ``lyapcert audit`` writes.

Both are drawn by the report's own ``plot`` method (:meth:`lyapcert.verify.AuditReport.plot`,
:meth:`lyapcert.verify.CertificateReport.plot`; the drawing is :mod:`lyapcert.verify.core.plot`):
with ``demos=`` in the data's units with the demonstrations drawn (the verification itself
ran in training coordinates; only the drawing is mapped), without it in the training
coordinates ``(x - target) / scale``, target at 0.
"""

from __future__ import annotations

from typing import Any

from matplotlib.figure import Figure

from .style import finish_figure


def audit_figure(report: Any, demos: Any = None, *, resolution: int = 150) -> Figure:
    """The figure of an :class:`~lyapcert.verify.AuditReport`: ``V``'s level sets and the
    field's streamlines (when the report still holds the model), the box, the excluded ball
    and the counterexamples by condition; in the data's units with the demonstrations when
    ``demos`` (the audited run's :class:`~lyapcert.data.Demonstrations`) is given."""
    return finish_figure(report.plot(demos=demos, resolution=resolution).figure)


def certificate_figure(report: Any, demos: Any = None) -> Figure:
    """The figure of a :class:`~lyapcert.verify.CertificateReport` (or a sublevel-set
    certificate): the leaf boxes coloured by status, the excluded ball and the
    counterexamples; in the data's units with the demonstrations when ``demos`` is given."""
    return finish_figure(report.plot(demos=demos).figure)
