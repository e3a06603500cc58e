"""3-D figures: the demonstrations and rollouts as paths, and the energy beside them.

The energy of a 3-D model is shown as its level sets on the three coordinate planes through
the target (``x_k = target_k``), each drawn on the wall of the box behind the paths that is
parallel to it (the floor ``x3 = lo3`` and the back walls ``x1 = lo1``, ``x2 = hi2`` of
Matplotlib's default view), so that the slices do not hide the paths nor one another; the
target's projection marks on each wall where the plane through it was cut. Data of more
than three dimensions are drawn in their first three coordinates, the planes holding the
other coordinates at the target's.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import DimensionError
from .energy import ENERGY_CMAP, energy_colorbar, energy_norm, model_terms, quantile_levels
from .style import (
    COLOURS,
    axes_or_new,
    draw_demonstrations,
    draw_rollouts,
    draw_target,
    label_axes,
    legend_below,
    styled,
    units_of,
)

#: Size (inches) of the 3-D figure.
PATHS_3D_SIZE = (7.0, 6.4)
#: Marker of the target's projections on the walls.
SHADOW_STYLE = {"marker": "x", "ms": 6, "mew": 1.2, "color": COLOURS["target"], "ls": "none"}
#: Colour-bar label of the energy slices.
SLICE_LABEL = "energy V on the planes through the target (no unit)"


def _slices(model: Any, demos: Any, lo: np.ndarray, hi: np.ndarray, resolution: int) -> list[tuple]:
    """``(k, a, b, A, B, V)`` for the plane ``x_k = target_k`` of each ``k`` in 0..2: the grid
    of the in-plane coordinates ``a < b`` in data units and ``V`` on it."""
    out = []
    for k in range(3):
        a, b = (i for i in range(3) if i != k)
        A, B = np.meshgrid(np.linspace(lo[a], hi[a], resolution), np.linspace(lo[b], hi[b], resolution))
        pts = np.zeros((A.size, demos.dim))
        pts[:, a], pts[:, b] = A.ravel(), B.ravel()
        V = model_terms(model, pts)["V"].reshape(A.shape)
        out.append((k, a, b, A * demos.scale + demos.target[a], B * demos.scale + demos.target[b], V))
    return out


def plot_energy_slices_3d(ax: Any, model: Any, demos: Any, lo: np.ndarray, hi: np.ndarray, resolution: int = 60) -> Any:
    """The energy of ``model`` on the three planes through the target, drawn on the walls of
    the box ``[lo, hi]`` (training coordinates) of the 3-D ``ax`` (data units), with one
    colour bar; returns the floor's contour set."""
    slices = _slices(model, demos, lo, hi, resolution)
    levels = quantile_levels(np.concatenate([s[-1].ravel() for s in slices]))
    box_lo, box_hi = demos.from_scaled(lo)[:3], demos.from_scaled(hi)[:3]
    walls = (box_lo[0], box_hi[1], box_lo[2])
    sets = []
    ax.computed_zorder = False  # the walls are behind the paths from the default view: drawn first
    for k, a, b, A, B, V in slices:
        args: list[Any] = [None, None, None]
        args[k], args[a], args[b] = np.where(np.isfinite(V), V, np.nan), A, B
        sets.append(
            ax.contourf(
                *args,
                zdir="xyz"[k],
                offset=walls[k],
                levels=levels,
                cmap=ENERGY_CMAP,
                norm=energy_norm(levels),
                alpha=0.9,
                zorder=1,
            )
        )
        shadow = np.array(demos.target[:3], dtype=float)
        shadow[k] = walls[k]
        ax.plot(*[[v] for v in shadow], zorder=2, **SHADOW_STYLE)
    energy_colorbar(sets[-1], ax, label=SLICE_LABEL, inset=False, shrink=0.6, pad=0.08)
    return sets[-1]


@styled
def plot_paths_3d(
    demos: Any,
    rollouts: Any = None,
    *,
    model: Any = None,
    ax: Any = None,
    title: str | None = None,
    resolution: int = 60,
    margin: float = 0.1,
) -> Any:
    """Demonstrations (white, outlined) and rollouts (red) of a 3-D motion, in the data's units.

    With ``model``, the energy beside them: ``V`` on the three planes through the target,
    drawn on the box's back walls and floor (:func:`plot_energy_slices_3d`; a grid of
    ``resolution^2`` points per plane), with a colour bar. The box is the demonstrations'
    bounding box padded by ``margin``; axes are labelled with ``demos.units``, the legend sits
    below the axes. Data of more dimensions are drawn in their first three coordinates.

    Returns:
        the 3-D axes (a new figure's when ``ax`` is None).
    """
    if ax is not None and not hasattr(ax, "zaxis"):
        raise DimensionError(
            f"plot_paths_3d draws {demos.dim}-D data on a 3-D axes: pass ax=fig.add_subplot(projection='3d')"
        )
    ax = axes_or_new(ax, PATHS_3D_SIZE, projection="3d")
    lo, hi = demos.bounding_box(scaled=True, margin=margin)
    if model is not None:
        plot_energy_slices_3d(ax, model, demos, lo, hi, resolution)
    draw_demonstrations(ax, demos.positions, dims=(0, 1, 2))
    if rollouts is not None:
        draw_rollouts(ax, rollouts.map(demos.from_scaled).paths, dims=(0, 1, 2))
    draw_target(ax, demos.target[:3])
    if model is not None:
        ax.plot([], [], label="the target's projections on the walls", **SHADOW_STYLE)
    box_lo, box_hi = demos.from_scaled(lo)[:3], demos.from_scaled(hi)[:3]
    ax.set_xlim(box_lo[0], box_hi[0])
    ax.set_ylim(box_lo[1], box_hi[1])
    ax.set_zlim(box_lo[2], box_hi[2])
    span = box_hi - box_lo
    ax.set_box_aspect(np.maximum(span, 0.3 * span.max()))
    label_axes(ax, units_of(demos), dims=(0, 1, 2))
    ax.tick_params(labelsize=7, pad=1)
    extra = f", first 3 of {demos.dim} coordinates" if demos.dim > 3 else ""
    what = "paths and energy on the planes through the target" if model is not None else "demonstrations and rollouts"
    ax.set_title(title or f"{demos.name}: {what}{extra}")
    legend_below(ax, max_columns=2)
    return ax
