"""The 2-D figures of the reports: the audit (V level sets, streamlines, counterexamples by
condition) and the certificate (leaf boxes by status, counterexamples).

Both draw on the box ``[lo, hi]`` with the excluded ball ``|x| < r_min`` dashed; a report is
read through its public fields only (``dim``, ``lo``, ``hi``, ``r_min``, ``verdict``, ...).
"""

from __future__ import annotations

from typing import Any, Callable

import numpy as np

from ..errors import DimensionError

#: Marker and colour of each condition's counterexamples in the audit figure.
STYLES = {
    "positivity": ("v", "#d62728"),
    "decrease": ("^", "#ff7f0e"),
    "critical_point": ("o", "#e377c2"),
    "guard": ("s", "#8c564b"),
    "equilibrium": ("X", "#000000"),
    "local_positivity": ("D", "#9467bd"),
    "growth": ("P", "#7f7f7f"),
    "finite": ("*", "#17becf"),
}
#: Face colour of the certificate's leaves by status name.
STATUS_COLOURS = {"proved": "#2ca02c", "excluded": "#bbbbbb", "undecided": "#ff9f1c", "refuted": "#d62728"}


def _axes(report: Any, ax: Any, what: str, figsize: tuple[float, float]) -> tuple[Any, np.ndarray, np.ndarray]:
    """``(ax, lo, hi)``: ``ax`` or a new figure's axes, after checking the report is 2-D."""
    if report.dim != 2:
        raise DimensionError(f"{type(report).__name__}.plot draws 2-D {what} only; this one has dimension {report.dim}")
    import matplotlib.pyplot as plt

    if ax is None:
        ax = plt.figure(figsize=figsize).add_subplot(111)
    return ax, np.asarray(report.lo, dtype=float), np.asarray(report.hi, dtype=float)


def _draw_domain(ax: Any, lo: np.ndarray, hi: np.ndarray, r_min: float, ball: str, ball_lw: float, legend: str) -> None:
    """The box outlined and the excluded ball dashed (edge colour ``ball``, legend colour ``legend``)."""
    import matplotlib.patches as mpatches

    ax.add_patch(mpatches.Rectangle(lo, *(hi - lo), fill=False, ec="k", lw=0.8))
    ax.add_patch(mpatches.Circle((0.0, 0.0), r_min, fill=False, ec=ball, ls="--", lw=ball_lw))
    ax.plot([], [], ls="--", color=legend, label=f"excluded ball r_min = {r_min:.3g}")


def _finish(ax: Any, lo: np.ndarray, hi: np.ndarray, title: str) -> Any:
    pad = 0.02 * (hi - lo)
    ax.set_xlim(lo[0] - pad[0], hi[0] + pad[0])
    ax.set_ylim(lo[1] - pad[1], hi[1] + pad[1])
    ax.set_aspect("equal", adjustable="box")
    ax.legend(loc="best", fontsize=7, framealpha=0.75)
    ax.set_title(title, fontsize=9)
    return ax


def _draw_model(ax: Any, terms_at: Callable[[np.ndarray], dict[str, np.ndarray]], lo: np.ndarray, hi: np.ndarray,
                resolution: int) -> None:
    """Filled level sets of ``V`` at its quantiles and, with a field, its streamlines."""
    import matplotlib.colors as mcolors

    xs, ys = np.linspace(lo[0], hi[0], resolution), np.linspace(lo[1], hi[1], resolution)
    X, Y = np.meshgrid(xs, ys)
    terms = terms_at(np.stack([X.ravel(), Y.ravel()], axis=1))
    V = terms["V"].reshape(X.shape)
    finite = np.isfinite(V)
    if finite.any():
        levels = np.unique(np.quantile(V[finite], np.linspace(0.0, 1.0, 26)))
        if levels.size < 2:
            levels = np.array([V[finite].min(), V[finite].min() + 1.0])
        norm = mcolors.BoundaryNorm(levels, ncolors=256)
        cs = ax.contourf(X, Y, np.where(finite, V, np.nan), levels=levels, cmap="viridis", norm=norm, alpha=0.9)
        ax.contour(X, Y, np.where(finite, V, np.nan), levels=levels[::2], colors="k", linewidths=0.3, alpha=0.5)
        bar = ax.figure.colorbar(cs, ax=ax, label="V (levels at quantiles)", shrink=0.8)
        bar.ax.tick_params(labelsize=7)
    if "f" in terms:
        F = terms["f"].reshape(*X.shape, 2)
        F = np.where(np.isfinite(F), F, 0.0)
        ax.streamplot(xs, ys, F[..., 0], F[..., 1], color=(1.0, 1.0, 1.0, 0.75), density=1.0, linewidth=0.6, arrowsize=0.6)


def plot_audit(report: Any, ax: Any = None, resolution: int = 150) -> Any:
    """The figure of an :class:`~lyapcert.verify.AuditReport` (see :meth:`AuditReport.plot`)."""
    ax, lo, hi = _axes(report, ax, "audits", (6.6, 5.4))
    if report.model_terms is not None:
        _draw_model(ax, report.model_terms, lo, hi, resolution)
    _draw_domain(ax, lo, hi, report.r_min, ball="white", ball_lw=1.2, legend="grey")
    ax.plot(0.0, 0.0, marker="x", color="black", ms=9, mew=2.2, ls="none", label="target")
    for name in report.conditions:
        cexs = report.results[name].counterexamples
        if not cexs:
            continue
        marker, colour = STYLES.get(name, ("o", "red"))
        P = np.array([c.point for c in cexs])
        ax.scatter(P[:, 0], P[:, 1], marker=marker, c=colour, s=46, edgecolors="white", linewidths=0.8, zorder=5,
                   label=f"{name} ({report.results[name].n_counterexamples})")
    return _finish(ax, lo, hi, f"audit: {report.verdict}")


def plot_certificate(report: Any, statuses: tuple[str, ...], ax: Any = None) -> Any:
    """The figure of a :class:`~lyapcert.verify.CertificateReport` (see :meth:`CertificateReport.plot`);
    ``statuses``: the names of the leaf status codes (``report.leaves["status"]``)."""
    import matplotlib.patches as mpatches
    from matplotlib.collections import PatchCollection

    ax, lo, hi = _axes(report, ax, "certificates", (6.4, 5.4))
    if report.leaves is not None:
        L, H, S = report.leaves["lo"], report.leaves["hi"], np.asarray(report.leaves["status"])
        for code, name in enumerate(statuses):
            sel = np.flatnonzero(S == code)
            if not sel.size:
                continue
            rects = [mpatches.Rectangle(L[i], *(H[i] - L[i])) for i in sel]
            ax.add_collection(PatchCollection(rects, facecolor=STATUS_COLOURS[name], edgecolor="k", linewidth=0.15, alpha=0.8))
            ax.plot([], [], "s", color=STATUS_COLOURS[name], label=f"{name} ({sel.size} boxes)")
    else:
        for ob in report.open_boxes:
            ax.add_patch(mpatches.Rectangle(ob.lo, ob.hi[0] - ob.lo[0], ob.hi[1] - ob.lo[1], fc=STATUS_COLOURS["undecided"], ec="k", lw=0.2))
    _draw_domain(ax, lo, hi, report.r_min, ball="k", ball_lw=0.8, legend="k")
    if report.counterexamples:
        P = np.array([c.point for c in report.counterexamples])
        ax.scatter(P[:, 0], P[:, 1], marker="x", c="k", s=30, zorder=5, label=f"counterexamples ({report.n_counterexamples})")
    return _finish(ax, lo, hi, f"certify: {report.verdict}")
