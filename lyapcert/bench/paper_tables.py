"""The paper's Tables I-III as published, and lyapcert's results laid beside them.

The numbers are copied from the paper (``reshaped-energy-functions.txt``, Tables I-III). The
paper does not state its SEA discretisation, its V_rmse units or its number of seeds, so
the comparison is of orderings and magnitudes, not of digits: lyapcert's SEA is
:func:`lyapcert.analysis.swept_error_area` in mm² (data units) and V_rmse is in mm/s.
"""

from __future__ import annotations

import math
from typing import Any, Iterable, Sequence

import numpy as np

from .sweep import finite_mean, finite_values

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
    "BendedLine": {"ref": ((59.96, 40.63), (2.06, 0.69)), "neum": ((211.02, 127.24), (2.05, 0.59)),
                   "wsaqf": ((59.32, 42.01), (1.70, 0.60))},
    "DoubleBendedLine": {"ref": ((71.22, 45.19), (1.51, 0.17)), "neum": ((180.53, 107.18), (1.51, 0.17)),
                         "wsaqf": ((67.76, 35.99), (1.41, 0.12))},
    "JShape_2": {"ref": ((156.56, 65.12), (4.34, 0.26)), "neum": ((152.20, 66.67), (3.63, 0.44)),
                 "wsaqf": ((160.96, 81.40), (3.76, 0.46))},
    "Leaf_1": {"ref": ((130.61, 48.77), (2.73, 0.31)), "neum": ((131.84, 81.81), (2.31, 0.24)),
               "wsaqf": ((142.39, 53.36), (2.21, 0.26))},
    "Leaf_2": {"ref": ((74.51, 17.52), (2.75, 0.42)), "neum": ((80.54, 30.84), (2.63, 0.33)),
               "wsaqf": ((87.90, 31.73), (2.64, 0.33))},
    "Snake": {"ref": ((125.61, 51.82), (2.46, 0.27)), "neum": ((118.58, 34.62), (2.28, 0.23)),
              "wsaqf": ((303.27, 246.03), (2.53, 0.31))},
}

#: Table III (all 26 single shapes): energy -> ((SEA mean, min, max), (V_rmse mean, min, max)).
PAPER_TABLE_THREE: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]] = {
    "ref": ((71.30, 13.90, 507.5), (1.44, 1.27, 10.81)),
    "neum": ((78.43, 2.10, 754.43), (1.24, 1.21, 9.17)),
    "wsaqf": ((81.80, 5.00, 881.44), (1.33, 1.2, 9.37)),
}

NAMES = {"qf": "QF", "wsaqf": "WSAQF", "sos": "SOS", "icnn": "ICNN", "neum": "NEUM", "ref": "REF"}


def _vals(rows: Iterable[dict[str, Any]], key: str) -> np.ndarray:
    return finite_values(r.get(key) for r in rows)


def _ms(a: np.ndarray) -> str:
    if not a.size:
        return "–"
    return f"{a.mean():.2f}" if a.size == 1 else f"{a.mean():.2f} ({a.std(ddof=1):.2f})"


def _ok_by(rows: Sequence[dict[str, Any]]) -> dict[tuple[str, str], list[dict[str, Any]]]:
    by: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in rows:
        if r.get("status") == "ok":
            by.setdefault((r["energy"], r["shape"]), []).append(r)
    return by


def table_two_comparison(rows: Sequence[dict[str, Any]], energies: Sequence[str] = ("ref", "neum", "wsaqf")) -> str:
    """Markdown: per shape of the paper's Table II, SEA and V_rmse of each energy, lyapcert
    (mean (std) over seeds) beside the paper, and the energy with the lowest mean SEA in each."""
    by = _ok_by(rows)
    head = ["Shape"] + [f"{NAMES[e]} SEA lyapcert / paper" for e in energies] + \
        [f"{NAMES[e]} V_rmse lyapcert / paper" for e in energies] + ["best SEA lyapcert / paper"]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(["---"] + ["---:"] * (len(head) - 2) + ["---"]) + "|"]
    for shape, paper in PAPER_TABLE_TWO.items():
        sea = {e: _vals(by.get((e, shape), []), "sea_mean") for e in energies}
        vr = {e: _vals(by.get((e, shape), []), "v_rmse") for e in energies}
        cells = [shape]
        cells += [f"{_ms(sea[e])} / {paper[e][0][0]:.2f} ({paper[e][0][1]:.2f})" for e in energies]
        cells += [f"{_ms(vr[e])} / {paper[e][1][0]:.2f} ({paper[e][1][1]:.2f})" for e in energies]
        ours = [e for e in energies if sea[e].size]
        best = NAMES[min(ours, key=lambda e: sea[e].mean())] if ours else "–"
        cells.append(f"{best} / {NAMES[min(energies, key=lambda e: paper[e][0][0])]}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def table_three_comparison(rows: Sequence[dict[str, Any]], energies: Sequence[str] = ("ref", "neum", "wsaqf")) -> str:
    """Markdown: per energy, mean [min-max] over shapes of the per-shape seed means of SEA and
    V_rmse, lyapcert beside the paper's Table III, the median SEA over shapes (the mean is
    dominated by single failed reproductions), and the number of shapes."""
    by = _ok_by(rows)
    lines = ["| Energy | SEA lyapcert | SEA paper | SEA median lyapcert | V_rmse lyapcert | V_rmse paper | shapes |",
             "|---|---:|---:|---:|---:|---:|---:|"]
    for e in energies:
        shapes = sorted({sh for (en, sh) in by if en == e})
        cells = [NAMES[e]]
        for k, key in enumerate(("sea_mean", "v_rmse")):
            per = finite_values(finite_mean(r[key] for r in by[(e, sh)]) for sh in shapes)
            cells.append(f"{per.mean():.2f} [{per.min():.2f}-{per.max():.2f}]" if per.size else "–")
            p = PAPER_TABLE_THREE.get(e)
            cells.append(f"{p[k][0]} [{p[k][1]}-{p[k][2]}]" if p else "–")
            if key == "sea_mean":
                cells.append(f"{np.median(per):.2f}" if per.size else "–")
        cells.append(str(len(shapes)))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def sea_ordering(rows: Sequence[dict[str, Any]], energies: Sequence[str]) -> list[tuple[str, float, int]]:
    """``[(energy, mean over shapes of the per-shape mean SEA, shapes won)]``, best first, over
    the shapes on which every energy in ``energies`` has an ok cell."""
    by = _ok_by(rows)
    shapes = sorted({sh for (_, sh) in by})
    common = [sh for sh in shapes if all(_vals(by.get((e, sh), []), "sea_mean").size for e in energies)]
    means = {e: np.array([_vals(by[(e, sh)], "sea_mean").mean() for sh in common]) for e in energies}
    wins = {e: 0 for e in energies}
    for i in range(len(common)):
        wins[min(energies, key=lambda e: means[e][i])] += 1
    out = [(e, float(means[e].mean()) if len(common) else math.nan, wins[e]) for e in energies]
    return sorted(out, key=lambda t: t[1])


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m lyapcert.bench.paper_tables DIR [DIR ...]``: Tables II and III of the cells in the
    given ``lyapcert bench`` directories beside the paper's, and the SEA ordering."""
    from .sweep import result_rows_from_argv

    rows, status = result_rows_from_argv(argv, "lyapcert.bench.paper_tables", main.__doc__ or "")
    if rows is None:
        return status
    energies = [e for e in ("ref", "neum", "wsaqf") if any(r["energy"] == e for r in rows)]
    print("## Table II (the paper's six shapes), lyapcert / paper\n")
    print(table_two_comparison(rows, energies) + "\n")
    print("## Table III (every shape in the cells), lyapcert / paper\n")
    print(table_three_comparison(rows, energies) + "\n")
    fams = list(dict.fromkeys(r["energy"] for r in rows))
    print("## Mean SEA over the shapes every family has, best first (shapes won)\n")
    for e, m, w in sea_ordering(rows, fams):
        print(f"- {NAMES.get(e, e)}: {m:.2f} ({w})")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
