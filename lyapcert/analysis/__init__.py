"""Analysis of demonstrations and learned motions.

* :mod:`.radial` -- radial-contradiction diagnostics (the paper's Figs. 2-3);
* :mod:`.crossings` -- self-crossing demonstrations, along which no energy decreases;
* :mod:`.alignment` -- energy alignment E1 / E2 (Eqs. 25-26) and the alignment map;
* :mod:`.metrics` -- V_rmse, SEA, DTW, final distance.
"""

from .alignment import Alignment, energy_alignment
from .crossings import Crossing, DemoCrossings, demo_crossings, self_crossings
from .metrics import dtw_distance, final_distance, resample_by_arc_length, swept_error_area, velocity_rmse
from .radial import (
    DemoContradictions,
    RadialContradictions,
    WitnessPair,
    demo_contradictions,
    is_radially_increasing,
    radial_contradictions,
    resolves,
)

__all__ = [
    "Alignment",
    "Crossing",
    "DemoCrossings",
    "DemoContradictions",
    "RadialContradictions",
    "WitnessPair",
    "demo_contradictions",
    "demo_crossings",
    "dtw_distance",
    "energy_alignment",
    "final_distance",
    "is_radially_increasing",
    "radial_contradictions",
    "resample_by_arc_length",
    "resolves",
    "self_crossings",
    "swept_error_area",
    "velocity_rmse",
]
