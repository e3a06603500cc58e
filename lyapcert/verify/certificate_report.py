"""What :func:`lyapcert.verify.certify` returns: which boxes were proved, which stay open.

The verdict is exactly one of

* ``"certified on D minus B(r_min)"`` -- every box of the domain ``D`` that is not entirely
  inside the open ball ``B(r_min)`` around the target was proved for every condition;
* ``"not certified: N counterexamples"`` -- sampled points (outside the ball) where a condition
  fails, re-checked in float64 with the original model;
* ``"undecided: K boxes open (volume fraction f)"`` -- the budget (boxes, depth or time) ran
  out before every box was decided; open boxes are listed, never counted as proved.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InvalidInputError, UnknownNameError
from .plot import plot_certificate
from .report_base import Record, Report, box_text, not_stored, numbers, records

VERDICT_CERTIFIED = "certified on D minus B(r_min)"
#: Leaf status codes of :attr:`CertificateReport.leaves` ``["status"]``.
STATUS = ("proved", "excluded", "undecided", "refuted")
#: Leaf boxes written to JSON by default at most (see :meth:`CertificateReport.save_json`).
MAX_JSON_LEAVES = 200_000


@dataclasses.dataclass
class OpenBox(Record):
    """A box left undecided.

    Attributes:
        lo, hi: its corners.
        depth: bisections from the domain.
        failed: the conditions not proved on it.
        bounds: the last interval bounds of those conditions (``"V >="``: a lower bound of
            ``V``; ``"|gradV|^2 >="``; ``"Vdot <="``), from the box itself or, for a box the
            budget left unevaluated, from its parent.
        reason: ``"depth"`` (``max_depth`` reached), ``"boxes"`` or ``"time"`` (the budget ran
            out while it waited).
    """

    lo: list[float] = numbers()
    hi: list[float] = numbers()
    depth: int
    failed: list[str]
    bounds: dict[str, float] = numbers()
    reason: str


@dataclasses.dataclass
class BoxCounterexample(Record):
    """A sampled point outside the ball where a condition fails (float64, original model).

    Attributes:
        condition: ``"positivity"`` (``V <= 0`` or not finite) or ``"decrease"`` (``Vdot >= 0``
            or not finite).
        point: the state; ``V``, ``Vdot``: the re-checked values there (``Vdot`` is ``None``
            without a field).
        box_lo, box_hi, depth: the box it was sampled in (never proved).
    """

    condition: str
    point: list[float] = numbers()
    V: float = numbers()
    Vdot: float | None = numbers()
    box_lo: list[float] = numbers()
    box_hi: list[float] = numbers()
    depth: int


@dataclasses.dataclass
class CertificateReport(Report):
    """The result of :func:`lyapcert.verify.certify`.

    Attributes:
        verdict: see the module docstring; ``certified``: whether it is the first one.
        conditions: the conditions proved box by box (``"positivity"``: ``V > 0``;
            ``"decrease"``: ``Vdot < 0``).
        routes: how each condition is proved (text).
        dim, lo, hi: the domain box ``D``; ``r_min``, ``r_min_rule``: the excluded open ball.
        fractions: volume fractions of ``D`` in ``proved`` / ``excluded`` (boxes inside the
            ball) / ``undecided`` / ``refuted`` (boxes holding a counterexample) leaves; they sum
            to 1. A leaf partly inside the ball counts with its whole volume.
        proved_fraction: per condition, the volume fraction of ``D`` where it was proved
            (including leaves where another condition stayed open).
        boxes: counts: ``evaluated`` (interval evaluations of a box), ``leaves``, one count per
            status, ``max_depth`` reached, ``samples`` re-checked.
        route_counts: per condition, how many leaves each route proved (``"naive"``: plain
            interval bound, ``"mean_value"``: the centred form was the tighter,
            ``"eq9"``: Eq. 9 via ``V > 0`` and ``|gradV|^2 > guard``, ``"direct"``: a bound of
            ``Vdot``).
        open_boxes: the undecided boxes (at most ``max_report``; ``n_open`` counts all).
        counterexamples: at most ``max_report``; ``n_counterexamples`` counts all (one per box).
        energy, field: what was certified; ``seconds``, ``timings``; ``settings``; ``notes``.
        leaves: every leaf box (``lo``, ``hi`` arrays ``(L, n)``, ``status`` codes into
            :data:`STATUS`, ``depth``, ``proved`` ``(L, len(conditions))``: which conditions
            were proved on it), for plots; ``None`` when not kept.
    """

    FORMAT = "lyapcert-certificate/1"
    FILE_STEM = "certificate"
    TITLE = "lyapcert certify: interval branch-and-bound over the CasADi graph (a proof where it succeeds)"

    verdict: str
    certified: bool
    conditions: list[str]
    routes: dict[str, str]
    dim: int
    lo: list[float]
    hi: list[float]
    r_min: float
    r_min_rule: str
    fractions: dict[str, float] = numbers()
    proved_fraction: dict[str, float] = numbers()
    boxes: dict[str, int] = numbers()
    route_counts: dict[str, dict[str, int]] = numbers()
    open_boxes: list[OpenBox] = records(OpenBox)
    n_open: int
    counterexamples: list[BoxCounterexample] = records(BoxCounterexample)
    n_counterexamples: int
    leaves: dict[str, np.ndarray] | None = not_stored(default=None, repr=False)

    # ------------------------------------------------------------------ text
    def text_body(self) -> list[str]:
        lines = [f"domain: D = box {box_text(self.lo, self.hi)} (dim {self.dim}) minus the open ball |x| < r_min = {self.r_min:.4g} ({self.r_min_rule})"]
        lines += [f"  {c}: {self.routes.get(c, '')}" for c in self.conditions]
        b = self.boxes
        lines.append(
            f"boxes:  {b.get('evaluated', 0)} evaluated, {b.get('leaves', 0)} leaves: {b.get('proved', 0)} proved, "
            f"{b.get('excluded', 0)} inside the ball, {b.get('undecided', 0)} undecided, {b.get('refuted', 0)} with a "
            f"counterexample; depth up to {b.get('max_depth', 0)}; {b.get('samples', 0)} points re-checked"
        )
        lines.append("volume of D: " + ", ".join(f"{k} {self.fractions.get(k, 0.0):.6g}" for k in STATUS))
        lines.append("proved volume fraction per condition: " + ", ".join(f"{k} {v:.6g}" for k, v in self.proved_fraction.items()))
        rc = "; ".join(f"{c}: " + ", ".join(f"{r} {n}" for r, n in d.items()) for c, d in self.route_counts.items() if d)
        if rc:
            lines.append(f"leaves proved by route: {rc}")
        return lines + self._counterexample_lines() + self._open_box_lines()

    def _counterexample_lines(self) -> list[str]:
        if not self.counterexamples:
            return []
        lines = ["", f"counterexamples ({self.n_counterexamples}, one per box, re-checked in float64 with the original model):"]
        for c in self.counterexamples:
            pt = ", ".join(f"{p:.6g}" for p in c.point)
            vd = "" if c.Vdot is None else f"  Vdot = {c.Vdot:.6g}"
            lines.append(f"  {c.condition:<10}  x = ({pt})  V = {c.V:.6g}{vd}  (box depth {c.depth})")
        if self.n_counterexamples > len(self.counterexamples):
            lines.append(f"  ... {self.n_counterexamples - len(self.counterexamples)} more")
        return lines

    def _open_box_lines(self) -> list[str]:
        if not self.open_boxes:
            return []
        lines = ["", f"open boxes ({self.n_open}; not proved, not refuted):"]
        for ob in self.open_boxes:
            bd = ", ".join(f"{k} {v:.4g}" for k, v in ob.bounds.items())
            lines.append(f"  {box_text(ob.lo, ob.hi, '.5g')}  depth {ob.depth}  open: {', '.join(ob.failed)}  ({bd})  [{ob.reason}]")
        if self.n_open > len(self.open_boxes):
            lines.append(f"  ... {self.n_open - len(self.open_boxes)} more")
        return lines

    # ------------------------------------------------------------------ json
    def to_json(self, leaves: bool = True) -> dict[str, Any]:
        """A JSON-serialisable dict; ``leaves=False`` leaves out the leaf boxes (large)."""
        d = super().to_json()
        if leaves and self.leaves is not None:
            d["leaves"] = {
                "lo": np.asarray(self.leaves["lo"]).tolist(),
                "hi": np.asarray(self.leaves["hi"]).tolist(),
                **{k: np.asarray(self.leaves[k]).astype(int).tolist() for k in ("status", "depth", "proved")},
            }
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> CertificateReport:
        report = super().from_dict({k: v for k, v in d.items() if k != "leaves"})
        if "leaves" in d:
            n, L = report.dim, d["leaves"]
            report.leaves = {
                "lo": np.asarray(L["lo"], dtype=float).reshape(-1, n),
                "hi": np.asarray(L["hi"], dtype=float).reshape(-1, n),
                "status": np.asarray(L["status"], dtype=np.int8),
                "depth": np.asarray(L["depth"], dtype=np.int16),
                "proved": np.asarray(L["proved"], dtype=bool).reshape(-1, len(report.conditions)),
            }
        return report

    def save_json(self, path: str | Path, leaves: bool | None = None) -> Path:
        """Write :meth:`to_json`; ``leaves=None`` includes the leaf boxes when there are at most
        :data:`MAX_JSON_LEAVES` of them (a 3-D certificate can have millions)."""
        if leaves is None:
            leaves = self.leaves is not None and len(self.leaves["status"]) <= MAX_JSON_LEAVES
        return super().save_json(path, leaves=leaves)

    # ------------------------------------------------------------------ queries
    def proved_boxes_containing(self, points: Any, condition: str | None = None) -> np.ndarray:
        """Indices of leaves proved (for ``condition``, default: for all) that hold any of
        ``points`` (``(m, n)``; closed boxes). A sound certificate returns none for a point
        where the condition fails."""
        if self.leaves is None:
            raise InvalidInputError("this report kept no leaves (certify(..., keep_leaves=False))")
        P = np.atleast_2d(np.asarray(points, dtype=float))
        proved = np.asarray(self.leaves["proved"], dtype=bool)
        if condition is None:
            sel = np.asarray(self.leaves["status"]) == STATUS.index("proved")
        else:
            if condition not in self.conditions:
                raise UnknownNameError(f"unknown condition {condition!r}; this report has {self.conditions}")
            sel = proved[:, self.conditions.index(condition)]
        L, H = np.asarray(self.leaves["lo"])[sel], np.asarray(self.leaves["hi"])[sel]
        idx = np.flatnonzero(sel)
        inside = np.zeros(idx.size, dtype=bool)
        for p in P:
            inside |= np.all((L <= p) & (p <= H), axis=1)
        return idx[inside]

    # ------------------------------------------------------------------ figure
    def plot(self, ax: Any = None, demos: Any = None) -> Any:
        """2-D figure of the leaves: proved (green), undecided (orange), with a
        counterexample (red), inside the ball (grey); counterexamples as crosses.

        With ``demos`` (the model's :class:`~lyapcert.data.Demonstrations`) drawn in the
        data's units with the demonstrations, else in the training coordinates the proof ran
        in; returns the axes (:func:`lyapcert.plotting.certificate_figure`: the Figure)."""
        return plot_certificate(self, STATUS, ax=ax, demos=demos)
