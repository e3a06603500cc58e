"""Figures of the demonstrations alone, before any training: which samples an energy's
gradient aligns with (the paper's Figs. 1 and 9) and radial contradictions (Fig. 2).

These are the figures ``lyapcert diagnose`` writes (``alignment_map.png``,
``radial_contradiction.png``); both are drawn in the data's units (``demos.units``).
"""

from __future__ import annotations

from typing import Any

import matplotlib.patches as mpatches
import numpy as np
from matplotlib.collections import PathCollection
from matplotlib.figure import Figure

from ..analysis.alignment import energy_alignment
from ..analysis.radial import demo_contradictions
from .style import (
    COLOURS,
    axes_or_new,
    draw_demonstrations,
    draw_target,
    finish_figure,
    label_axes,
    legend_below,
    styled,
    units_of,
)

#: Size (inches) of the diagnose figures.
DIAGNOSE_SIZE = (6.4, 5.4)


@styled
def plot_alignment_map(demos: Any, energy: Any = None, *, ax: Any = None, title: str | None = None) -> Any:
    """Each demonstration sample marked aligned (``gradV . xi_dot < 0``, green) or violating
    (red), as in the paper's Figs. 1 and 9; ``energy=None`` is the fixed ``V = xi^T xi``.

    Samples are drawn in the data's units (the first two coordinates of higher-dimensional
    data); the energy is evaluated in training coordinates. Samples with zero velocity carry
    no direction and are left out (counted in the legend). The legend sits below the axes.

    Returns:
        the axes (a new figure's when ``ax`` is None).
    """
    ax = axes_or_new(ax, DIAGNOSE_SIZE)
    X, Xdot = demos.stacked(scaled=True)
    al = energy_alignment(energy, X, Xdot)
    P = demos.from_scaled(X)
    bad = al.used & ~al.aligned
    ax.scatter(
        *P[al.aligned].T[:2],
        s=5,
        color=COLOURS["aligned"],
        linewidths=0,
        zorder=3,
        label=f"aligned, gradV . velocity < 0 ({100 * (1 - al.violating_share):.1f}%)",
    )
    ax.scatter(
        *P[bad].T[:2],
        s=5,
        color=COLOURS["violating"],
        linewidths=0,
        zorder=3,
        label=f"violating ({100 * al.violating_share:.1f}%)",
    )
    if al.n_excluded:
        ax.scatter(
            *P[~al.used].T[:2],
            s=5,
            color="0.6",
            linewidths=0,
            zorder=3,
            label=f"zero velocity, left out ({al.n_excluded})",
        )
    draw_target(ax, demos.target[:2])
    ax.set_aspect("equal", adjustable="datalim")
    label_axes(ax, units_of(demos))
    name = "V = x^T x" if energy is None else type(energy).__name__
    ax.set_title(title or f"{demos.name}: alignment with {name} (E1 {al.e1:.3f}, E2 {al.e2:.3f})")
    legend = legend_below(ax, max_columns=2)
    for handle in legend.legend_handles:  # the samples' dots, legible in the legend
        if isinstance(handle, PathCollection):
            handle.set_sizes([24.0])
    return ax


@styled
def plot_radial_contradiction(demos: Any, demo: int | None = None, *, ax: Any = None, title: str | None = None) -> Any:
    """A demonstration with its worst radial-contradiction witness pair (the paper's Fig. 2).

    ``demo`` (default: the one with the worst ratio) is drawn in the demonstrations' style,
    the others thin grey; the witness pair ``P_A`` (earlier, green) and ``P_B`` (later, red)
    lie on one ray from the target (dashed), and the dotted circles through them show that
    the later point is farther out: no energy that increases along rays decreases from
    ``P_A`` to ``P_B``. Drawn in the data's units (2-D data); the legend sits below the axes.

    Returns:
        the axes (a new figure's when ``ax`` is None).
    """
    ax = axes_or_new(ax, DIAGNOSE_SIZE)
    found = demo_contradictions(demos)
    if demo is None:
        demo = int(np.argmax([r.worst_ratio for r in found.results]))
    others = [p for i, p in enumerate(demos.positions) if i != demo]
    for j, p in enumerate(others):
        ax.plot(p[:, 0], p[:, 1], color="0.7", lw=0.8, label="other demonstrations" if j == 0 else None)
    draw_demonstrations(ax, [demos.positions[demo]], label=f"demonstration {demo}")
    result, tgt = found.results[demo], demos.target[:2]
    if result.found:
        w = result.witnesses[0]
        p1, p2 = w.point1 + tgt, w.point2 + tgt
        far = tgt + 1.3 * (p2 - tgt)
        ax.plot([tgt[0], far[0]], [tgt[1], far[1]], "--", color="tab:blue", lw=1, label="ray from the target", zorder=3)
        for p, colour in ((p1, COLOURS["aligned"]), (p2, COLOURS["violating"])):
            ax.add_patch(mpatches.Circle(tgt, float(np.linalg.norm(p - tgt)), fill=False, ls=":", lw=0.8, ec=colour))
        ax.plot(*p1, "o", color=COLOURS["aligned"], ms=7, mec="k", mew=0.6, zorder=6, label=f"P_A at t = {w.t1:.2f}")
        ax.plot(
            *p2,
            "o",
            color=COLOURS["violating"],
            ms=7,
            mec="k",
            mew=0.6,
            zorder=6,
            label=f"P_B at t = {w.t2:.2f}: |P_B| / |P_A| = {w.ratio:.3f}",
        )
    draw_target(ax, tgt)
    ax.set_aspect("equal", adjustable="datalim")
    label_axes(ax, units_of(demos))
    status = "radial contradiction" if result.found else "no radial contradiction"
    ax.set_title(title or f"{demos.name}, demonstration {demo}: {status}")
    legend_below(ax, max_columns=3)
    return ax


def alignment_figure(demos: Any, energy: Any = None, *, title: str | None = None) -> Figure:
    """The figure of :func:`plot_alignment_map` (``alignment_map.png`` of ``lyapcert diagnose``)."""
    return finish_figure(plot_alignment_map(demos, energy, title=title).figure)


def radial_contradiction_figure(demos: Any, demo: int | None = None, *, title: str | None = None) -> Figure:
    """The figure of :func:`plot_radial_contradiction` (``radial_contradiction.png`` of
    ``lyapcert diagnose``)."""
    return finish_figure(plot_radial_contradiction(demos, demo, title=title).figure)
