"""Figures: the learned energy's level sets with the field's streamlines (paper Figs. 6 and 8).

Functions draw on a Matplotlib ``Axes`` (created if not given) and return it, so they work
in notebooks and scripts alike; :func:`save_figure` writes a file without a display.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import matplotlib.colors as mcolors
import matplotlib.pyplot as plt
import numpy as np
import torch

from .analysis.alignment import energy_alignment
from .analysis.radial import demo_contradictions
from .data import Demonstrations
from .dynamics import StableDynamics
from .rollout import Rollouts


def _axes(ax: Any = None, projection: str | None = None) -> Any:
    """``ax``, or the axes of a new figure."""
    if ax is not None:
        return ax
    fig = plt.figure(figsize=(6.4, 5.2))
    return fig.add_subplot(111, projection=projection)


def evaluate_on_grid(
    model: StableDynamics, lo: np.ndarray, hi: np.ndarray, resolution: int = 120
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(X, Y, V, F)`` of a 2-D model on a ``resolution^2`` grid of the box ``[lo, hi]``.

    Coordinates are the model's (training) coordinates; ``F`` has shape ``(res, res, 2)``.
    """
    xs = np.linspace(lo[0], hi[0], resolution)
    ys = np.linspace(lo[1], hi[1], resolution)
    X, Y = np.meshgrid(xs, ys)
    pts = torch.as_tensor(np.stack([X.ravel(), Y.ravel()], axis=1), dtype=model.dtype)
    terms = model.terms(pts)
    V = terms["V"].numpy().reshape(X.shape)
    F = terms["f"].numpy().reshape(*X.shape, 2)
    return X, Y, V, F


def plot_energy_and_field(
    model: StableDynamics,
    demos: Demonstrations,
    rollouts: Rollouts | None = None,
    *,
    ax: Any = None,
    resolution: int = 120,
    margin: float = 0.15,
    title: str | None = None,
) -> Any:
    """Energy level sets as background, the field's streamlines, demonstrations and rollouts.

    Everything is drawn in the data's own units (``rollouts`` are expected in training
    coordinates, as :func:`lyapcert.rollout.rollout` returns them for the model).
    Demonstrations are white, rollouts red, the target a black cross, as in Fig. 8.
    """
    if demos.dim != 2:
        return plot_paths_3d(demos, rollouts, ax=ax, title=title)
    ax = _axes(ax)
    lo, hi = demos.bounding_box(scaled=True, margin=margin)
    X, Y, V, F = evaluate_on_grid(model, lo, hi, resolution)
    grid = demos.from_scaled(np.stack([X, Y], -1))
    Xd, Yd = grid[..., 0], grid[..., 1]
    Fd = F * demos.scale
    # Levels at quantiles of V over the plotted box: every band covers the same area, so the
    # shading stays informative near the target, where V is small, and far out alike.
    levels = np.unique(np.quantile(V, np.linspace(0.0, 1.0, 26)))
    if levels.size < 2:
        levels = np.array([V.min(), V.min() + 1.0])
    norm = mcolors.BoundaryNorm(levels, ncolors=256)
    cs = ax.contourf(Xd, Yd, V, levels=levels, cmap="viridis", norm=norm)
    ax.contour(Xd, Yd, V, levels=levels[::2], colors="k", linewidths=0.3, alpha=0.5)
    ax.streamplot(Xd[0], Yd[:, 0], Fd[..., 0], Fd[..., 1], color=(0.2, 0.4, 1.0, 0.8), density=1.1, linewidth=0.7, arrowsize=0.7)
    for i, p in enumerate(demos.positions):
        ax.plot(p[:, 0], p[:, 1], color="white", lw=2.0, label="demonstrations" if i == 0 else None)
    if rollouts is not None:
        for i, p in enumerate(rollouts.map(demos.from_scaled).paths):
            ax.plot(p[:, 0], p[:, 1], color="red", lw=1.4, label="rollouts" if i == 0 else None)
    ax.plot(*demos.target, marker="x", color="black", ms=10, mew=2.5, label="target")
    ax.set_xlim(Xd.min(), Xd.max())
    ax.set_ylim(Yd.min(), Yd.max())
    ax.set_aspect("equal", adjustable="box")
    bar = ax.figure.colorbar(cs, ax=ax, label="V (levels at quantiles)", shrink=0.8)
    bar.ax.tick_params(labelsize=7)
    ax.legend(loc="best", fontsize=8, framealpha=0.7)
    ax.set_title(title or f"{demos.name}: energy level sets and learned field")
    return ax


def plot_paths_3d(
    demos: Demonstrations, rollouts: Rollouts | None = None, *, ax: Any = None, title: str | None = None
) -> Any:
    """Demonstrations (black) and rollouts (red) of a 3-D (or first three coordinates) motion."""
    ax = _axes(ax, projection="3d")
    for i, p in enumerate(demos.positions):
        ax.plot(*p[:, :3].T, color="black", lw=1.5, label="demonstrations" if i == 0 else None)
    if rollouts is not None:
        for i, p in enumerate(rollouts.map(demos.from_scaled).paths):
            ax.plot(*p[:, :3].T, color="red", lw=1.2, label="rollouts" if i == 0 else None)
    ax.scatter(*demos.target[:3], marker="x", color="black", s=60)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title or f"{demos.name}: demonstrations and rollouts")
    return ax


def plot_loss(history: Sequence[float], ax: Any = None) -> Any:
    """The training loss per epoch on a log scale."""
    ax = _axes(ax)
    ax.semilogy(np.arange(1, len(history) + 1), history)
    ax.set_xlabel("epoch")
    ax.set_ylabel("MSE loss (training units)")
    ax.grid(True, alpha=0.3)
    return ax


def save_figure(ax: Any, path: str | Path, dpi: int = 130) -> Path:
    """Save the figure of ``ax`` to ``path`` and close it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig = ax.figure
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def plot_alignment_map(demos: Demonstrations, energy=None, *, ax: Any = None, title: str | None = None) -> Any:
    """Each demonstration sample marked aligned (``gradV . xi_dot < 0``, green) or violating
    (red), as in the paper's Figs. 1 and 9; ``energy=None`` is the fixed ``V = xi^T xi``.

    Samples are drawn in data units; the energy is evaluated in training coordinates.
    """
    ax = _axes(ax)
    X, Xdot = demos.stacked(scaled=True)
    al = energy_alignment(energy, X, Xdot)
    P = demos.from_scaled(X)
    ax.scatter(*P[al.aligned].T[:2], s=4, color="tab:green", label=f"aligned ({100 * (1 - al.violating_share):.1f}%)")
    bad = al.used & ~al.aligned
    ax.scatter(*P[bad].T[:2], s=4, color="tab:red", label=f"violating ({100 * al.violating_share:.1f}%)")
    ax.plot(*demos.target[:2], marker="x", color="black", ms=9, mew=2)
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(loc="best", fontsize=8)
    name = "V = x^T x" if energy is None else type(energy).__name__
    ax.set_title(title or f"{demos.name}: alignment with {name} (E1 {al.e1:.3f}, E2 {al.e2:.3f})")
    return ax


def plot_radial_contradiction(demos: Demonstrations, demo: int | None = None, *, ax: Any = None) -> Any:
    """A demonstration with its worst radial-contradiction witness pair and the ray through it (Fig. 2)."""
    ax = _axes(ax)
    found = demo_contradictions(demos)
    if demo is None:
        demo = int(np.argmax([r.worst_ratio for r in found.results]))
    path = demos.positions[demo]
    ax.plot(path[:, 0], path[:, 1], color="0.3", lw=1.5, label=f"demo {demo}")
    result = found.results[demo]
    if result.found:
        w = result.witnesses[0]
        p1, p2 = w.point1 + demos.target[:2], w.point2 + demos.target[:2]
        far = demos.target[:2] + 1.3 * (p2 - demos.target[:2])
        ax.plot([demos.target[0], far[0]], [demos.target[1], far[1]], "--", color="tab:blue", lw=1, label="ray")
        ax.plot(*p1, "o", color="tab:green", ms=8, label=f"P_A, t = {w.t1:.2f}")
        ax.plot(*p2, "o", color="tab:red", ms=8, label=f"P_B, t = {w.t2:.2f} (ratio {w.ratio:.3f})")
    ax.plot(*demos.target[:2], marker="x", color="black", ms=9, mew=2)
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(loc="best", fontsize=8)
    status = "radial contradiction" if result.found else "no radial contradiction"
    ax.set_title(f"{demos.name}, demo {demo}: {status}")
    return ax
