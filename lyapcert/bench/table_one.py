"""Table I of the paper, measured from ``lyapcert bench`` results rather than asserted.

The paper's Table I ticks four properties per energy family. Each column is measured here
from the cell rows of one or more sweep directories (:func:`lyapcert.bench.sweep.load_rows`):

* **Unique minimum** -- no cell of the family whose audit found a spurious critical point
  (``audit_critical_point``: a point with ``gradV = 0`` away from the target) or a point with
  ``V <= 0`` (``audit_positivity``). Falsification, not proof: a tick means "none found in
  N audited models".
* **Multiple motions** -- the ``Multi_Models_1..4`` cells: every rollout of every cell
  converged to the target. The mean SEA is given beside it.
* **Single-step learning** -- every cell trained with ``fit = "joint"`` (V and o together
  through Eq. 2) finished with status ``ok``. In lyapcert this is a property of the training
  pipeline, not of the energy: the projection of Eq. 5 trains any differentiable energy jointly.
* **Non-radially-increasing trajectories** -- on the curated sets that contain radial
  contradictions by construction (:func:`lyapcert.analysis.curated.label`), the mean share of
  radial-contradiction witness pairs the learned energy resolves (``V`` lower at the later
  point) and the mean E1 (Eq. 25; 0 is perfect alignment), per fit method; the tick follows
  the fit method with the highest share. A radially increasing energy resolves none by
  construction. Tick at share >= :data:`RESOLVED_TICK`, "partly" above 0.

::

    python -m lyapcert.bench.table_one results/hardest6 results/all26 results/multi results/curated
"""

from __future__ import annotations

import math
import sys
from typing import Any, Iterable, Sequence

from .paper_tables import NAMES, PAPER_TABLE_ONE
from .sweep import finite_mean

COLUMNS = ("Unique minimum", "Multiple motions", "Single-step learning", "Non-radially-increasing trajectories")

#: Mean resolved share of witness pairs at or above which the last column is ticked.
RESOLVED_TICK = 0.9

TICK, CROSS, NO_DATA = "✓", "—", "n/a"


def _ok(rows: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    return [r for r in rows if r.get("status") == "ok"]


def _count(r: dict[str, Any], key: str) -> int:
    v = r.get(key)
    return int(v) if v is not None and not (isinstance(v, float) and math.isnan(v)) else 0


def _contradictory_sets() -> set[str]:
    from ..analysis.curated import SETS, label

    return {name for name in SETS if label(name)}


def measure(rows: Sequence[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per energy family: the four measured columns, each ``{"tick": str, "evidence": str, ...}``.

    A column without cells for a family is ``"n/a"`` (not a cross).
    """
    contradictory = _contradictory_sets()
    families = list(dict.fromkeys(r["energy"] for r in rows))
    table: dict[str, dict[str, Any]] = {}
    for fam in families:
        fam_rows = [r for r in rows if r["energy"] == fam]
        ok = _ok(fam_rows)
        audited = [r for r in ok if r.get("audit_verdict")]
        cols: dict[str, Any] = {}

        bad = [r for r in audited if _count(r, "audit_critical_point") + _count(r, "audit_positivity") > 0]
        if audited:
            cols["Unique minimum"] = {
                "tick": TICK if not bad else CROSS, "bad": len(bad), "n": len(audited),
                "evidence": f"{len(bad)}/{len(audited)} audited models with a critical point or V <= 0"
                + (": " + ", ".join(f"{r['shape']} s{r['seed']}" for r in bad[:4]) + (" ..." if len(bad) > 4 else "") if bad else ""),
            }
        else:
            cols["Unique minimum"] = {"tick": NO_DATA, "evidence": "no audited cell"}

        multi_all = [r for r in fam_rows if str(r["shape"]).startswith("Multi_Models")]
        multi = _ok(multi_all)
        if multi_all:
            conv = sum(bool(r["all_converged"]) for r in multi)
            good = conv == len(multi_all)
            cols["Multiple motions"] = {
                "tick": TICK if good else CROSS, "n": len(multi_all), "converged": conv,
                "evidence": f"{conv}/{len(multi_all)} Multi_Models cells with every rollout converged, "
                            f"mean SEA {finite_mean(r['sea_mean'] for r in multi):.3g}",
            }
        else:
            cols["Multiple motions"] = {"tick": NO_DATA, "evidence": "no Multi_Models cell"}

        joint = [r for r in fam_rows if r.get("fit") == "joint"]
        if joint:
            n_ok = sum(r["status"] == "ok" for r in joint)
            cols["Single-step learning"] = {
                "tick": TICK if n_ok == len(joint) else CROSS, "n": len(joint), "ok": n_ok,
                "evidence": f"{n_ok}/{len(joint)} cells trained jointly (Eq. 2) without error",
            }
        else:
            cols["Single-step learning"] = {"tick": NO_DATA, "evidence": "no joint-fit cell"}

        cur = [r for r in ok if r["shape"] in contradictory and (r.get("radial_witnesses") or 0) > 0]
        if cur:
            per_fit = {}
            for fit in dict.fromkeys(str(r.get("fit")) for r in cur):
                rs = [r for r in cur if str(r.get("fit")) == fit]
                per_fit[fit] = (finite_mean(r["radial_resolved_share"] for r in rs), finite_mean(r["e1"] for r in rs), rs)
            best = max(per_fit, key=lambda k: per_fit[k][0])
            share, e1, _ = per_fit[best]
            tick = TICK if share >= RESOLVED_TICK else ("partly" if share > 0 else CROSS)
            cols["Non-radially-increasing trajectories"] = {
                "tick": tick, "share": share, "e1": e1, "n": len(cur), "fit": best,
                "evidence": "; ".join(
                    f"{fit}: resolved share {sh:.2f}, E1 {e:.3f} over {len(rs)} cells "
                    f"({', '.join(sorted({r['shape'] for r in rs}))})" for fit, (sh, e, rs) in per_fit.items()),
            }
        else:
            cols["Non-radially-increasing trajectories"] = {"tick": NO_DATA, "evidence": "no curated contradictory cell"}
        table[fam] = cols
    return table


def table_one_markdown(rows: Sequence[dict[str, Any]], sources: Sequence[str] = ()) -> str:
    """The measured Table I beside the paper's, the evidence for each entry and where they differ."""
    table = measure(rows)
    names = NAMES
    lines = ["# Table I, measured", ""]
    if sources:
        lines += ["From the cells in " + ", ".join(f"`{s}`" for s in sources) + ".", ""]
    head = "| Family | " + " | ".join(f"{c} (measured / paper)" for c in COLUMNS) + " |"
    lines += [head, "|---|" + "---|" * len(COLUMNS)]
    diffs = []
    for fam, cols in table.items():
        paper = PAPER_TABLE_ONE.get(fam)
        cells = []
        for k, c in enumerate(COLUMNS):
            got = cols[c]["tick"]
            claimed = (TICK if paper[k] else CROSS) if paper else NO_DATA
            cells.append(f"{got} / {claimed}")
            if paper and got != NO_DATA and (got == TICK) != paper[k]:
                diffs.append(f"- {names.get(fam, fam)}, {c}: measured {got}, paper {claimed}: {cols[c]['evidence']}.")
        lines.append(f"| {names.get(fam, fam)} | " + " | ".join(cells) + " |")
    lines += ["", "## Evidence", ""]
    for fam, cols in table.items():
        lines.append(f"- **{names.get(fam, fam)}**: " + "; ".join(f"{c.lower()}: {cols[c]['evidence']}" for c in COLUMNS) + ".")
    lines += ["", "## Where measured and claimed differ", ""]
    lines += diffs or ["- nowhere."]
    lines.append("")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m lyapcert.bench.table_one DIR [DIR ...]``: print the measured Table I (Markdown)."""
    from .sweep import result_rows_from_argv

    rows, status = result_rows_from_argv(argv, "lyapcert.bench.table_one", __doc__ or "")
    if rows is None:
        return status
    print(table_one_markdown(rows, sources=list(sys.argv[1:] if argv is None else argv)))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
