"""Markdown tables of sweep rows (:data:`~lyapcert.bench.cells.COLUMNS`).

* :func:`summary_markdown` -- a sweep's ``summary.md``: Table II (shapes x energies, SEA and
  V_rmse, mean (std) over seeds) and Table III (per energy, mean [min-max] over shapes);
* :func:`table_one_markdown` -- the paper's Table I measured from the rows
  (:func:`measure_table_one`) beside the published one;
* :func:`paper_tables_markdown` -- Tables II and III beside the published ones
  (:func:`table_two_comparison`, :func:`table_three_comparison`) and the SEA ordering of the
  families (:func:`sea_ordering`).

Every statistic is over the rows with ``status == "ok"`` and over finite values only
(:func:`finite_values`), and each experiment counts once: rows holding one cell twice with the
same results are refused (:func:`check_counted_once`; pool directories with
:func:`lyapcert.bench.store.load_result_dirs`). lyapcert's SEA is :func:`lyapcert.analysis.swept_error_area` in
data units² (mm² for LASA) and V_rmse is in data units per second.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from ..analysis.curated import SELF_CROSSING, SETS, label
from ..errors import InvalidInputError
from .cells import CERT_VERDICTS, COLUMNS
from .paper import (
    NAMES,
    PAPER_ENERGIES,
    PAPER_TABLE_ONE,
    PAPER_TABLE_THREE,
    PAPER_TABLE_TWO,
    table_three_inconsistencies,
)

Row = dict[str, Any]


def finite_values(vals: Iterable[Any]) -> np.ndarray:
    """The finite numbers among ``vals`` (``None``, NaN and inf dropped), as an array."""
    a = np.array([float(v) for v in vals if v is not None], dtype=float)
    return a[np.isfinite(a)]


def finite_mean(vals: Iterable[Any]) -> float:
    """Mean of :func:`finite_values` (NaN when there are none)."""
    a = finite_values(vals)
    return float(a.mean()) if a.size else float("nan")


# ----------------------------------------------------------------------------- one cell, counted once

#: The columns that name a cell: (energy, shape, seed) is its file, fit and epochs its training.
IDENTITY_COLUMNS: tuple[str, ...] = ("energy", "shape", "seed", "fit", "epochs")

#: Wall times: the machine's and its load's, not the cell's result.
TIMING_COLUMNS: tuple[str, ...] = ("train_s", "eval_s", "audit_s", "cert_s", "global_s", "total_s")

#: The verification columns of each proof (verdict first), with its time: a sweep with
#: ``--certify`` has them, one without has ``None``, for the same trained model.
VERIFICATION_GROUPS: dict[str, tuple[str, ...]] = {
    "box": ("cert_verdict", "cert_proved", "cert_boxes", "cert_s"),
    "global": ("global_verdict", "global_s"),
}

#: What two copies of one experiment agree on: every column but its name, the timings, the
#: verification columns and the error text (which may quote times or paths).
METRIC_COLUMNS: tuple[str, ...] = tuple(
    c
    for c in COLUMNS
    if c not in IDENTITY_COLUMNS + TIMING_COLUMNS + ("error",) and not any(c in g for g in VERIFICATION_GROUPS.values())
)


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return bool(a == b) and isinstance(a, bool) == isinstance(b, bool)


def first_metric_difference(a: Row, b: Row, columns: Sequence[str] = METRIC_COLUMNS) -> tuple[str, Any, Any] | None:
    """``(column, a's value, b's value)`` for the first of ``columns`` on which two rows differ
    (NaN equals NaN; missing is ``None``), ``None`` when they agree on all of them."""
    for c in columns:
        if not _same(a.get(c), b.get(c)):
            return c, a.get(c), b.get(c)
    return None


def cell_label(r: Row) -> str:
    """``ref / Snake / seed 0 (joint fit, 600 epochs)``."""
    return f"{r['energy']} / {r['shape']} / seed {r['seed']} ({r.get('fit')} fit, {r.get('epochs')} epochs)"


def check_counted_once(rows: Iterable[Row]) -> None:
    """Refuse rows that hold one experiment twice: two rows with the same
    :data:`IDENTITY_COLUMNS` and the same :data:`METRIC_COLUMNS` (e.g. two sweep directories
    concatenated, each with the cell), which every mean, count and spread would count twice.
    :func:`lyapcert.bench.store.load_result_dirs` pools directories counting each cell once.

    Raises:
        InvalidInputError: naming the first cell found twice.
    """
    seen: set[tuple[Any, ...]] = set()
    for r in rows:
        key = tuple(r.get(c) for c in IDENTITY_COLUMNS) + tuple(
            "nan" if isinstance(v := r.get(c), float) and math.isnan(v) else v for c in METRIC_COLUMNS
        )
        if key in seen:
            raise InvalidInputError(
                f"the rows hold the cell {cell_label(r)} twice with identical results (expected each experiment once): "
                "every mean, count and spread would count it twice; pool sweep directories with "
                "lyapcert.bench.store.load_result_dirs (or lyapcert tables DIR ...), which merges such duplicates"
            )
        seen.add(key)


def _ok_by_cell(rows: Iterable[Row]) -> dict[tuple[str, str], list[Row]]:
    """The rows with ``status == "ok"`` grouped by (energy, shape), in the order of ``rows``:
    the seeds of one training, whose mean and spread Tables II and III show.

    Raises:
        InvalidInputError: one experiment is among the rows twice (:func:`check_counted_once`),
            or the rows of one (energy, shape) are not seeds of one training: several fit
            methods or epochs, or one seed twice (other training settings).
    """
    rows = list(rows)
    check_counted_once(rows)
    by: dict[tuple[str, str], list[Row]] = {}
    for r in rows:
        if r.get("status") == "ok":
            by.setdefault((r["energy"], r["shape"]), []).append(r)
    for (energy, shape), rs in by.items():
        trainings = list(dict.fromkeys(f"{r.get('fit')} fit, {r.get('epochs')} epochs" for r in rs))
        seeds = [r["seed"] for r in rs]
        if len(trainings) > 1 or len(set(seeds)) < len(seeds):
            what = (
                ", ".join(trainings)
                if len(trainings) > 1
                else f"seed {next(s for s in seeds if seeds.count(s) > 1)} twice"
            )
            raise InvalidInputError(
                f"the cells of {energy} / {shape} are not the seeds of one training ({what}), so a mean over seeds of "
                "them would mix experiments; make these tables from the directories of one training (one fit method, "
                "epochs and settings), e.g. not an energy-first sweep with a joint one"
            )
    return by


# ----------------------------------------------------------------------------- summary.md


def _fmt(v: float) -> str:
    if v is None or not math.isfinite(v):
        return "–"
    a = abs(v)
    if a != 0 and (a >= 1e4 or a < 1e-2):
        return f"{v:.2e}"
    return f"{v:.3g}" if a >= 100 else f"{v:.2f}" if a >= 1 else f"{v:.3f}"


def _mean_std(vals: Iterable[Any]) -> str:
    a = finite_values(vals)
    if not a.size:
        return "–"
    if a.size == 1:
        return _fmt(float(a[0]))
    return f"{_fmt(float(a.mean()))} ({_fmt(float(a.std(ddof=1)))})"


def summary_markdown(rows: list[Row], command: str | None = None) -> str:
    """Table II (rows shapes; SEA and V_rmse per energy, mean (std) over seeds) and Table III
    (per energy: mean [min-max] over shapes of the per-shape means), as Markdown; then the
    cells that did not run."""
    energies = list(dict.fromkeys(r["energy"] for r in rows))
    shapes = list(dict.fromkeys(r["shape"] for r in rows))
    ok = [r for r in rows if r["status"] == "ok"]
    by = _ok_by_cell(ok)

    lines = ["# lyapcert bench summary", ""]
    if command:
        lines += ["Generated by:", "", "```", command, "```", ""]
    n_err = sum(r["status"] == "error" for r in rows)
    n_skip = sum(r["status"] == "skipped" for r in rows)
    fits = sorted({str(r["fit"]) for r in rows})
    epochs = sorted({int(r["epochs"]) for r in rows if r["epochs"] is not None})
    lines += [
        f"{len(rows)} cells: {len(ok)} ok, {n_err} error, {n_skip} skipped; fit {', '.join(fits)}; "
        f"epochs {', '.join(map(str, epochs))}. SEA in data units² (2-D shapes only), V_rmse in data units/s.",
        "",
    ]

    lines += ["## Table II: SEA and V_rmse per shape, mean (std) over seeds", ""]
    head = ["Shape"] + [f"{e} {m}" for e in energies for m in ("SEA", "V_rmse")]
    lines += ["| " + " | ".join(head) + " |", "|" + "|".join(["---"] + ["---:"] * (len(head) - 1)) + "|"]
    for sh in shapes:
        cells = [sh]
        for e in energies:
            rs = by.get((e, sh), [])
            cells += [_mean_std(r["sea_mean"] for r in rs), _mean_std(r["v_rmse"] for r in rs)]
        lines.append("| " + " | ".join(cells) + " |")
    lines.append("")

    lines += ["## Table III: per energy, mean [min-max] over shapes", ""]
    lines += _summary_table_three(ok, by, energies, shapes)
    lines += _cells_not_run(rows)
    return "\n".join(lines)


def _summary_table_three(
    ok: list[Row], by: dict[tuple[str, str], list[Row]], energies: list[str], shapes: list[str]
) -> list[str]:
    certified = any(r.get("cert_verdict") for r in ok)
    globally = any(r.get("global_verdict") for r in ok)
    lines = [
        "| Energy | SEA | V_rmse | shapes | all converged |"
        + (" certified / refuted / undecided |" if certified else "")
        + (" global: proved / refuted / open | box s, median | global s, median (max) |" if globally else ""),
        "|---|---:|---:|---:|---:|" + ("---:|" if certified else "") + ("---:|---:|---:|" if globally else ""),
    ]
    for e in energies:
        stats = []
        for key in ("sea_mean", "v_rmse"):
            per_shape = finite_values(finite_mean(r[key] for r in by[(e, sh)]) for sh in shapes if (e, sh) in by)
            stats.append(
                f"{_fmt(float(per_shape.mean()))} [{_fmt(float(per_shape.min()))}-{_fmt(float(per_shape.max()))}]"
                if per_shape.size
                else "–"
            )
        er = [r for r in ok if r["energy"] == e]
        conv = sum(bool(r["all_converged"]) for r in er)
        cert = ""
        if certified:
            cert = " " + " / ".join(str(sum(r.get("cert_verdict") == v for r in er)) for v in CERT_VERDICTS) + " |"
        if globally:
            cert += (
                " "
                + " / ".join(str(sum(r.get("global_verdict") == v for r in er)) for v in ("proved", "refuted", "open"))
                + " |"
            )
            box_s, glob_s = finite_values(r.get("cert_s") for r in er), finite_values(r.get("global_s") for r in er)
            cert += f" {_fmt(float(np.median(box_s))) if box_s.size else '–'} |"
            cert += f" {_fmt(float(np.median(glob_s)))} ({_fmt(float(glob_s.max()))}) |" if glob_s.size else " – |"
        lines.append(f"| {e} | {stats[0]} | {stats[1]} | {len({r['shape'] for r in er})} | {conv}/{len(er)} |" + cert)
    lines.append("")
    return lines


def _cells_not_run(rows: list[Row]) -> list[str]:
    bad = [r for r in rows if r["status"] != "ok"]
    if not bad:
        return []
    lines = ["## Cells not run", "", "| Energy | Shape | Seed | Status | Reason |", "|---|---|---:|---|---|"]
    for r in bad:
        msg = str(r["error"] or "").replace("|", "\\|").replace("\n", " ")
        lines.append(f"| {r['energy']} | {r['shape']} | {r['seed']} | {r['status']} | {msg[:200]} |")
    lines.append("")
    return lines


# ----------------------------------------------------------------------------- Table I

#: The columns of the paper's Table I.
TABLE_ONE_COLUMNS = (
    "Unique minimum",
    "Multiple motions",
    "Single-step learning",
    "Non-radially-increasing trajectories",
)

#: Mean resolved share of witness pairs at or above which the last column is ticked.
RESOLVED_TICK = 0.9

TICK, CROSS, NO_DATA = "✓", "—", "n/a"


def _count(r: Row, key: str) -> int:
    v = r.get(key)
    return int(v) if v is not None and not (isinstance(v, float) and math.isnan(v)) else 0


def measure_table_one(rows: Sequence[Row]) -> dict[str, dict[str, Any]]:
    """Per energy family, the four columns of Table I measured from the rows, each
    ``{"tick": str, "evidence": str, ...}``; a column without cells for a family is
    ``"n/a"`` (not a cross).

    * **Unique minimum** -- no audited cell of the family whose audit found a spurious
      critical point (``audit_critical_point``: ``gradV = 0`` away from the target) or a point
      with ``V <= 0`` (``audit_positivity``). Falsification, not proof: a tick means "none
      found in N audited models".
    * **Multiple motions** -- every ``Multi_Models_1..4`` cell ran and every rollout converged
      to the target; the mean SEA is given beside it.
    * **Single-step learning** -- every cell trained with ``fit = "joint"`` (V and o together
      through Eq. 2) finished with status ``ok``. In lyapcert this is a property of the
      training pipeline, not of the energy: the projection of Eq. 5 trains any differentiable
      energy jointly.
    * **Non-radially-increasing trajectories** -- on the curated sets that contain radial
      contradictions by construction (:func:`lyapcert.analysis.curated.label`) and do not
      cross themselves (``loop_out`` does: no energy of any family decreases along it, see
      :mod:`lyapcert.analysis.crossings`), the mean share of radial-contradiction witness
      pairs the learned energy resolves (``V`` lower at the later point) and the mean E1
      (Eq. 25; 0 is perfect alignment), per fit method. Where a set has several seeds, the
      seeds are restarts, chosen as the training would choose: the lowest training loss for a
      joint fit, the lowest E2 (the alignment objective) for an energy-first fit. The tick
      follows the fit method with the highest share: a tick at share >= :data:`RESOLVED_TICK`,
      "partly" above 0. A radially increasing energy resolves none by construction.
    """
    check_counted_once(rows)
    contradictory = {name for name in SETS if label(name) and name not in SELF_CROSSING}
    table: dict[str, dict[str, Any]] = {}
    for fam in dict.fromkeys(r["energy"] for r in rows):
        fam_rows = [r for r in rows if r["energy"] == fam]
        ok = [r for r in fam_rows if r.get("status") == "ok"]
        table[fam] = {
            "Unique minimum": _unique_minimum(ok),
            "Multiple motions": _multiple_motions(fam_rows),
            "Single-step learning": _single_step_learning(fam_rows),
            "Non-radially-increasing trajectories": _non_radial(
                [r for r in ok if r["shape"] in contradictory and (r.get("radial_witnesses") or 0) > 0]
            ),
        }
    return table


def _unique_minimum(ok: list[Row]) -> dict[str, Any]:
    audited = [r for r in ok if r.get("audit_verdict")]
    if not audited:
        return {"tick": NO_DATA, "evidence": "no audited cell"}
    bad = [r for r in audited if _count(r, "audit_critical_point") + _count(r, "audit_positivity") > 0]
    named = (
        ": " + ", ".join(f"{r['shape']} s{r['seed']}" for r in bad[:4]) + (" ..." if len(bad) > 4 else "")
        if bad
        else ""
    )
    return {
        "tick": TICK if not bad else CROSS,
        "bad": len(bad),
        "n": len(audited),
        "evidence": f"{len(bad)}/{len(audited)} audited models with a critical point or V <= 0" + named,
    }


def _multiple_motions(fam_rows: list[Row]) -> dict[str, Any]:
    multi_all = [r for r in fam_rows if str(r["shape"]).startswith("Multi_Models")]
    if not multi_all:
        return {"tick": NO_DATA, "evidence": "no Multi_Models cell"}
    multi = [r for r in multi_all if r.get("status") == "ok"]
    conv = sum(bool(r["all_converged"]) for r in multi)
    failed = [r for r in multi_all if not (r.get("status") == "ok" and r["all_converged"])]
    named = (
        "; not converged: " + ", ".join(f"{r['shape']} s{r['seed']} ({r.get('fit')} fit)" for r in failed)
        if failed
        else ""
    )
    return {
        "tick": TICK if conv == len(multi_all) else CROSS,
        "n": len(multi_all),
        "converged": conv,
        "evidence": f"{conv}/{len(multi_all)} Multi_Models cells with every rollout converged, "
        + (f"mean SEA {sea:.3g}" if math.isfinite(sea := finite_mean(r["sea_mean"] for r in multi)) else "no SEA")
        + named,
    }


def _single_step_learning(fam_rows: list[Row]) -> dict[str, Any]:
    joint = [r for r in fam_rows if r.get("fit") == "joint"]
    if not joint:
        return {"tick": NO_DATA, "evidence": "no joint-fit cell"}
    n_ok = sum(r["status"] == "ok" for r in joint)
    return {
        "tick": TICK if n_ok == len(joint) else CROSS,
        "n": len(joint),
        "ok": n_ok,
        "evidence": f"{n_ok}/{len(joint)} cells trained jointly (Eq. 2) without error",
    }


def _non_radial(cur: list[Row]) -> dict[str, Any]:
    if not cur:
        return {"tick": NO_DATA, "evidence": "no curated contradictory cell"}
    per_fit = {}
    for fit in dict.fromkeys(str(r.get("fit")) for r in cur):
        rs = chosen_restarts([r for r in cur if str(r.get("fit")) == fit])
        per_fit[fit] = (finite_mean(r["radial_resolved_share"] for r in rs), finite_mean(r["e1"] for r in rs), rs)
    best = max(per_fit, key=lambda k: per_fit[k][0])
    share, e1, _ = per_fit[best]
    tick = TICK if share >= RESOLVED_TICK else ("partly" if share > 0 else CROSS)
    return {
        "tick": tick,
        "share": share,
        "e1": e1,
        "n": len(cur),
        "fit": best,
        "evidence": "; ".join(
            f"{fit}: resolved share {sh:.2f}, E1 {e:.3f} over {len(rs)} cells "
            f"({', '.join(sorted({r['shape'] for r in rs}))})"
            for fit, (sh, e, rs) in per_fit.items()
        ),
    }


def chosen_restarts(rows: Sequence[Row]) -> list[Row]:
    """One row per shape and fit method: the seed the training would keep (lowest
    ``train_loss`` for a joint fit, lowest ``e2`` for an energy-first fit; NaN last)."""

    def objective(r: Row) -> float:
        v = r.get("e2") if r.get("fit") == "energy-first" else r.get("train_loss")
        v = float(v) if v is not None else math.nan
        return v if math.isfinite(v) else math.inf

    check_counted_once(rows)
    groups: dict[tuple[str, str], list[Row]] = {}
    for r in rows:
        groups.setdefault((str(r["shape"]), str(r.get("fit"))), []).append(r)
    return [min(g, key=objective) for g in groups.values()]


def table_one_markdown(rows: Sequence[Row], sources: Sequence[str] = ()) -> str:
    """The measured Table I beside the paper's, the evidence for each entry and where they differ."""
    table = measure_table_one(rows)
    lines = ["# Table I, measured", ""]
    if sources:
        lines += ["From the cells in " + ", ".join(f"`{s}`" for s in sources) + ".", ""]
    head = "| Family | " + " | ".join(f"{c} (measured / paper)" for c in TABLE_ONE_COLUMNS) + " |"
    lines += [head, "|---|" + "---|" * len(TABLE_ONE_COLUMNS)]
    diffs = []
    for fam, cols in table.items():
        paper = PAPER_TABLE_ONE.get(fam)
        cells = []
        for k, c in enumerate(TABLE_ONE_COLUMNS):
            got = cols[c]["tick"]
            claimed = (TICK if paper[k] else CROSS) if paper else NO_DATA
            cells.append(f"{got} / {claimed}")
            if paper and got != NO_DATA and (got == TICK) != paper[k]:
                diffs.append(f"- {NAMES.get(fam, fam)}, {c}: measured {got}, paper {claimed}: {cols[c]['evidence']}.")
        lines.append(f"| {NAMES.get(fam, fam)} | " + " | ".join(cells) + " |")
    lines += ["", "## Evidence", ""]
    for fam, cols in table.items():
        lines.append(
            f"- **{NAMES.get(fam, fam)}**: "
            + "; ".join(f"{c.lower()}: {cols[c]['evidence']}" for c in TABLE_ONE_COLUMNS)
            + "."
        )
    lines += ["", "## Where measured and claimed differ", ""]
    lines += diffs or ["- nowhere."]
    lines.append("")
    return "\n".join(lines)


# ----------------------------------------------------------------------------- Tables II and III beside the paper


def _vals(rows: Iterable[Row], key: str) -> np.ndarray:
    return finite_values(r.get(key) for r in rows)


def _ms(a: np.ndarray) -> str:
    if not a.size:
        return "–"
    return f"{a.mean():.2f}" if a.size == 1 else f"{a.mean():.2f} ({a.std(ddof=1):.2f})"


def table_two_comparison(rows: Sequence[Row], energies: Sequence[str] = PAPER_ENERGIES) -> str:
    """Markdown: per shape of the paper's Table II, SEA and V_rmse of each energy, lyapcert
    (mean (std) over seeds) beside the paper, and the energy with the lowest mean SEA in each
    (lyapcert's among ``energies``, the paper's among all the families it reports).

    lyapcert's V_rmse here is the *per-coordinate* one, ``sqrt(mean_i,k (xi_dot_ik -
    f_k(xi_i))^2)``, the root of the MSE the paper trains on (lyapcert's vector V_rmse over
    ``sqrt(n)``); the paper never defines its own, so which it printed is not known."""
    by = _ok_by_cell(rows)
    head = (
        ["Shape"]
        + [f"{NAMES[e]} SEA lyapcert / paper" for e in energies]
        + [f"{NAMES[e]} V_rmse per coordinate, lyapcert / paper" for e in energies]
        + ["best SEA lyapcert / paper"]
    )
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(["---"] + ["---:"] * (len(head) - 2) + ["---"]) + "|"]
    for shape, paper in PAPER_TABLE_TWO.items():
        sea = {e: _vals(by.get((e, shape), []), "sea_mean") for e in energies}
        vr = {e: _vals(by.get((e, shape), []), "v_rmse_coord") for e in energies}
        if not any(v.size for v in vr.values()):  # cells written before the per-coordinate column
            vr = {e: _vals(by.get((e, shape), []), "v_rmse") / math.sqrt(2) for e in energies}
        cells = [shape]
        cells += [f"{_ms(sea[e])} / {paper[e][0][0]:.2f} ({paper[e][0][1]:.2f})" for e in energies]
        cells += [f"{_ms(vr[e])} / {paper[e][1][0]:.2f} ({paper[e][1][1]:.2f})" for e in energies]
        ours = [e for e in energies if sea[e].size]
        best = NAMES[min(ours, key=lambda e: sea[e].mean())] if ours else "–"
        cells.append(f"{best} / {NAMES[min(paper, key=lambda e: paper[e][0][0])]}")  # the paper's best of its families
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def table_three_comparison(rows: Sequence[Row], energies: Sequence[str] = PAPER_ENERGIES) -> str:
    """Markdown: per energy, mean [min-max] over shapes of the per-shape seed means of SEA and
    V_rmse, lyapcert beside the paper's Table III, the median SEA over shapes, and the number
    of shapes."""
    by = _ok_by_cell(rows)
    lines = [
        "| Energy | SEA lyapcert | SEA paper | SEA median lyapcert | V_rmse lyapcert | V_rmse paper | shapes |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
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


def sea_ordering(rows: Sequence[Row], energies: Sequence[str]) -> list[tuple[str, float, int]]:
    """``[(energy, mean over shapes of the per-shape mean SEA, shapes won)]``, best first, over
    the shapes on which every energy in ``energies`` has an ok cell."""
    by = _ok_by_cell(rows)
    shapes = sorted({sh for (_, sh) in by})
    common = [sh for sh in shapes if all(_vals(by.get((e, sh), []), "sea_mean").size for e in energies)]
    means = {e: np.array([_vals(by[(e, sh)], "sea_mean").mean() for sh in common]) for e in energies}
    wins = {e: 0 for e in energies}
    for i in range(len(common)):
        wins[min(energies, key=lambda e: means[e][i])] += 1
    out = [(e, float(means[e].mean()) if len(common) else math.nan, wins[e]) for e in energies]
    return sorted(out, key=lambda t: t[1])


def _ordering_lines(order: list[tuple[str, float, int]]) -> list[str]:
    """The lines of :func:`sea_ordering`; one line saying so when no shape has an SEA of every
    family (SEA is 2-D only), rather than a ranking of NaNs."""
    if not any(math.isfinite(m) for _, m, _ in order):
        return ["- no shape on which every family has an SEA (SEA is defined for 2-D shapes only), so no ordering."]
    return [f"- {NAMES.get(e, e)}: {m:.2f} ({w})" for e, m, w in order]


def paper_tables_markdown(rows: Sequence[Row]) -> str:
    """Tables II and III of the rows beside the paper's (for the paper's families present),
    and the mean SEA of every family over the shapes they all have, best first.

    Raises:
        InvalidInputError: no row is of one of the paper's families.
    """
    energies = [e for e in PAPER_ENERGIES if any(r["energy"] == e for r in rows)]
    families = list(dict.fromkeys(r["energy"] for r in rows))
    if not energies:
        raise InvalidInputError(
            f"no cell of the paper's families ({', '.join(PAPER_ENERGIES)}) among the rows (found "
            f"{', '.join(families) or 'no cell'}): Tables II and III compare those; sweep at least one of them"
        )
    return "\n".join(
        [
            "## Table II (the paper's six shapes), lyapcert / paper\n",
            table_two_comparison(rows, energies) + "\n",
            "## Table III (every shape in the cells), lyapcert / paper\n",
            table_three_comparison(rows, energies) + "\n",
            "## Mean SEA over the shapes every family has, best first (shapes won)\n",
            *_ordering_lines(sea_ordering(rows, families)),
            "\n## About the paper's numbers\n",
            "- The paper never defines V_rmse; lyapcert's Table II column is the per-coordinate root of the trained "
            "MSE (its vector V_rmse is sqrt(n) times larger).",
            *(f"- Table III is inconsistent: {line}." for line in table_three_inconsistencies()),
        ]
    )
