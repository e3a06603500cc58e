"""Two sweeps of the same cells side by side: did a change move the results beyond seed noise?

For each (energy, shape) with seeds in both sweeps, :func:`compare_markdown` reports the mean
of a metric in each, their difference and Welch's statistic ``t = (mean_B - mean_A) /
sqrt(s_A^2 / n_A + s_B^2 / n_B)`` (``s``: the standard deviation over seeds). ``|t| < 2`` is a
difference within seed noise; with three seeds per side, a single ``|t| >= 2`` among many
cells is expected by chance, so the table also counts them.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from .tables import finite_values

Row = dict[str, Any]
METRICS = ("v_rmse", "sea_mean")


def welch_t(a: np.ndarray, b: np.ndarray) -> float:
    """Welch's ``t`` of ``mean(b) - mean(a)`` (NaN with fewer than two values on a side)."""
    if a.size < 2 or b.size < 2:
        return float("nan")
    se = np.sqrt(a.var(ddof=1) / a.size + b.var(ddof=1) / b.size)
    d = b.mean() - a.mean()
    return float(d / se) if se > 0 else (0.0 if d == 0 else float("inf") * np.sign(d))


def _by_cell(rows: Sequence[Row], metric: str) -> dict[tuple[str, str], np.ndarray]:
    out: dict[tuple[str, str], list[Any]] = {}
    for r in rows:
        if r.get("status") == "ok":
            out.setdefault((r["energy"], r["shape"]), []).append(r.get(metric))
    return {k: finite_values(v) for k, v in out.items()}


def compare_markdown(
    rows_a: Sequence[Row], rows_b: Sequence[Row], label_a: str, label_b: str, metrics: Sequence[str] = METRICS
) -> str:
    """The per-(energy, shape) comparison of ``metrics`` between two sweeps, as Markdown."""
    lines = [f"Comparison: A = {label_a}, B = {label_b}; mean over seeds, Welch t of B - A.", ""]
    for metric in metrics:
        a, b = _by_cell(rows_a, metric), _by_cell(rows_b, metric)
        cells = sorted(set(a) & set(b))
        lines += [f"### {metric}", "", "| energy | shape | A | B | B - A | t |", "|---|---|---:|---:|---:|---:|"]
        ts = []
        for e, sh in cells:
            xa, xb = a[(e, sh)], b[(e, sh)]
            if not (xa.size and xb.size):
                continue
            t = welch_t(xa, xb)
            ts.append(t)
            lines.append(
                f"| {e} | {sh} | {xa.mean():.4g} ± {xa.std(ddof=1) if xa.size > 1 else 0:.2g} | "
                f"{xb.mean():.4g} ± {xb.std(ddof=1) if xb.size > 1 else 0:.2g} | "
                f"{xb.mean() - xa.mean():+.3g} | {t:+.2f} |"
            )
        t_arr = np.array([t for t in ts if np.isfinite(t)])
        lines += [
            "",
            f"{metric}: {t_arr.size} cells compared; |t| >= 2 in {int((np.abs(t_arr) >= 2).sum())}, "
            f"median |t| {np.median(np.abs(t_arr)) if t_arr.size else float('nan'):.2f}.",
            "",
        ]
    return "\n".join(lines)
