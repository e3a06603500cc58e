"""The 2-D figures of the reports: the audit (V level sets, streamlines, counterexamples by
condition) and the certificate (leaf boxes by status, counterexamples).

Both draw the box ``[lo, hi]`` with the excluded ball ``|x| < r_min`` dashed; a report is
read through its public fields only (``dim``, ``lo``, ``hi``, ``r_min``, ``verdict``, ...).
The verification runs in the model's training coordinates ``x_s = (x - target) / scale``;
given ``demos=`` (the :class:`~lyapcert.data.Demonstrations` the model was trained on), the
figures are drawn in the data's units, ``x = target + scale * x_s`` (the box and the leaves
stay boxes, the ball becomes the ellipse ``|(x - target) / scale| < r_min``, a circle for the
scalar ``scale``), with the demonstrations on top and axis labels in ``demos.units``. Without
``demos`` they are drawn in training coordinates, target at 0, and the axis labels say so.
The look (fonts, colours, legend below the axes) is :mod:`lyapcert.plotting.style`'s.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from ...errors import DimensionError
from ...plotting.energy import draw_energy, energy_colorbar
from ...plotting.style import (
    COLOURS,
    FIELD_STYLE,
    axes_or_new,
    draw_demonstrations,
    draw_target,
    field_legend_entry,
    label_axes,
    legend_below,
    styled,
    units_of,
)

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
#: Size (inches) of the audit and certificate figures.
REPORT_SIZE = (6.6, 6.0)


class Frame:
    """Where a report's training coordinates are drawn: in the data's units (``demos``
    given: ``x = target + scale * x_s``) or as they are (``demos=None``)."""

    def __init__(self, demos: Any, dim: int) -> None:
        if demos is not None and demos.dim != dim:
            raise DimensionError(f"demos= has dimension {demos.dim}; the report's is {dim}")
        self.demos = demos
        self.scale = np.ones(dim) if demos is None else np.broadcast_to(np.asarray(demos.scale, float), (dim,))
        self.origin = np.zeros(dim) if demos is None else np.asarray(demos.target, float)

    def points(self, P: Any) -> np.ndarray:
        """Points ``(..., n)`` of training coordinates in the drawn coordinates
        (:meth:`~lyapcert.data.Demonstrations.from_scaled`)."""
        return np.asarray(P, dtype=float) if self.demos is None else self.demos.from_scaled(P)

    def vectors(self, F: np.ndarray) -> np.ndarray:
        """Velocities ``(..., n)`` of training coordinates in the drawn coordinates
        (:meth:`~lyapcert.data.Demonstrations.velocity_from_scaled`)."""
        return np.asarray(F, dtype=float) if self.demos is None else self.demos.velocity_from_scaled(F)

    def label(self, ax: Any) -> None:
        label_axes(ax, units_of(self.demos), scaled=self.demos is None)


def _xy(p: np.ndarray) -> tuple[float, float]:
    """A 2-D point as matplotlib's patches take it."""
    return float(p[0]), float(p[1])


def _axes(report: Any, ax: Any, what: str) -> tuple[Any, np.ndarray, np.ndarray]:
    """``(ax, lo, hi)``: ``ax`` or a new figure's axes, after checking the report is 2-D."""
    if report.dim != 2:
        raise DimensionError(f"{type(report).__name__}.plot draws 2-D {what} only; this one has dimension {report.dim}")
    return axes_or_new(ax, REPORT_SIZE), np.asarray(report.lo, dtype=float), np.asarray(report.hi, dtype=float)


def _draw_domain(ax: Any, frame: Frame, lo: np.ndarray, hi: np.ndarray, r_min: float, ball: str, legend: str) -> None:
    """The box outlined and the excluded ball dashed (edge colour ``ball``, legend colour ``legend``)."""
    import matplotlib.patches as mpatches

    blo, bhi = frame.points(lo), frame.points(hi)
    ax.add_patch(mpatches.Rectangle(_xy(blo), *(bhi - blo), fill=False, ec=COLOURS["box"], lw=0.8))
    ax.plot([], [], color=COLOURS["box"], lw=0.8, label="verified box")
    width, height = 2.0 * r_min * frame.scale
    ax.add_patch(mpatches.Ellipse(_xy(frame.origin), width, height, fill=False, ec=ball, ls="--", lw=1.0, zorder=5))
    if frame.demos is None:
        text = f"excluded ball r_min = {r_min:.3g}"
    else:
        radius = " x ".join(dict.fromkeys(f"{r_min * s:.3g}" for s in frame.scale))  # one value for a scalar scale
        text = f"excluded ball: radius {radius} {units_of(frame.demos) or ''}".rstrip() + f" (r_min = {r_min:.3g})"
    ax.plot([], [], ls="--", color=legend, label=text)


def _finish(ax: Any, frame: Frame, lo: np.ndarray, hi: np.ndarray, title: str) -> Any:
    """Demonstrations and target on top, limits, labels, title, the legend below."""
    if frame.demos is not None:
        draw_demonstrations(ax, frame.demos.positions)
    draw_target(ax, _xy(frame.origin))
    blo, bhi = frame.points(lo), frame.points(hi)
    pad = 0.02 * (bhi - blo)
    ax.set_xlim(blo[0] - pad[0], bhi[0] + pad[0])
    ax.set_ylim(blo[1] - pad[1], bhi[1] + pad[1])
    ax.set_aspect("equal", adjustable="box")
    frame.label(ax)
    ax.set_title(title)
    legend_below(ax, max_columns=3)
    return ax


def _draw_model(
    ax: Any,
    frame: Frame,
    terms_at: Callable[[np.ndarray], dict[str, np.ndarray]],
    lo: np.ndarray,
    hi: np.ndarray,
    resolution: int,
) -> None:
    """Filled level sets of ``V`` at its quantiles and, with a field, its streamlines."""
    xs, ys = np.linspace(lo[0], hi[0], resolution), np.linspace(lo[1], hi[1], resolution)
    X, Y = np.meshgrid(xs, ys)
    terms = terms_at(np.stack([X.ravel(), Y.ravel()], axis=1))
    V = terms["V"].reshape(X.shape)
    G = frame.points(np.stack([X, Y], -1))
    if np.isfinite(V).any():
        energy_colorbar(draw_energy(ax, G[..., 0], G[..., 1], V, alpha=0.9), ax)
    if "f" in terms:
        F = frame.vectors(terms["f"].reshape(*X.shape, 2))
        F = np.where(np.isfinite(F), F, 0.0)
        ax.streamplot(G[0, :, 0], G[:, 0, 1], F[..., 0], F[..., 1], zorder=3, **FIELD_STYLE)
        field_legend_entry(ax, "field (streamlines)")


@styled
def plot_audit(report: Any, ax: Any = None, resolution: int = 150, demos: Any = None) -> Any:
    """The figure of an :class:`~lyapcert.verify.AuditReport` (see :meth:`AuditReport.plot`):
    in the data's units with the demonstrations given ``demos``, else in training coordinates."""
    ax, lo, hi = _axes(report, ax, "audits")
    frame = Frame(demos, report.dim)
    if report.model_terms is not None:
        _draw_model(ax, frame, report.model_terms, lo, hi, resolution)
    _draw_domain(ax, frame, lo, hi, report.r_min, ball="white", legend="grey")
    for name in report.conditions:
        cexs = report.results[name].counterexamples
        if not cexs:
            continue
        marker, colour = STYLES.get(name, ("o", "red"))
        P = frame.points(np.array([c.point for c in cexs]))
        ax.scatter(
            P[:, 0],
            P[:, 1],
            marker=marker,
            c=colour,
            s=46,
            edgecolors="white",
            linewidths=0.8,
            zorder=7,
            label=f"{name} ({report.results[name].n_counterexamples})",
        )
    return _finish(ax, frame, lo, hi, f"audit: {report.verdict}")


@styled
def plot_certificate(report: Any, statuses: tuple[str, ...], ax: Any = None, demos: Any = None) -> Any:
    """The figure of a :class:`~lyapcert.verify.CertificateReport` (see :meth:`CertificateReport.plot`);
    ``statuses``: the names of the leaf status codes (``report.leaves["status"]``); in the
    data's units with the demonstrations given ``demos``, else in training coordinates."""
    import matplotlib.patches as mpatches
    from matplotlib.collections import PatchCollection

    ax, lo, hi = _axes(report, ax, "certificates")
    frame = Frame(demos, report.dim)
    if report.leaves is not None:
        L, H = frame.points(report.leaves["lo"]), frame.points(report.leaves["hi"])
        S = np.asarray(report.leaves["status"])
        for code, name in enumerate(statuses):
            sel = np.flatnonzero(S == code)
            if not sel.size:
                continue
            rects = [mpatches.Rectangle(L[i], *(H[i] - L[i])) for i in sel]
            ax.add_collection(
                PatchCollection(rects, facecolor=STATUS_COLOURS[name], edgecolor="k", linewidth=0.15, alpha=0.8)
            )
            ax.plot([], [], "s", color=STATUS_COLOURS[name], label=f"{name} ({sel.size} boxes)")
    else:
        for ob in report.open_boxes:
            blo, bhi = frame.points(ob.lo), frame.points(ob.hi)
            ax.add_patch(mpatches.Rectangle(_xy(blo), *(bhi - blo), fc=STATUS_COLOURS["undecided"], ec="k", lw=0.2))
    _draw_domain(ax, frame, lo, hi, report.r_min, ball="k", legend="k")
    if report.counterexamples:
        P = frame.points(np.array([c.point for c in report.counterexamples]))
        ax.scatter(
            P[:, 0], P[:, 1], marker="x", c="k", s=30, zorder=7, label=f"counterexamples ({report.n_counterexamples})"
        )
    return _finish(ax, frame, lo, hi, f"certify: {report.verdict}")
