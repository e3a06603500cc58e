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
import json
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import DimensionError
from .report import _jsonable, _unjson, text_footer

VERDICT_CERTIFIED = "certified on D minus B(r_min)"
#: Leaf status codes of :attr:`CertificateReport.leaves` ``["status"]``.
STATUS = ("proved", "excluded", "undecided", "refuted")
FORMAT = "lyapcert-certificate/1"
#: Leaf boxes written to JSON by default at most (see :meth:`CertificateReport.save_json`).
MAX_JSON_LEAVES = 200_000


@dataclasses.dataclass
class OpenBox:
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

    lo: list[float]
    hi: list[float]
    depth: int
    failed: list[str]
    bounds: dict[str, float]
    reason: str

    def as_dict(self) -> dict[str, Any]:
        return _jsonable(dataclasses.asdict(self))

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> OpenBox:
        return cls(**_unjson(d))


@dataclasses.dataclass
class BoxCounterexample:
    """A sampled point outside the ball where a condition fails (float64, original model).

    Attributes:
        condition: ``"positivity"`` (``V <= 0`` or not finite) or ``"decrease"`` (``Vdot >= 0``
            or not finite).
        point: the state; ``V``, ``Vdot``: the re-checked values there (``Vdot`` is ``None``
            without a field).
        box_lo, box_hi, depth: the box it was sampled in (never proved).
    """

    condition: str
    point: list[float]
    V: float
    Vdot: float | None
    box_lo: list[float]
    box_hi: list[float]
    depth: int

    def as_dict(self) -> dict[str, Any]:
        return _jsonable(dataclasses.asdict(self))

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> BoxCounterexample:
        return cls(**_unjson(d))


@dataclasses.dataclass
class CertificateReport:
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

    verdict: str
    certified: bool
    conditions: list[str]
    routes: dict[str, str]
    dim: int
    lo: list[float]
    hi: list[float]
    r_min: float
    r_min_rule: str
    fractions: dict[str, float]
    proved_fraction: dict[str, float]
    boxes: dict[str, int]
    route_counts: dict[str, dict[str, int]]
    open_boxes: list[OpenBox]
    n_open: int
    counterexamples: list[BoxCounterexample]
    n_counterexamples: int
    energy: str
    field: str
    seconds: float
    timings: dict[str, float]
    settings: dict[str, Any]
    notes: list[str] = dataclasses.field(default_factory=list)
    leaves: dict[str, np.ndarray] | None = dataclasses.field(default=None, repr=False)

    # ------------------------------------------------------------------ text
    def to_text(self) -> str:
        lines = ["lyapcert certify: interval branch-and-bound over the CasADi graph (a proof where it succeeds)"]
        lines.append(f"energy: {self.energy}")
        lines.append(f"field:  {self.field}")
        box = " x ".join(f"[{a:.4g}, {b:.4g}]" for a, b in zip(self.lo, self.hi))
        lines.append(f"domain: D = box {box} (dim {self.dim}) minus the open ball |x| < r_min = {self.r_min:.4g} ({self.r_min_rule})")
        for c in self.conditions:
            lines.append(f"  {c}: {self.routes.get(c, '')}")
        b = self.boxes
        lines.append(
            f"boxes:  {b.get('evaluated', 0)} evaluated, {b.get('leaves', 0)} leaves: {b.get('proved', 0)} proved, "
            f"{b.get('excluded', 0)} inside the ball, {b.get('undecided', 0)} undecided, {b.get('refuted', 0)} with a "
            f"counterexample; depth up to {b.get('max_depth', 0)}; {b.get('samples', 0)} points re-checked"
        )
        fr = self.fractions
        lines.append(
            "volume of D: " + ", ".join(f"{k} {fr.get(k, 0.0):.6g}" for k in STATUS)
        )
        lines.append("proved volume fraction per condition: " + ", ".join(f"{k} {v:.6g}" for k, v in self.proved_fraction.items()))
        rc = "; ".join(f"{c}: " + ", ".join(f"{r} {n}" for r, n in d.items()) for c, d in self.route_counts.items() if d)
        if rc:
            lines.append(f"leaves proved by route: {rc}")
        if self.counterexamples:
            lines.append("")
            lines.append(f"counterexamples ({self.n_counterexamples}, one per box, re-checked in float64 with the original model):")
            for c in self.counterexamples:
                pt = ", ".join(f"{p:.6g}" for p in c.point)
                vd = "" if c.Vdot is None else f"  Vdot = {c.Vdot:.6g}"
                lines.append(f"  {c.condition:<10}  x = ({pt})  V = {c.V:.6g}{vd}  (box depth {c.depth})")
            if self.n_counterexamples > len(self.counterexamples):
                lines.append(f"  ... {self.n_counterexamples - len(self.counterexamples)} more")
        if self.open_boxes:
            lines.append("")
            lines.append(f"open boxes ({self.n_open}; not proved, not refuted):")
            for ob in self.open_boxes:
                bx = " x ".join(f"[{a:.5g}, {c:.5g}]" for a, c in zip(ob.lo, ob.hi))
                bd = ", ".join(f"{k} {v:.4g}" for k, v in ob.bounds.items())
                lines.append(f"  {bx}  depth {ob.depth}  open: {', '.join(ob.failed)}  ({bd})  [{ob.reason}]")
            if self.n_open > len(self.open_boxes):
                lines.append(f"  ... {self.n_open - len(self.open_boxes)} more")
        lines += text_footer(self.notes, self.seconds, self.timings, self.verdict)
        return "\n".join(lines)

    def __str__(self) -> str:  # pragma: no cover - convenience
        return self.to_text()

    # ------------------------------------------------------------------ json
    def to_json(self, leaves: bool = True) -> dict[str, Any]:
        """A JSON-serialisable dict; ``leaves=False`` leaves out the leaf boxes (large)."""
        d = {
            "format": FORMAT,
            "verdict": self.verdict,
            "certified": bool(self.certified),
            "conditions": list(self.conditions),
            "routes": dict(self.routes),
            "dim": int(self.dim),
            "lo": [float(v) for v in self.lo],
            "hi": [float(v) for v in self.hi],
            "r_min": float(self.r_min),
            "r_min_rule": self.r_min_rule,
            "fractions": _jsonable(self.fractions),
            "proved_fraction": _jsonable(self.proved_fraction),
            "boxes": _jsonable(self.boxes),
            "route_counts": _jsonable(self.route_counts),
            "open_boxes": [b.as_dict() for b in self.open_boxes],
            "n_open": int(self.n_open),
            "counterexamples": [c.as_dict() for c in self.counterexamples],
            "n_counterexamples": int(self.n_counterexamples),
            "energy": self.energy,
            "field": self.field,
            "seconds": float(self.seconds),
            "timings": _jsonable(self.timings),
            "settings": _jsonable(self.settings),
            "notes": list(self.notes),
        }
        if leaves and self.leaves is not None:
            d["leaves"] = {
                "lo": np.asarray(self.leaves["lo"]).tolist(),
                "hi": np.asarray(self.leaves["hi"]).tolist(),
                "status": np.asarray(self.leaves["status"]).astype(int).tolist(),
                "depth": np.asarray(self.leaves["depth"]).astype(int).tolist(),
                "proved": np.asarray(self.leaves["proved"]).astype(int).tolist(),
            }
        return d

    @classmethod
    def from_json(cls, d: dict[str, Any] | str) -> CertificateReport:
        """Rebuild a report from :meth:`to_json` output (a dict or its JSON text)."""
        if isinstance(d, str):
            d = json.loads(d)
        kw = {k: v for k, v in d.items() if k not in ("format", "leaves")}
        for key in ("fractions", "proved_fraction", "boxes", "route_counts", "timings", "settings"):
            kw[key] = _unjson(d[key])
        kw["open_boxes"] = [OpenBox.from_dict(b) for b in d.get("open_boxes", [])]
        kw["counterexamples"] = [BoxCounterexample.from_dict(c) for c in d.get("counterexamples", [])]
        if "leaves" in d:
            n = int(d["dim"])
            kw["leaves"] = {
                "lo": np.asarray(d["leaves"]["lo"], dtype=float).reshape(-1, n),
                "hi": np.asarray(d["leaves"]["hi"], dtype=float).reshape(-1, n),
                "status": np.asarray(d["leaves"]["status"], dtype=np.int8),
                "depth": np.asarray(d["leaves"]["depth"], dtype=np.int16),
                "proved": np.asarray(d["leaves"]["proved"], dtype=bool).reshape(-1, len(d["conditions"])),
            }
        return cls(**kw)

    def save_json(self, path: str | Path, leaves: bool | None = None) -> Path:
        """Write :meth:`to_json`; ``leaves=None`` includes the leaf boxes when there are at most
        :data:`MAX_JSON_LEAVES` of them (a 3-D certificate can have millions)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        if leaves is None:
            leaves = self.leaves is not None and len(self.leaves["status"]) <= MAX_JSON_LEAVES
        path.write_text(json.dumps(self.to_json(leaves=leaves)))
        return path

    # ------------------------------------------------------------------ queries
    def proved_boxes_containing(self, points: Any, condition: str | None = None) -> np.ndarray:
        """Indices of leaves proved (for ``condition``, default: for all) that hold any of
        ``points`` (``(m, n)``; closed boxes). A sound certificate returns none for a point
        where the condition fails."""
        if self.leaves is None:
            raise ValueError("this report kept no leaves (certify(..., keep_leaves=False))")
        P = np.atleast_2d(np.asarray(points, dtype=float))
        proved = np.asarray(self.leaves["proved"], dtype=bool)
        if condition is None:
            sel = np.asarray(self.leaves["status"]) == STATUS.index("proved")
        else:
            if condition not in self.conditions:
                raise ValueError(f"unknown condition {condition!r}; this report has {self.conditions}")
            sel = proved[:, self.conditions.index(condition)]
        L, H = np.asarray(self.leaves["lo"])[sel], np.asarray(self.leaves["hi"])[sel]
        idx = np.flatnonzero(sel)
        inside = np.zeros(idx.size, dtype=bool)
        for p in P:
            inside |= np.all((L <= p) & (p <= H), axis=1)
        return idx[inside]

    # ------------------------------------------------------------------ figure
    def plot(self, ax: Any = None) -> Any:
        """2-D figure of the leaves: proved (green), undecided (orange), with a
        counterexample (red), inside the ball (grey); counterexamples as crosses."""
        if self.dim != 2:
            raise DimensionError(f"CertificateReport.plot draws 2-D certificates only; this one has dimension {self.dim}")
        import matplotlib.patches as mpatches
        import matplotlib.pyplot as plt
        from matplotlib.collections import PatchCollection

        if ax is None:
            fig = plt.figure(figsize=(6.4, 5.4))
            ax = fig.add_subplot(111)
        lo, hi = np.asarray(self.lo, dtype=float), np.asarray(self.hi, dtype=float)
        colours = {"proved": "#2ca02c", "excluded": "#bbbbbb", "undecided": "#ff9f1c", "refuted": "#d62728"}
        if self.leaves is not None:
            L, H, S = self.leaves["lo"], self.leaves["hi"], np.asarray(self.leaves["status"])
            for code, name in enumerate(STATUS):
                sel = np.flatnonzero(S == code)
                if not sel.size:
                    continue
                rects = [mpatches.Rectangle(L[i], *(H[i] - L[i])) for i in sel]
                ax.add_collection(PatchCollection(rects, facecolor=colours[name], edgecolor="k", linewidth=0.15, alpha=0.8))
                ax.plot([], [], "s", color=colours[name], label=f"{name} ({sel.size} boxes)")
        else:
            for ob in self.open_boxes:
                ax.add_patch(mpatches.Rectangle(ob.lo, ob.hi[0] - ob.lo[0], ob.hi[1] - ob.lo[1], fc=colours["undecided"], ec="k", lw=0.2))
        ax.add_patch(mpatches.Rectangle(lo, *(hi - lo), fill=False, ec="k", lw=0.8))
        ax.add_patch(mpatches.Circle((0.0, 0.0), self.r_min, fill=False, ec="k", ls="--", lw=0.8))
        ax.plot([], [], ls="--", color="k", label=f"excluded ball r_min = {self.r_min:.3g}")
        if self.counterexamples:
            P = np.array([c.point for c in self.counterexamples])
            ax.scatter(P[:, 0], P[:, 1], marker="x", c="k", s=30, zorder=5, label=f"counterexamples ({self.n_counterexamples})")
        pad = 0.02 * (hi - lo)
        ax.set_xlim(lo[0] - pad[0], hi[0] + pad[0])
        ax.set_ylim(lo[1] - pad[1], hi[1] + pad[1])
        ax.set_aspect("equal", adjustable="box")
        ax.legend(loc="best", fontsize=7, framealpha=0.75)
        ax.set_title(f"certify: {self.verdict}", fontsize=9)
        return ax

    def save_plot(self, path: str | Path, dpi: int = 130) -> Path:
        from ..plotting import save_figure

        return save_figure(self.plot(), path, dpi=dpi)

    def save(self, out_dir: str | Path, figure: bool = True, leaves: bool | None = None) -> dict[str, Path]:
        """Write ``certificate.json`` (and ``certificate.png`` in 2-D) into ``out_dir``
        (``leaves``: see :meth:`save_json`)."""
        out = Path(out_dir)
        paths = {"json": self.save_json(out / "certificate.json", leaves=leaves)}
        if figure and self.dim == 2:
            paths["figure"] = self.save_plot(out / "certificate.png")
        return paths
