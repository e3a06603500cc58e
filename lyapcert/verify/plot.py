"""The audit figure (2-D): V level sets, streamlines, counterexamples marked by condition."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import DimensionError

if TYPE_CHECKING:  # pragma: no cover
    from .report import AuditReport

#: Marker and colour of each condition's counterexamples.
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


def plot_report(report: "AuditReport", ax: Any = None, resolution: int = 150) -> Any:
    if report.dim != 2:
        raise DimensionError(f"AuditReport.plot draws 2-D audits only; this one has dimension {report.dim}")
    import matplotlib.colors as mcolors
    import matplotlib.patches as mpatches
    import matplotlib.pyplot as plt

    if ax is None:
        fig = plt.figure(figsize=(6.6, 5.4))
        ax = fig.add_subplot(111)
    lo, hi = np.asarray(report.lo, dtype=float), np.asarray(report.hi, dtype=float)
    if report._plot_terms is not None:
        xs, ys = np.linspace(lo[0], hi[0], resolution), np.linspace(lo[1], hi[1], resolution)
        X, Y = np.meshgrid(xs, ys)
        terms = report._plot_terms(np.stack([X.ravel(), Y.ravel()], axis=1))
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
    ax.add_patch(mpatches.Rectangle(lo, *(hi - lo), fill=False, ec="k", lw=0.8))
    ax.add_patch(mpatches.Circle((0.0, 0.0), report.r_min, fill=False, ec="white", ls="--", lw=1.2))
    ax.plot([], [], ls="--", color="grey", label=f"excluded ball r_min = {report.r_min:.3g}")
    ax.plot(0.0, 0.0, marker="x", color="black", ms=9, mew=2.2, ls="none", label="target")
    for name in report.conditions:
        cexs = report.results[name].counterexamples
        if not cexs:
            continue
        marker, colour = STYLES.get(name, ("o", "red"))
        P = np.array([c.point for c in cexs])
        ax.scatter(P[:, 0], P[:, 1], marker=marker, c=colour, s=46, edgecolors="white", linewidths=0.8, zorder=5,
                   label=f"{name} ({report.results[name].n_counterexamples})")
    pad = 0.02 * (hi - lo)
    ax.set_xlim(lo[0] - pad[0], hi[0] + pad[0])
    ax.set_ylim(lo[1] - pad[1], hi[1] + pad[1])
    ax.set_aspect("equal", adjustable="box")
    ax.legend(loc="best", fontsize=7, framealpha=0.75)
    ax.set_title(f"audit: {report.verdict}", fontsize=9)
    return ax
