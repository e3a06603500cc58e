"""Writing figures: PNG, PDF, SVG, one or several at once.

:func:`save_figure` writes a figure (or the figure of an axes) in each format asked for,
inside :func:`~lyapcert.plotting.style.figure_style` (so every file has the style's dpi and
fonts), with the bounding box fitted to what is drawn (a legend below the axes is kept).
:func:`figure_formats` reads a format list such as ``"png,pdf"`` (``lyapcert fit
--figure-format``) and refuses an unknown format with a
:class:`~lyapcert.errors.UnknownNameError` naming the valid ones.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
from matplotlib.figure import Figure

from ..atomic import atomic_path
from ..errors import InvalidInputError, UnknownNameError
from .style import STYLE, figure_style

#: The formats figures can be written in, the first being the default.
FIGURE_FORMATS = ("png", "pdf", "svg")
#: Metadata that would make two writes of one figure differ (dates), left out.
_METADATA = {"pdf": {"CreationDate": None}, "svg": {"Date": None}, "png": {}}


def figure_formats(spec: str | Iterable[str] | None) -> tuple[str, ...]:
    """The formats of ``spec``: a comma list (``"png,pdf"``), a sequence of names, or None
    for ``("png",)``; lower-cased, duplicates dropped, order kept.

    Raises:
        UnknownNameError: a format is not one of :data:`FIGURE_FORMATS`.
        InvalidInputError: ``spec`` names no format at all (``""``).
    """
    if spec is None:
        return FIGURE_FORMATS[:1]
    items = spec.split(",") if isinstance(spec, str) else list(spec)
    names: list[str] = []
    for item in items:
        name = str(item).strip().lower().lstrip(".")
        if not name:
            continue
        if name not in FIGURE_FORMATS:
            raise UnknownNameError(
                f"unknown figure format {str(item).strip()!r}; expected one of {', '.join(FIGURE_FORMATS)} "
                "or a comma list of them such as png,pdf"
            )
        if name not in names:
            names.append(name)
    if not names:
        raise InvalidInputError(
            f"no figure format given ({spec!r}); expected one of {', '.join(FIGURE_FORMATS)} "
            "or a comma list of them such as png,pdf"
        )
    return tuple(names)


def figure_of(fig_or_ax: Any) -> Figure:
    """The :class:`~matplotlib.figure.Figure` of a figure or an axes."""
    if isinstance(fig_or_ax, Figure):
        return fig_or_ax
    fig = getattr(fig_or_ax, "figure", None)
    if not isinstance(fig, Figure):
        raise InvalidInputError(f"expected a matplotlib Figure or Axes; got {type(fig_or_ax).__name__}")
    return fig


def save_figure(
    fig_or_ax: Any,
    path: str | Path,
    formats: str | Iterable[str] | None = None,
    *,
    dpi: float | None = None,
    close: bool = True,
) -> list[Path]:
    """Write the figure of ``fig_or_ax`` to ``path`` in each of ``formats``; returns the paths.

    Args:
        fig_or_ax: a Figure, or an Axes whose figure is written.
        path: the file; its suffix is replaced by each format's (``field.png`` with
            ``formats="png,pdf"`` writes ``field.png`` and ``field.pdf``). With ``formats``
            given, a suffix that is not a format is kept and the format's appended.
        formats: see :func:`figure_formats`; None: the format named by ``path``'s suffix
            (an unknown one is refused), PNG for a path without a suffix.
        dpi: of PNG (and of anything rasterised in PDF/SVG); default :data:`STYLE`'s 150.
        close: close the figure afterwards (scripts and the command line write many).

    Raises:
        UnknownNameError: an unknown format (nothing is written).
    """
    fig = figure_of(fig_or_ax)
    path = Path(path)
    suffix = path.suffix.lower().lstrip(".")
    if formats is None:
        formats = suffix or None
    names = figure_formats(formats)
    stem = path.with_suffix("") if suffix in FIGURE_FORMATS else path
    path.parent.mkdir(parents=True, exist_ok=True)
    written = []
    with figure_style():
        for name in names:
            target = stem.with_name(f"{stem.name}.{name}")
            with atomic_path(target) as tmp:  # the old file or the whole new one
                fig.savefig(tmp, format=name, dpi=dpi or STYLE["savefig.dpi"], metadata=_METADATA[name])
            written.append(target)
    if close:
        plt.close(fig)
    return written


def figure_paths(written: list[Path], kind: str = "figure") -> dict[str, Path]:
    """``{kind: first, f"{kind} ({fmt})": other, ...}``: the files of one figure by kind, as
    the ``save`` methods of runs and reports return them."""
    return {(kind if i == 0 else f"{kind} ({p.suffix.lstrip('.')})"): p for i, p in enumerate(written)}
