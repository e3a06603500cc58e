"""The training loss: Eq. 2's mean squared error per Adam epoch (and L-BFGS evaluation)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from .style import axes_or_new, finish_figure, legend_below, styled

#: Size (inches) of the loss figure.
LOSS_SIZE = (6.0, 3.8)


@styled
def plot_loss(history: Sequence[float] | Any, ax: Any = None, *, title: str | None = None) -> Any:
    """The training loss per step on a log scale.

    ``history`` is a sequence of losses or a :class:`~lyapcert.fit.joint.FitResult` (its
    ``loss_history``); with the converged trainer's record the step where the L-BFGS polish
    starts is marked. The loss is Eq. 2's mean squared error of the scaled velocities
    ``v / scale`` (training coordinates).

    Returns:
        the axes (a new figure's when ``ax`` is None).
    """
    record = getattr(history, "convergence", None)
    values = np.asarray(getattr(history, "loss_history", history), dtype=float)
    ax = axes_or_new(ax, LOSS_SIZE)
    ax.semilogy(np.arange(1, values.size + 1), values, color="tab:blue", lw=1.2, label="loss")
    polish = (record or {}).get("polish", {})
    start = values.size - int(polish.get("evaluations") or 0)  # the polish's evaluations end the history
    if 0 < start < values.size:
        ax.axvline(start + 0.5, color="0.4", ls="--", lw=0.8, label="L-BFGS polish starts")
    ax.set_xlabel("step (Adam epoch, then L-BFGS evaluation)" if polish.get("evaluations") else "epoch")
    ax.set_ylabel("training loss: MSE of scaled velocities")
    ax.grid(True, which="major", alpha=0.3)
    ax.set_xlim(1, max(values.size, 2))
    if title:
        ax.set_title(title)
    if len(ax.get_legend_handles_labels()[0]) > 1:
        legend_below(ax)
    return ax


def loss_figure(history: Sequence[float] | Any, *, title: str | None = None) -> Figure:
    """The figure of :func:`plot_loss`: the training loss per step, log scale."""
    return finish_figure(plot_loss(history, title=title).figure)
