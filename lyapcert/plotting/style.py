"""The one place that sets how every lyapcert figure looks.

:data:`STYLE` holds the Matplotlib ``rcParams`` of every figure (fonts, sizes, dpi, the
colour map, how PDF and SVG store text); :func:`figure_style` applies them inside a ``with``
block, and every figure function of :mod:`lyapcert.plotting` and :mod:`lyapcert.verify.core.plot`
draws and saves inside it. Nothing is changed globally: ``import lyapcert.plotting`` leaves
``matplotlib.rcParams`` as it was. :data:`COLOURS` and the ``*_STYLE`` dicts give the
demonstrations, rollouts, target and field the same look in every figure.

The helpers below build what the figures share: a new figure (:func:`new_figure`), axis
labels with the data's units (:func:`label_axes`), a legend below the axes and off the data
(:func:`legend_below`), the demonstrations and the target (:func:`draw_demonstrations`,
:func:`draw_target`), and the last step of a figure function (:func:`finish_figure`).
"""

from __future__ import annotations

import contextlib
import functools
from collections.abc import Callable, Iterator, Sequence
from typing import Any, cast

import matplotlib
import matplotlib.patheffects as patheffects
import matplotlib.pyplot as plt
import matplotlib.transforms as mtransforms
import numpy as np

#: The rcParams of every lyapcert figure (applied by :func:`figure_style`).
STYLE: dict[str, Any] = {
    "font.family": "DejaVu Sans",
    "font.size": 9.0,
    "axes.titlesize": 10.0,
    "axes.titleweight": "normal",
    "axes.labelsize": 9.0,
    "xtick.labelsize": 8.0,
    "ytick.labelsize": 8.0,
    "legend.fontsize": 8.0,
    "legend.frameon": False,
    "legend.handlelength": 1.8,
    "legend.columnspacing": 1.4,
    "axes.linewidth": 0.8,
    "lines.linewidth": 1.5,
    "image.cmap": "viridis",
    "mathtext.default": "regular",
    "savefig.dpi": 150,  # files; the screen's figure.dpi is left to the user (a notebook's choice)
    "savefig.bbox": "tight",
    "savefig.pad_inches": 0.05,
    "pdf.fonttype": 42,  # TrueType in PDF: text stays text, editable in a vector editor
    "ps.fonttype": 42,
    "svg.fonttype": "path",  # SVG text as outlines: looks the same without the font installed
}

#: Colours shared by every figure.
COLOURS: dict[str, Any] = {
    "demonstrations": "white",
    "demonstrations_edge": "0.1",
    "rollouts": "#d62728",
    "target": "black",
    "target_edge": "white",
    "field": (1.0, 1.0, 1.0, 0.6),
    "aligned": "#2ca02c",
    "violating": "#d62728",
    "box": "black",
}
#: The colour map of the energy ``V`` in every figure.
ENERGY_CMAP = "viridis"

#: Line style of the demonstrations: white with a dark outline, visible on the energy's
#: colours and on white alike (the paper's Figs. 6 and 8 draw them white).
DEMO_STYLE: dict[str, Any] = {
    "color": COLOURS["demonstrations"],
    "lw": 1.8,
    "solid_capstyle": "round",
    "path_effects": [patheffects.withStroke(linewidth=3.0, foreground=COLOURS["demonstrations_edge"])],
}
#: Line style of the rollouts (reproductions from the demonstrations' starts).
ROLLOUT_STYLE: dict[str, Any] = {"color": COLOURS["rollouts"], "lw": 1.3}
#: Marker of the target.
TARGET_STYLE: dict[str, Any] = {
    "marker": "X",
    "ms": 9,
    "mfc": COLOURS["target"],
    "mec": COLOURS["target_edge"],
    "mew": 1.0,
    "ls": "none",
}
#: Streamlines of the learned field.
FIELD_STYLE: dict[str, Any] = {"color": COLOURS["field"], "density": 1.1, "linewidth": 0.6, "arrowsize": 0.6}
#: Legend entry of the streamlines: white, outlined so that it shows on the white page.
FIELD_LEGEND_STYLE: dict[str, Any] = {
    "color": "white",
    "lw": 0.9,
    "path_effects": [patheffects.withStroke(linewidth=2.0, foreground="0.45")],
}

#: Gap between the axes' decorations (ticks, x label) and a legend below them, in points.
LEGEND_GAP_PT = 4.0


@contextlib.contextmanager
def figure_style() -> Iterator[None]:
    """Apply :data:`STYLE` inside the block; after it, put back the earlier value of each key
    that :data:`STYLE` sets, and of no other key.

    Not ``matplotlib.rc_context``: that puts back every rcParam, so a backend loaded inside the
    block (the first figure of a session loads it) loses what it set as it loaded. Jupyter's
    inline backend sets ``interactive`` to True then; reset to False, it never shows a figure
    again, lyapcert's or anyone's (issue #25). A :data:`STYLE` key changed inside the block by
    someone else (such a backend's own ``rc``) keeps the new value."""
    # the rcParams are a dict of str keys; their stubs' Literal keys refuse STYLE's str keys
    rc = cast(dict[str, Any], matplotlib.rcParams)
    before = {key: rc[key] for key in STYLE}
    rc.update(STYLE)
    applied = {key: rc[key] for key in STYLE}
    try:
        yield
    finally:
        rc.update({key: value for key, value in before.items() if rc[key] == applied[key]})


def styled(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Decorator: run ``fn`` inside :func:`figure_style`."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        with figure_style():
            return fn(*args, **kwargs)

    return wrapper


@styled
def new_figure(figsize: tuple[float, float], projection: str | None = None) -> tuple[Any, Any]:
    """``(fig, ax)``: a new figure in :data:`STYLE` with constrained layout and one axes."""
    fig = plt.figure(figsize=figsize, layout="constrained")
    return fig, fig.add_subplot(111, projection=projection)


def axes_or_new(ax: Any, figsize: tuple[float, float], projection: str | None = None) -> Any:
    """``ax``, or the axes of a :func:`new_figure`."""
    return ax if ax is not None else new_figure(figsize, projection)[1]


@styled
def finish_figure(fig: Any) -> Any:
    """The last step of every figure function: lay the figure out once inside the style, so
    that tick labels created by that draw keep its fonts wherever the figure is shown; returns
    ``fig``."""
    fig.draw_without_rendering()
    return fig


# ----------------------------------------------------------------------------- labels


def coordinate_label(i: int, units: str | None = None, scaled: bool = False) -> str:
    """The label of coordinate ``i`` (0-based): ``"x1 (mm)"`` in the data's ``units``,
    ``"x1"`` without a unit, ``"x1, training coordinates (target at 0)"`` for the scaled
    state ``(x - target) / scale``."""
    name = f"$x_{{{i + 1}}}$"
    if scaled:
        return f"{name}, training coordinates (target at 0)"
    if not units:
        return name
    unit = units.replace("$", r"\$")  # a literal dollar, not mathtext
    return f"{name} ({unit})"


def label_axes(ax: Any, units: str | None = None, scaled: bool = False, dims: Sequence[int] = (0, 1)) -> None:
    """Label the axes of ``ax`` with coordinates ``dims`` (:func:`coordinate_label`); a
    3-D axes gets its z label too."""
    setters = [ax.set_xlabel, ax.set_ylabel] + ([ax.set_zlabel] if hasattr(ax, "set_zlabel") else [])
    for setter, i in zip(setters, dims):
        setter(coordinate_label(i, units, scaled))


def units_of(demos: Any) -> str | None:
    """The ``units`` of ``demos`` (None when the container has none)."""
    return getattr(demos, "units", None)


# ----------------------------------------------------------------------------- legend


def _decoration_depth(ax: Any) -> float:
    """How far (points) the x axis' tick labels and label reach below the bottom of ``ax``."""
    fig = ax.figure
    get_renderer = getattr(fig.canvas, "get_renderer", None)
    if get_renderer is not None:
        try:
            box = ax.xaxis.get_tightbbox(get_renderer())
        except Exception:  # a canvas that cannot measure: the estimate below
            box = None
        if box is not None and np.isfinite(box.y0):
            return max(0.0, (ax.bbox.y0 - box.y0) * 72.0 / fig.dpi)
    rc = matplotlib.rcParams
    return (
        rc["xtick.major.size"]
        + rc["xtick.major.pad"]
        + 1.3 * float(rc["xtick.labelsize"])
        + rc["axes.labelpad"]
        + 1.3 * float(rc["axes.labelsize"])
    )


@styled
def legend_below(ax: Any, ncol: int | None = None, max_columns: int = 4, **options: Any) -> Any:
    """The legend of ``ax`` placed below it, under its tick labels and x label: off the data
    (and outside the axes, so it covers nothing); ``options`` go to ``ax.legend``. Returns the
    legend, or None without labels."""
    handles, labels = ax.get_legend_handles_labels()
    if not handles:
        return None
    drop = (0.0 if hasattr(ax, "zaxis") else _decoration_depth(ax)) + LEGEND_GAP_PT
    offset = mtransforms.ScaledTranslation(0.0, -drop / 72.0, ax.figure.dpi_scale_trans)
    return ax.legend(
        handles,
        labels,
        loc="upper center",
        bbox_to_anchor=(0.5, 0.0),
        bbox_transform=ax.transAxes + offset,
        ncol=ncol or min(len(handles), max_columns),
        borderaxespad=0.0,
        **options,
    )


# ----------------------------------------------------------------------------- what every figure draws


def draw_demonstrations(
    ax: Any, paths: Sequence[np.ndarray], dims: Sequence[int] = (0, 1), label: str = "demonstrations"
) -> None:
    """Each path (data units) as a line of :data:`DEMO_STYLE`; one legend entry."""
    for i, p in enumerate(paths):
        ax.plot(*np.asarray(p)[:, list(dims)].T, label=label if i == 0 else None, zorder=4, **DEMO_STYLE)


def draw_rollouts(ax: Any, paths: Sequence[np.ndarray], dims: Sequence[int] = (0, 1), label: str = "rollouts") -> None:
    """Each rollout path (data units) as a line of :data:`ROLLOUT_STYLE`; one legend entry."""
    for i, p in enumerate(paths):
        ax.plot(*np.asarray(p)[:, list(dims)].T, label=label if i == 0 else None, zorder=5, **ROLLOUT_STYLE)


def field_legend_entry(ax: Any, label: str = "learned field (streamlines)") -> None:
    """A legend entry for streamlines drawn with :data:`FIELD_STYLE`."""
    ax.plot([], [], label=label, **FIELD_LEGEND_STYLE)


def draw_target(ax: Any, target: Sequence[float], label: str | None = "target") -> None:
    """The target as the marker of :data:`TARGET_STYLE`."""
    ax.plot(*[[float(v)] for v in target], label=label, zorder=6, **TARGET_STYLE)
