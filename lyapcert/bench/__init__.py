"""``lyapcert bench``: the energy comparison over (energy, shape, seed) cells, and its tables.

* :mod:`.shapes` -- the shapes and named shape groups a sweep runs on;
* :mod:`.cells` -- one cell: :class:`SweepSettings`, :func:`run_cell`, the row's :data:`COLUMNS`;
* :mod:`.store` -- the output directory: cell files (checked when read), ``cells.csv``/``cells.json``,
  ``summary.md``, the lock;
* :mod:`.record` -- ``sweep.json``: the sweep's settings and every run (started, then finished,
  interrupted or failed);
* :mod:`.sweep` -- :func:`run_sweep`: the cells not yet done, inline or through any executor;
* :mod:`.tables` -- Markdown tables of the rows: ``summary.md``'s Tables II and III, Table I
  measured, Tables II and III beside the paper's;
* :mod:`.paper` -- the paper's Tables I-III as published.
"""

from .cells import COLUMNS, SweepSettings, run_cell
from .shapes import resolve_shapes
from .store import load_result_dirs, load_rows, summarise
from .sweep import run_sweep

__all__ = [
    "COLUMNS",
    "SweepSettings",
    "load_result_dirs",
    "load_rows",
    "resolve_shapes",
    "run_cell",
    "run_sweep",
    "summarise",
]
