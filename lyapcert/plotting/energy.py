"""The energy ``V`` as every figure draws it: filled level sets at quantiles, a labelled
colour bar, and ``V`` on a grid of the model's training coordinates.

Levels sit at quantiles of ``V`` over the plotted region, so every band covers the same area:
the shading stays informative near the target, where ``V`` is small, and far out alike. ``V``
is a function of the scaled state ``(x - target) / scale`` and has no unit.
"""

from __future__ import annotations

from typing import Any

import matplotlib.colors as mcolors
import numpy as np
import torch

from .style import ENERGY_CMAP

#: Number of bands of the energy's level sets.
N_BANDS = 24
#: Label of the energy's colour bar.
ENERGY_LABEL = "energy V (no unit); bands of equal area"


def quantile_levels(V: np.ndarray, n_bands: int = N_BANDS) -> np.ndarray:
    """Increasing level values: ``n_bands + 1`` quantiles of the finite values of ``V`` (fewer
    where quantiles coincide; two levels at least)."""
    finite = np.asarray(V, dtype=float)[np.isfinite(V)]
    if finite.size == 0:
        return np.array([0.0, 1.0])
    levels = np.unique(np.quantile(finite, np.linspace(0.0, 1.0, n_bands + 1)))
    if levels.size < 2:
        levels = np.array([finite.min(), finite.min() + 1.0])
    return levels


def energy_norm(levels: np.ndarray) -> mcolors.BoundaryNorm:
    """The colour norm of :func:`quantile_levels`: one colour per band."""
    return mcolors.BoundaryNorm(levels, ncolors=256)


def draw_energy(
    ax: Any, X: np.ndarray, Y: np.ndarray, V: np.ndarray, levels: np.ndarray | None = None, alpha: float = 1.0
) -> Any:
    """Filled level sets of ``V`` on the grid ``(X, Y)`` (the coordinates they are drawn in)
    with thin contour lines at every other level; returns the filled contour set."""
    levels = quantile_levels(V) if levels is None else levels
    Vm = np.where(np.isfinite(V), V, np.nan)
    cs = ax.contourf(X, Y, Vm, levels=levels, cmap=ENERGY_CMAP, norm=energy_norm(levels), alpha=alpha)
    ax.contour(X, Y, Vm, levels=levels[::2], colors="k", linewidths=0.3, alpha=0.45)
    return cs


def level_text(v: float) -> str:
    """A level value for a colour-bar tick: 2 significant digits, whole numbers from 100."""
    return f"{v:.0f}" if 100 <= abs(v) < 1e5 else f"{v:.2g}"


def energy_colorbar(
    mappable: Any, ax: Any, label: str = ENERGY_LABEL, inset: bool | None = None, **options: Any
) -> Any:
    """A colour bar of ``mappable`` beside ``ax``, ticks at a few of its levels (``V`` values)
    and ``label``; returns it.

    ``inset``: the bar is a child of ``ax``, exactly as tall as the drawn axes whatever its
    aspect, and the figure's constrained layout makes room for it; else it takes its room from
    ``ax`` (``figure.colorbar(ax=ax, **options)``), which also works in a figure without a
    layout engine. Default: inset in a figure laid out by a constrained layout (those of
    :func:`~lyapcert.plotting.style.new_figure`)."""
    if inset is None:
        engine = ax.figure.get_layout_engine()
        inset = engine is not None and type(engine).__name__ == "ConstrainedLayoutEngine"
    if inset:
        bar = ax.figure.colorbar(mappable, cax=ax.inset_axes([1.025, 0.0, 0.035, 1.0]), **options)
    else:
        bar = ax.figure.colorbar(mappable, ax=ax, **{"shrink": 0.9, "pad": 0.02, **options})
    levels = np.asarray(getattr(mappable, "levels", getattr(mappable.norm, "boundaries", [])), dtype=float)
    if levels.size > 2:
        picks = np.unique(np.linspace(0, levels.size - 1, min(levels.size, 7)).round().astype(int))
        bar.set_ticks(levels[picks], labels=[level_text(v) for v in levels[picks]])
    bar.set_label(label)
    bar.outline.set_linewidth(0.5)
    return bar


def model_terms(model: Any, points: np.ndarray) -> dict[str, np.ndarray]:
    """``V`` and ``f`` (training coordinates) of a :class:`~lyapcert.dynamics.StableDynamics`
    at ``points`` ``(N, n)``, as NumPy arrays."""
    terms = model.terms(torch.as_tensor(np.asarray(points), dtype=model.dtype))
    return {k: terms[k].detach().numpy() for k in ("V", "f")}


def evaluate_on_grid(
    model: Any, lo: np.ndarray, hi: np.ndarray, resolution: int = 120
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(X, Y, V, F)`` of a 2-D model on a ``resolution^2`` grid of the box ``[lo, hi]``.

    Coordinates are the model's (training) coordinates; ``F`` has shape ``(res, res, 2)``.
    """
    xs = np.linspace(lo[0], hi[0], resolution)
    ys = np.linspace(lo[1], hi[1], resolution)
    X, Y = np.meshgrid(xs, ys)
    terms = model_terms(model, np.stack([X.ravel(), Y.ravel()], axis=1))
    return X, Y, terms["V"].reshape(X.shape), terms["f"].reshape(*X.shape, 2)
