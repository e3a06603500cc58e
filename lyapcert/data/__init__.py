"""Demonstrations: the container every lyapcert model is trained on, and its loaders.

* :mod:`.demonstrations` -- :class:`Demonstrations`, the validated container;
* :mod:`.arrays` -- :func:`from_arrays`, building one from arrays;
* :mod:`.files` -- :func:`load_npz`, :func:`save_npz`, :func:`load_csv`;
* :mod:`.lasa` -- :func:`load_lasa`, :data:`LASA_NAMES`, :data:`LASA_HARDEST6`;
* :mod:`.boxes` -- :func:`pad_box`, the padded extent of the samples;
* :mod:`.validation` -- the checks the others share.

Conventions
-----------
* A demonstration set holds ``L`` demos; demo ``i`` has ``T_i >= 2`` samples of an
  ``n``-dimensional state (``n >= 2``): positions and velocities of shape ``(T_i, n)`` and
  times of shape ``(T_i,)``, strictly increasing. Everything is float64, in *data units*
  (for LASA: millimetres and millimetres per second). ``Demonstrations.units`` names the
  length unit when it is known (``"mm"`` for LASA, an ``.npz`` file's ``units`` entry,
  ``from_arrays(units=...)``), for the figures' axis labels; it is never used to convert.
* All demos converge to one common ``target`` (shape ``(n,)``).
* Training happens in *scaled coordinates* centred on the target::

      x_s = (x - target) / scale        v_s = v / scale

  Time is *not* rescaled, so a vector field ``f_s`` learned in scaled coordinates maps back
  to data units as ``f_data(x) = scale * f_s((x - target) / scale)``. The target is the
  origin of the scaled coordinates.
* When a loader builds the container, ``scale`` defaults to the largest distance of any
  sample from the target (``max |x - target|``, Euclidean), so scaled data lie in the unit
  ball.

Errors
------
* :class:`~lyapcert.errors.DimensionError` -- an array has the wrong shape: wrong number of
  axes, state dimension below 2 or differing between demos, velocities not shaped like
  positions, times not as long as the positions.
* :class:`~lyapcert.errors.InvalidInputError` -- a value is not acceptable: non-numeric,
  NaN/inf, fewer than 2 samples, empty demo list, non-positive scale or step.
* :class:`~lyapcert.errors.DataError` -- the data are inconsistent: no common target, times
  not strictly increasing, different numbers of demos in positions and velocities, a file
  without the expected keys or columns.
* :class:`~lyapcert.errors.UnknownNameError` -- a LASA shape name that does not exist.
"""

from .arrays import from_arrays
from .boxes import pad_box
from .demonstrations import Demonstrations
from .files import load_csv, load_npz, save_npz
from .lasa import LASA_HARDEST6, LASA_NAMES, load_lasa

__all__ = [
    "Demonstrations",
    "from_arrays",
    "load_npz",
    "save_npz",
    "load_csv",
    "load_lasa",
    "LASA_NAMES",
    "LASA_HARDEST6",
    "pad_box",
]
