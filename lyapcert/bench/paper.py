"""The paper's Tables I-III as published (``reshaped-energy-functions.txt``).

The paper does not state its SEA discretisation, its V_rmse units or its number of seeds, so
a comparison with lyapcert's results (:mod:`lyapcert.bench.tables`) is of orderings and
magnitudes, not of digits.
"""

from __future__ import annotations

#: Table I: (unique minimum, multiple motions, single-step learning, learning energy
#: non-radially increasing trajectories) per family. The paper writes "WASQF" for WSAQF.
PAPER_TABLE_ONE: dict[str, tuple[bool, bool, bool, bool]] = {
    "qf": (True, True, False, False),
    "wsaqf": (True, True, False, False),
    "sos": (False, True, False, False),
    "icnn": (True, True, True, False),
    "neum": (True, True, False, False),
    "ref": (True, True, True, True),
}

#: Table II: shape -> energy -> ((SEA mean, std), (VMSE mean, std)).
PAPER_TABLE_TWO: dict[str, dict[str, tuple[tuple[float, float], tuple[float, float]]]] = {
    "BendedLine": {
        "ref": ((59.96, 40.63), (2.06, 0.69)),
        "neum": ((211.02, 127.24), (2.05, 0.59)),
        "wsaqf": ((59.32, 42.01), (1.70, 0.60)),
    },
    "DoubleBendedLine": {
        "ref": ((71.22, 45.19), (1.51, 0.17)),
        "neum": ((180.53, 107.18), (1.51, 0.17)),
        "wsaqf": ((67.76, 35.99), (1.41, 0.12)),
    },
    "JShape_2": {
        "ref": ((156.56, 65.12), (4.34, 0.26)),
        "neum": ((152.20, 66.67), (3.63, 0.44)),
        "wsaqf": ((160.96, 81.40), (3.76, 0.46)),
    },
    "Leaf_1": {
        "ref": ((130.61, 48.77), (2.73, 0.31)),
        "neum": ((131.84, 81.81), (2.31, 0.24)),
        "wsaqf": ((142.39, 53.36), (2.21, 0.26)),
    },
    "Leaf_2": {
        "ref": ((74.51, 17.52), (2.75, 0.42)),
        "neum": ((80.54, 30.84), (2.63, 0.33)),
        "wsaqf": ((87.90, 31.73), (2.64, 0.33)),
    },
    "Snake": {
        "ref": ((125.61, 51.82), (2.46, 0.27)),
        "neum": ((118.58, 34.62), (2.28, 0.23)),
        "wsaqf": ((303.27, 246.03), (2.53, 0.31)),
    },
}

#: Table III (all 26 single shapes): energy -> ((SEA mean, min, max), (V_rmse mean, min, max)).
PAPER_TABLE_THREE: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]] = {
    "ref": ((71.30, 13.90, 507.5), (1.44, 1.27, 10.81)),
    "neum": ((78.43, 2.10, 754.43), (1.24, 1.21, 9.17)),
    "wsaqf": ((81.80, 5.00, 881.44), (1.33, 1.2, 9.37)),
}

#: The families the paper's Tables II and III compare, in its column order.
PAPER_ENERGIES: tuple[str, ...] = ("ref", "neum", "wsaqf")

#: The paper's names of the energy families.
NAMES = {"qf": "QF", "wsaqf": "WSAQF", "sos": "SOS", "icnn": "ICNN", "neum": "NEUM", "ref": "REF"}


#: The number of single-motion shapes Table III summarises.
TABLE_THREE_SHAPES = 26


def feasible_mean(lo: float, hi: float, n: int = TABLE_THREE_SHAPES) -> tuple[float, float]:
    """The range an arithmetic mean of ``n`` values can take when their smallest is ``lo`` and
    their largest ``hi``: one value at each end, the other ``n - 2`` anywhere between."""
    return (hi + (n - 1) * lo) / n, (lo + (n - 1) * hi) / n


def table_three_inconsistencies(n: int = TABLE_THREE_SHAPES) -> list[str]:
    """The printed Table III means that no arithmetic mean of ``n`` values within the printed
    range can equal, with the arithmetic."""
    out = []
    for e, stats in PAPER_TABLE_THREE.items():
        for metric, (mean, lo, hi) in zip(("SEA", "V_rmse"), stats):
            a, b = feasible_mean(lo, hi, n)
            if not a <= mean <= b:
                out.append(
                    f"{NAMES[e]} {metric}: printed mean {mean} but {n} values in [{lo}, {hi}] have a mean "
                    f"in [{a:.3f}, {b:.3f}] ((max + {n - 1} min) / {n} = {a:.3f})"
                )
    return out
