"""Axis-aligned boxes around data: the extent of the samples, pushed out by a margin.

For an extent ``[lo, hi]`` with widths ``w = hi - lo`` and a margin ``m``, the padded box is
``[lo - m w', hi + m w']`` with ``w'_j = max(w_j, 1e-2 max_k w_k)``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: An axis of the bounding box narrower than this fraction of the widest axis is treated as
#: this wide when the margin is added, so a degenerate (flat) axis still gets a margin.
_MIN_RELATIVE_WIDTH = 1e-2


def pad_box(lo: Any, hi: Any, margin: float, flat_width: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """The box ``[lo, hi]`` pushed out by ``margin`` times its width along each axis.

    An axis narrower than ``1e-2`` times the widest is padded as if it were that wide, so that
    a flat axis still gets a (small) margin; ``flat_width`` stands in for the widest axis when
    the box is a single point. :meth:`~lyapcert.data.Demonstrations.bounding_box` is this applied to the
    samples' extent; ``lyapcert audit`` applies it to the extent a run saved.
    """
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    width = hi - lo
    widest = float(width.max())
    if widest <= 0:  # every sample on the target (only possible with an explicit scale)
        widest = flat_width
    width = np.maximum(width, _MIN_RELATIVE_WIDTH * widest)
    return lo - margin * width, hi + margin * width
