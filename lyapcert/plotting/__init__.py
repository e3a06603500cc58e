"""Figures: every figure lyapcert draws, as a function returning the Matplotlib Figure, the
axes-level functions behind them, the shared style and the writer.

Figure functions (each returns a :class:`matplotlib.figure.Figure`; the file the command
line writes is named after it):

* :func:`field_figure` -- ``field.png`` of ``lyapcert fit``: in 2-D the energy's level sets
  with the field's streamlines, the demonstrations and the rollouts (the paper's Figs. 6 and
  8); in 3-D the paths beside the energy on the three planes through the target;
* :func:`audit_figure`, :func:`certificate_figure` -- ``audit.png`` and ``certificate.png``
  of ``lyapcert audit``, in the data's units with the demonstrations given ``demos=``;
* :func:`alignment_figure`, :func:`radial_contradiction_figure` -- ``alignment_map.png``
  and ``radial_contradiction.png`` of ``lyapcert diagnose`` (Figs. 1/9 and 2);
* :func:`loss_figure` -- the training loss.

The axes-level functions (:func:`plot_energy_and_field`, :func:`plot_paths_3d`,
:func:`plot_energy_slices_3d`, :func:`plot_alignment_map`, :func:`plot_radial_contradiction`,
:func:`plot_loss`) draw on a given ``ax`` (or a new figure's) and return the axes, for
figures of several panels. :func:`save_figure` writes PNG, PDF and SVG (``formats="png,pdf"``).

Coordinates and units: everything is drawn in the data's units, the axes labelled with
``Demonstrations.units`` (``"mm"`` for LASA; no unit when ``None``); models are evaluated in
their training coordinates ``(x - target) / scale`` and mapped back. The energy ``V`` has no
unit; its bands sit at quantiles (equal areas). The look is set in one place,
:mod:`lyapcert.plotting.style` (:data:`STYLE`, applied by :func:`figure_style` around every
figure function; global ``rcParams`` are never changed). Legends sit below the axes, off the
data.

Modules: :mod:`.style`, :mod:`.save`, :mod:`.energy` (level sets, colour bar, grids),
:mod:`.fields`, :mod:`.paths3d`, :mod:`.diagnostics`, :mod:`.training`, :mod:`.reports`.
"""

from .diagnostics import alignment_figure, plot_alignment_map, plot_radial_contradiction, radial_contradiction_figure
from .energy import evaluate_on_grid
from .fields import field_figure, plot_energy_and_field
from .paths3d import plot_energy_slices_3d, plot_paths_3d
from .reports import audit_figure, certificate_figure
from .save import FIGURE_FORMATS, figure_formats, save_figure
from .style import COLOURS, STYLE, figure_style
from .training import loss_figure, plot_loss

__all__ = [
    "COLOURS",
    "FIGURE_FORMATS",
    "STYLE",
    "alignment_figure",
    "audit_figure",
    "certificate_figure",
    "evaluate_on_grid",
    "field_figure",
    "figure_formats",
    "figure_style",
    "loss_figure",
    "plot_alignment_map",
    "plot_energy_and_field",
    "plot_energy_slices_3d",
    "plot_loss",
    "plot_paths_3d",
    "plot_radial_contradiction",
    "radial_contradiction_figure",
    "save_figure",
]
