"""The learned motion in the data's own coordinates: the energy's level sets, the field's
streamlines, the demonstrations and the rollouts (the paper's Figs. 6 and 8).

:func:`field_figure` is the figure ``lyapcert fit`` writes as ``field.png``: in 2-D
:func:`plot_energy_and_field`, in 3-D (or more) :func:`~lyapcert.plotting.paths3d.plot_paths_3d`
with the energy on three planes through the target. Everything is drawn in the data's units
(``demos.units``, mm for LASA): the model is evaluated in its training coordinates
``(x - target) / scale`` and mapped back.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.figure import Figure

from .energy import draw_energy, energy_colorbar, evaluate_on_grid
from .paths3d import PATHS_3D_SIZE, plot_paths_3d
from .style import (
    FIELD_STYLE,
    axes_or_new,
    draw_demonstrations,
    draw_rollouts,
    draw_target,
    field_legend_entry,
    finish_figure,
    label_axes,
    legend_below,
    styled,
    units_of,
)

#: Size (inches) of the 2-D field figure.
FIELD_SIZE = (6.4, 5.6)


@styled
def plot_energy_and_field(
    model: Any,
    demos: Any,
    rollouts: Any = None,
    *,
    ax: Any = None,
    resolution: int = 120,
    margin: float = 0.15,
    title: str | None = None,
) -> Any:
    """Energy level sets, the field's streamlines, the demonstrations and the rollouts on ``ax``.

    Drawn in the data's units, on the demonstrations' bounding box padded by ``margin`` (a
    fraction of its width): ``V`` as filled bands of equal area with a colour bar, the field
    ``f`` (mapped to data units, ``scale * f_s``) as streamlines, the demonstrations white,
    the rollouts red (``rollouts`` in training coordinates, as
    :func:`lyapcert.rollout.rollout` returns them), the target a cross, the legend below
    the axes. Axis labels carry ``demos.units``. A 3-D (or higher) model is drawn by
    :func:`~lyapcert.plotting.paths3d.plot_paths_3d` with its energy instead.

    Returns:
        the axes (a new figure's when ``ax`` is None).
    """
    if demos.dim != 2:
        return plot_paths_3d(demos, rollouts, model=model, ax=ax, title=title)
    ax = axes_or_new(ax, FIELD_SIZE)
    lo, hi = demos.bounding_box(scaled=True, margin=margin)
    X, Y, V, F = evaluate_on_grid(model, lo, hi, resolution)
    grid = demos.from_scaled(np.stack([X, Y], -1))
    Xd, Yd = grid[..., 0], grid[..., 1]
    Fd = np.where(np.isfinite(F), demos.velocity_from_scaled(F), 0.0)
    cs = draw_energy(ax, Xd, Yd, V)
    ax.streamplot(Xd[0], Yd[:, 0], Fd[..., 0], Fd[..., 1], zorder=3, **FIELD_STYLE)
    field_legend_entry(ax, "learned field (streamlines)")
    draw_demonstrations(ax, demos.positions)
    if rollouts is not None:
        draw_rollouts(ax, rollouts.map(demos.from_scaled).paths)
    draw_target(ax, demos.target)
    ax.set_xlim(Xd.min(), Xd.max())
    ax.set_ylim(Yd.min(), Yd.max())
    ax.set_aspect("equal", adjustable="box")
    label_axes(ax, units_of(demos))
    energy_colorbar(cs, ax)
    ax.set_title(title or f"{demos.name}: energy level sets and learned field")
    legend_below(ax)
    return ax


def field_figure(
    model: Any, demos: Any, rollouts: Any = None, *, resolution: int | None = None, title: str | None = None
) -> Figure:
    """The figure ``lyapcert fit`` writes (``field.png``), as a Matplotlib Figure.

    2-D: :func:`plot_energy_and_field` (the energy's level sets and the field's streamlines
    with the demonstrations and rollouts, in the data's units). 3-D or more:
    :func:`~lyapcert.plotting.paths3d.plot_paths_3d` with ``model``, the demonstrations and
    rollouts in 3-D beside the energy on the three planes through the target (first three
    coordinates; the others at the target's). ``resolution`` is the grid's (default 120 in
    2-D, 60 per plane in 3-D).
    """
    if demos.dim == 2:
        ax = plot_energy_and_field(model, demos, rollouts, resolution=resolution or 120, title=title)
    else:
        ax = axes_or_new(None, PATHS_3D_SIZE, projection="3d")
        plot_paths_3d(demos, rollouts, model=model, ax=ax, title=title, resolution=resolution or 60)
    return finish_figure(ax.figure)
