"""What the sublevel-set certificates return (:mod:`lyapcert.verify.sublevel.proof`).

The verdict is exactly one of

* :data:`VERDICT_SUBLEVEL` -- for the level ``c`` of the report, with ``S = {x in X : V(x) <= c}``:
  ``V > 0`` and ``Vdot < 0`` on ``S`` minus the open ball ``B(r_min)``, ``V > c`` on the
  boundary of the box ``X`` and ``V < c`` on ``B(r_min)``, all proved. Then ``S`` is compact and
  forward invariant, and every trajectory starting in ``S`` enters ``B(r_min)`` in finite time
  and stays in ``{x in S : V(x) <= max_B V}`` from then on: ``S`` is a region of attraction of
  that small set (of the target, if the target attracts it);
* ``"not certified: ..."`` -- a sampled point, re-checked in float64 with the original model,
  refutes the level: a point of ``S`` (outside the ball) where ``V <= 0`` or ``Vdot >= 0``, a
  point of the box's boundary with ``V <= c``, or ``V`` on the ball not below ``c``; or, for
  :func:`~lyapcert.verify.largest_sublevel`, no level above ``max_B V`` was proved;
* ``"undecided: ..."`` -- the budget ran out first; nothing open is counted as proved.
"""

from __future__ import annotations

import types
from typing import Any

import numpy as np

from ..core.plot import plot_certificate
from ..core.report_base import Report, box_text, not_stored, numbers, record, records
from .search import LEVEL_STATUS, LevelCounterexample

VERDICT_SUBLEVEL = "certified: {V <= c} in X is invariant, with V > 0 and Vdot < 0 on it minus B(r_min)"


@record
class SublevelReport(Report):
    """The result of :func:`~lyapcert.verify.certify` with a
    :class:`~lyapcert.verify.SublevelSet` domain, or of :func:`~lyapcert.verify.largest_sublevel`.

    Attributes:
        verdict, certified: see the module docstring.
        mode: ``"level"`` (one level decided) or ``"largest"``.
        c: the level certified (``"largest"``: the largest found; ``nan`` if none) or asked.
        dim, lo, hi: the box ``X``; ``r_min``, ``r_min_rule``: the open ball left out.
        statement: what the verdict proves, in words, with the numbers.
        routes: how each condition is proved.
        c_proved: every level below it is proved (as far as the search went; ``-inf``: none).
        c_refuted: the smallest level refuted by a sampled point (``inf``: none found).
        boundary_min: ``{"lower": proved lower bound of min V on dX, "sampled": the smallest V
            sampled there}`` (the lower bound is as far as the search refined ``dX``).
        ball_max: a proved upper bound of ``V`` on the closed ball ``|x| <= r_min``.
        volume: of ``S`` (area in 2-D): ``lower`` and ``upper`` (proved from the leaves),
            ``estimate`` (Monte Carlo in the leaves straddling the level), ``refined`` (boxes of
            the volume refinement), ``straddling``; ``box``: the volume of ``X``; ``None``
            unless certified.
        boxes: counts (``evaluated``, ``leaves``, one per leaf status, ``max_depth``, ``samples``).
        route_counts: how many proved leaves each bound proved ``Vdot < 0`` on.
        counterexamples: the lowest-level failing points (at most ``max_report``),
            ``n_counterexamples`` boxes held one.
        proof_route: ``"engine"`` (every condition by the interval search) or ``"global"``
            (condition 1, ``V > 0`` and ``Vdot < 0``, from a proved global certificate of the same
            weights; ``V > c`` on ``dX`` and ``V < c`` on the ball by the search, as always);
            reports written before the route read ``"engine"``.
        global_route: what the global route found (``taken``, ``reason``, the certificate's
            ``verdict``, ``obligations``, ``obligations_sha256``, ...; see
            :mod:`lyapcert.verify.globally.implies`); empty in reports written before it.
        leaves: the leaf boxes (``lo``, ``hi``, ``status`` codes into :data:`LEVEL_STATUS`,
            ``face``, ``v_lo``, ``v_hi``), not stored in JSON; ``None`` when not kept.
    """

    FORMAT = "lyapcert-sublevel/1"
    FILE_STEM = "sublevel"
    TITLE = "lyapcert sublevel certificate: {V <= c} in a box, interval branch-and-bound (a proof where it succeeds)"

    verdict: str
    certified: bool
    mode: str
    c: float = numbers()
    dim: int
    lo: list[float] = numbers()
    hi: list[float] = numbers()
    r_min: float = numbers()
    r_min_rule: str
    statement: str
    routes: dict[str, str]
    c_proved: float = numbers()
    c_refuted: float = numbers()
    boundary_min: dict[str, float] = numbers()
    ball_max: float = numbers()
    volume: dict[str, float] | None = numbers()
    boxes: dict[str, int] = numbers()
    route_counts: dict[str, int] = numbers()
    counterexamples: list[LevelCounterexample] = records(LevelCounterexample)
    n_counterexamples: int
    proof_route: str = "engine"
    global_route: dict[str, Any] = numbers(default_factory=dict)
    leaves: dict[str, np.ndarray] | None = not_stored(default=None, repr=False)

    def route_line(self) -> str:
        """One line: which route proved what (``proof_route``, ``global_route``)."""
        if self.proof_route == "global":
            return (
                "route: global -- V > 0 and Vdot < 0 on S minus B(r_min) from the global certificate "
                f"({self.global_route.get('verdict', '')}); V > c on dX and V < c on B(r_min) by the engine"
            )
        why = self.global_route.get("reason")
        return "route: engine -- every condition by the interval search" + (
            f" (global route not taken: {why})" if why else ""
        )

    def text_body(self) -> list[str]:
        lines = [
            f"domain: {{V <= c}} in X = box {box_text(self.lo, self.hi)} (dim {self.dim}), c = {self.c:.6g} "
            f"({self.mode}), minus the open ball |x| < r_min = {self.r_min:.4g} ({self.r_min_rule})"
        ]
        lines += [f"  {k}: {v}" for k, v in self.routes.items()]
        lines.append(self.route_line())
        refuted = (
            f"refuted from {self.c_refuted:.6g} (sampled)"
            if np.isfinite(self.c_refuted) or self.c_refuted < 0
            else "none refuted"
        )
        lines.append(f"levels: proved below {self.c_proved:.6g}; {refuted}")
        bm = self.boundary_min
        sampled = f"<= {bm['sampled']:.6g} (sampled)" if np.isfinite(bm["sampled"]) else "no point sampled there"
        lines.append(
            f"boundary of X: min V >= {bm['lower']:.6g} (proved), {sampled}; "
            f"ball: max V <= {self.ball_max:.4g} (proved)"
        )
        if self.volume is not None:
            v = self.volume
            lines.append(
                f"volume of {{V <= c}} in X: {v['estimate']:.6g} (estimate), proved within [{v['lower']:.6g}, "
                f"{v['upper']:.6g}]; the box X has {v['box']:.6g}"
            )
        b = self.boxes
        lines.append(
            f"boxes: {b.get('evaluated', 0)} evaluated, {b.get('leaves', 0)} leaves ("
            + ", ".join(f"{s} {b.get(s, 0)}" for s in LEVEL_STATUS)
            + f"); depth up to {b.get('max_depth', 0)}; {b.get('samples', 0)} points re-checked"
        )
        if self.route_counts:
            lines.append("Vdot < 0 proved by: " + ", ".join(f"{k} {n}" for k, n in self.route_counts.items()))
        if self.counterexamples:
            lines += ["", f"failing points ({self.n_counterexamples} boxes; each refutes the levels c >= its V):"]
            for cx in self.counterexamples:
                vd = "" if cx.Vdot is None else f"  Vdot = {cx.Vdot:.6g}"
                lines.append(
                    f"  {cx.condition:<10}  x = ({', '.join(f'{p:.6g}' for p in cx.point)})  V = {cx.V:.6g}{vd}"
                )
        return lines + ["", f"statement: {self.statement}"]

    def plot(self, ax: Any = None, demos: Any = None) -> Any:
        """2-D figure of the interior leaves: proved (green), above the level or inside the ball
        (grey), left open (orange); failing points as crosses. With ``demos``, in the data's
        units with the demonstrations (see :meth:`CertificateReport.plot`)."""
        leaves = None
        if self.leaves is not None:
            inner = ~np.asarray(self.leaves["face"], dtype=bool)
            codes = np.array([0, 1, 1, 2], dtype=np.int8)[np.asarray(self.leaves["status"])[inner]]
            leaves = {
                "lo": np.asarray(self.leaves["lo"])[inner],
                "hi": np.asarray(self.leaves["hi"])[inner],
                "status": codes,
            }
        view = types.SimpleNamespace(
            dim=self.dim,
            lo=self.lo,
            hi=self.hi,
            r_min=self.r_min,
            leaves=leaves,
            open_boxes=[],
            counterexamples=self.counterexamples,
            n_counterexamples=self.n_counterexamples,
            verdict=f"c = {self.c:.4g}, {self.verdict.split(':')[0]}",
        )
        return plot_certificate(view, ("proved", "excluded", "undecided"), ax=ax, demos=demos)
