"""How much of each radial contradiction every family resolves, per set and fit method.

Table I's last column condenses this to one tick per family; the table here keeps the detail:
for every shape of the sweeps that has radial-contradiction witness pairs (the curated
contradictory sets and the LASA shapes that contain some), and every family, the share of
witness pairs the learned energy resolves (``V`` lower at the later, farther point of the
pair) and E1 (Eq. 25), for each fit method. Several seeds of one cell are restarts, chosen
by the training objective (:func:`lyapcert.bench.tables.chosen_restarts`), never by the
share itself.

A set whose demonstrations cross themselves (``loop_out``) is marked: no energy of any family
decreases along such a demonstration (:mod:`lyapcert.analysis.crossings`), so its share
measures a pointwise proxy, not whether the motion can be certified.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from ..analysis.curated import SELF_CROSSING
from .tables import chosen_restarts

Row = dict[str, Any]


def _cell(rows: list[Row]) -> str:
    if not rows:
        return ""
    r = chosen_restarts(rows)[0]
    share, e1 = float(r.get("radial_resolved_share", math.nan)), float(r.get("e1", math.nan))
    n = len(rows)
    return f"{share:.2f} ({e1:.2f})" + (f" [{n}]" if n > 1 else "")


def expressiveness_markdown(rows: Sequence[Row]) -> str:
    """The table of the module docstring, as Markdown."""
    ok = [r for r in rows if r.get("status") == "ok" and (r.get("radial_witnesses") or 0) > 0]
    if not ok:
        return "no cell with radial-contradiction witness pairs"
    shapes = list(dict.fromkeys(str(r["shape"]) for r in ok))
    fits = list(dict.fromkeys(str(r.get("fit")) for r in ok))
    families = list(dict.fromkeys(str(r["energy"]) for r in ok))
    lines = [
        "# Radial contradictions resolved, per set and fit",
        "",
        "Each entry: share of witness pairs resolved (E1), for the fit method of the column; "
        "[k]: k seeds, the one the training objective picks is shown (lowest training loss "
        "for a joint fit, lowest E2 for an energy-first fit).",
        "",
    ]
    head = "| set | pairs | family | " + " | ".join(fits) + " |"
    lines += [head, "|---|---|---|" + "---|" * len(fits)]
    for shape in shapes:
        srows = [r for r in ok if str(r["shape"]) == shape]
        pairs = max(int(r["radial_witnesses"]) for r in srows)
        name = f"{shape} (crosses itself)" if shape in SELF_CROSSING else shape
        for fam in families:
            frows = [r for r in srows if str(r["energy"]) == fam]
            if not frows:
                continue
            cells = [_cell([r for r in frows if str(r.get("fit")) == fit]) for fit in fits]
            lines.append(f"| {name} | {pairs} | {fam.upper()} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
