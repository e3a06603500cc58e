"""What :func:`lyapcert.verify.audit` returns: counterexamples, how they were searched, a verdict.

The report describes a *falsification*: a search for counterexamples that either finds some
(each re-checked in float64 with the original model) or finds none. Finding none is not a
proof, and the report says so in those words.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any, Callable

import numpy as np

VERDICT_FOUND = "counterexamples found"
VERDICT_NONE = "no counterexample found by falsification (not a proof)"


@dataclasses.dataclass
class Counterexample:
    """One point where a condition fails, re-checked with the original model.

    Attributes:
        condition: the condition's name (see :data:`lyapcert.verify.CONDITIONS`).
        point: the state, a list of ``n`` floats (model coordinates, target at 0).
        value: the raw quantity at the point (``V``, ``Vdot``, ``|gradV|``, ... see the
            condition's ``value`` description in the report).
        score: the condition's normalised score (a counterexample has the largest scores;
            see the condition's ``score`` description).
        source: where it came from: ``"grid"``, ``"local"`` (IPOPT), ``"sphere"`` (sampled
            sphere or shell) or ``"exact"`` (a check at the target).
    """

    condition: str
    point: list[float]
    value: float
    score: float
    source: str = "grid"

    def as_dict(self) -> dict[str, Any]:
        return {
            "condition": self.condition,
            "point": [float(p) for p in self.point],
            "value": _num(self.value),
            "score": _num(self.score),
            "source": self.source,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Counterexample:
        return cls(d["condition"], [float(p) for p in d["point"]], _unnum(d["value"]), _unnum(d["score"]), d.get("source", "grid"))


@dataclasses.dataclass
class ConditionResult:
    """The search of one condition.

    Attributes:
        name, description: the condition and what it asks.
        score: the definition of the normalised score; ``criterion``: when a point counts.
        value: what :attr:`Counterexample.value` holds for this condition.
        margin: the largest score found anywhere (grid and local); below the criterion's
            threshold it says by how much the condition held at the worst point found.
        margin_point: where that score was found.
        grid_points: points of the grid this condition was evaluated on.
        grid_violations: how many of them met the criterion (before re-check and dedup).
        starts: IPOPT starts (``top_k`` worst grid points + random ones);
        solver_successes / solver_failures: IPOPT outcomes (a failure is any status other
            than ``Solve_Succeeded`` / ``Solved_To_Acceptable_Level``, including an exception;
            its last iterate is still re-checked).
        statuses: count of each IPOPT return status.
        seconds: wall time of this condition's local stage.
        counterexamples: distinct re-checked counterexamples, worst first (at most
            ``max_report``); ``n_counterexamples`` counts the distinct ones among the
            re-checked candidates (the 200 worst violating grid points and every final
            iterate), while ``grid_violations`` counts every violating grid point.
        extra: condition-specific numbers (e.g. ``c`` of the local quadratic bound).
    """

    name: str
    description: str
    score: str
    criterion: str
    value: str
    margin: float | None = None
    margin_point: list[float] | None = None
    grid_points: int = 0
    grid_violations: int = 0
    starts: int = 0
    solver_successes: int = 0
    solver_failures: int = 0
    statuses: dict[str, int] = dataclasses.field(default_factory=dict)
    seconds: float = 0.0
    n_counterexamples: int = 0
    counterexamples: list[Counterexample] = dataclasses.field(default_factory=list)
    extra: dict[str, Any] = dataclasses.field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        d = {k: getattr(self, k) for k in (
            "name", "description", "score", "criterion", "value", "grid_points", "grid_violations", "starts",
            "solver_successes", "solver_failures", "seconds", "n_counterexamples")}
        d["margin"] = _num(self.margin) if self.margin is not None else None
        d["margin_point"] = [float(p) for p in self.margin_point] if self.margin_point is not None else None
        d["statuses"] = dict(self.statuses)
        d["counterexamples"] = [c.as_dict() for c in self.counterexamples]
        d["extra"] = _jsonable(self.extra)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ConditionResult:
        kw = dict(d)
        kw["margin"] = _unnum(d["margin"]) if d.get("margin") is not None else None
        kw["counterexamples"] = [Counterexample.from_dict(c) for c in d.get("counterexamples", [])]
        kw["extra"] = _unjson(d.get("extra", {}))
        return cls(**kw)


@dataclasses.dataclass
class AuditReport:
    """The result of :func:`lyapcert.verify.audit`.

    Attributes:
        verdict: exactly ``"counterexamples found"`` or
            ``"no counterexample found by falsification (not a proof)"``.
        conditions: the conditions searched, in order.
        results: one :class:`ConditionResult` per condition.
        dim, lo, hi: state dimension and the audited box.
        r_min, r_min_rule: radius of the ball around the target excluded from the
            positivity, decrease, critical-point and guard searches, and how it was chosen.
        far_radius: radius of the shell of the growth condition.
        grid: grid stage: points, resolution (per axis), spacing, backend, seconds.
        local: local stage: settings, solves, successes, failures, statuses, seconds.
        scales: the normalising constants measured on the grid (``kappa``, ``nu``, ...).
        energy, field: what was audited.
        seconds: total wall time; ``timings``: per stage.
        settings: every option that shaped the search.
        notes: things worth knowing (fallbacks, warnings, twin mismatch).
    """

    verdict: str
    conditions: list[str]
    results: dict[str, ConditionResult]
    dim: int
    lo: list[float]
    hi: list[float]
    r_min: float
    r_min_rule: str
    far_radius: float | None
    grid: dict[str, Any]
    local: dict[str, Any]
    scales: dict[str, float]
    energy: str
    field: str
    seconds: float
    timings: dict[str, float]
    settings: dict[str, Any]
    notes: list[str] = dataclasses.field(default_factory=list)
    _plot_terms: Callable[[np.ndarray], dict[str, np.ndarray]] | None = dataclasses.field(
        default=None, repr=False, compare=False
    )

    # ------------------------------------------------------------------ queries
    @property
    def found(self) -> bool:
        """Whether any counterexample was found."""
        return self.verdict == VERDICT_FOUND

    @property
    def counterexamples(self) -> dict[str, list[Counterexample]]:
        """Counterexamples per condition (conditions without any are left out)."""
        return {k: r.counterexamples for k, r in self.results.items() if r.counterexamples}

    def all_counterexamples(self) -> list[Counterexample]:
        return [c for r in self.results.values() for c in r.counterexamples]

    # ------------------------------------------------------------------ text
    def to_text(self) -> str:
        lines = ["lyapcert audit: a search for counterexamples (falsification, not a proof)"]
        lines.append(f"energy: {self.energy}")
        lines.append(f"field:  {self.field}")
        box = " x ".join(f"[{a:.4g}, {b:.4g}]" for a, b in zip(self.lo, self.hi))
        lines.append(f"domain: box {box} (dim {self.dim}); excluded ball |x| < r_min = {self.r_min:.4g} ({self.r_min_rule})")
        g = self.grid
        res = "x".join(str(r) for r in g.get("resolution", []))
        lines.append(
            f"grid:   {g.get('points', 0)} points ({res}, spacing {g.get('spacing', float('nan')):.3g}), "
            f"backend {g.get('backend', '?')}, {g.get('seconds', 0.0):.2f} s"
        )
        lo = self.local
        status = ", ".join(f"{k}: {v}" for k, v in sorted(lo.get("statuses", {}).items()))
        lines.append(
            f"local:  IPOPT from the {lo.get('top_k', 0)} worst grid points + {lo.get('random_starts', 0)} random starts "
            f"per condition (max_iter {lo.get('max_iter', '?')}, {lo.get('mode', 'loop')}): {lo.get('solves', 0)} solves, "
            f"{lo.get('successes', 0)} converged, {lo.get('failures', 0)} did not"
            + (f" ({status})" if status else "")
            + f", {lo.get('seconds', 0.0):.2f} s"
        )
        lines.append(f"re-check: every counterexample re-evaluated in float64 with the original model ({self.timings.get('recheck', 0.0):.2f} s)")
        lines.append("")
        w = max(len(c) for c in self.conditions) if self.conditions else 10
        lines.append(f"{'condition':<{w}}  {'found':>5}  {'margin':>11}  criterion")
        for name in self.conditions:
            r = self.results[name]
            margin = "-" if r.margin is None else f"{r.margin:.4g}"
            lines.append(f"{name:<{w}}  {r.n_counterexamples:>5}  {margin:>11}  {r.criterion}")
        lines.append("")
        lines.append("scores (the margin is the largest score found; a counterexample meets the criterion):")
        for name in self.conditions:
            lines.append(f"  {name}: {self.results[name].score}")
        for name in self.conditions:
            r = self.results[name]
            if r.extra:
                txt = ", ".join(f"{k} = {_fmt(v)}" for k, v in r.extra.items())
                lines.append(f"  {name}: {txt}")
        if self.all_counterexamples():
            lines.append("")
            lines.append("counterexamples (worst first, re-checked):")
            for name in self.conditions:
                r = self.results[name]
                for c in r.counterexamples:
                    pt = ", ".join(f"{p:.6g}" for p in c.point)
                    lines.append(f"  {name:<{w}}  x = ({pt})  {r.value} = {c.value:.6g}  score = {c.score:.4g}  [{c.source}]")
                if r.n_counterexamples > len(r.counterexamples):
                    lines.append(f"  {name:<{w}}  ... {r.n_counterexamples - len(r.counterexamples)} more distinct points")
        lines += text_footer(self.notes, self.seconds, self.timings, self.verdict)
        return "\n".join(lines)

    def __str__(self) -> str:  # pragma: no cover - convenience
        return self.to_text()

    # ------------------------------------------------------------------ json
    def to_json(self) -> dict[str, Any]:
        """A JSON-serialisable dict (``json.dumps(report.to_json())`` works); see :meth:`from_json`."""
        return {
            "format": "lyapcert-audit/1",
            "verdict": self.verdict,
            "conditions": list(self.conditions),
            "results": {k: v.as_dict() for k, v in self.results.items()},
            "dim": self.dim,
            "lo": [float(v) for v in self.lo],
            "hi": [float(v) for v in self.hi],
            "r_min": float(self.r_min),
            "r_min_rule": self.r_min_rule,
            "far_radius": None if self.far_radius is None else float(self.far_radius),
            "grid": _jsonable(self.grid),
            "local": _jsonable(self.local),
            "scales": _jsonable(self.scales),
            "energy": self.energy,
            "field": self.field,
            "seconds": float(self.seconds),
            "timings": _jsonable(self.timings),
            "settings": _jsonable(self.settings),
            "notes": list(self.notes),
        }

    @classmethod
    def from_json(cls, d: dict[str, Any] | str) -> AuditReport:
        """Rebuild a report from :meth:`to_json` output (a dict or its JSON text)."""
        if isinstance(d, str):
            d = json.loads(d)
        kw = {k: v for k, v in d.items() if k != "format"}
        kw["results"] = {k: ConditionResult.from_dict(v) for k, v in d["results"].items()}
        for key in ("grid", "local", "scales", "timings", "settings"):
            kw[key] = _unjson(d[key])
        return cls(**kw)

    def save_json(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(self.to_json(), indent=2))
        return path

    def save_text(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(self.to_text() + "\n")
        return path

    # ------------------------------------------------------------------ figure
    def plot(self, ax: Any = None, resolution: int = 150) -> Any:
        """2-D figure: V level sets, the field's streamlines, counterexamples by condition.

        The excluded ball is drawn dashed and the box outlined. Level sets and streamlines
        need the audited model, which a report rebuilt with :meth:`from_json` no longer has;
        such a report draws the counterexamples, the ball and the box only.
        """
        from .plot import plot_report

        return plot_report(self, ax=ax, resolution=resolution)

    def save_plot(self, path: str | Path, dpi: int = 130) -> Path:
        from ..plotting import save_figure

        return save_figure(self.plot(), path, dpi=dpi)

    def save(self, out_dir: str | Path, figure: bool = True) -> dict[str, Path]:
        """Write ``audit.json`` (and ``audit.png`` in 2-D) into ``out_dir``."""
        out = Path(out_dir)
        paths = {"json": self.save_json(out / "audit.json")}
        if figure and self.dim == 2:
            paths["figure"] = self.save_plot(out / "audit.png")
        return paths


# ---------------------------------------------------------------------- json helpers
def text_footer(notes: list[str], seconds: float, timings: dict[str, float], verdict: str) -> list[str]:
    """The last lines of a report's text: notes, wall time with its parts, and the verdict."""
    lines: list[str] = []
    if notes:
        lines += ["", "notes:"] + [f"  - {n}" for n in notes]
    lines += ["", f"wall time: {seconds:.2f} s ({', '.join(f'{k} {v:.2f} s' for k, v in timings.items())})",
              f"verdict: {verdict}"]
    return lines


def _num(v: Any) -> Any:
    """A float for JSON: non-finite values as strings ("inf", "-inf", "nan")."""
    v = float(v)
    if np.isfinite(v):
        return v
    return "nan" if np.isnan(v) else ("inf" if v > 0 else "-inf")


def _unnum(v: Any) -> float:
    return float(v)


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return [_jsonable(v) for v in obj.tolist()]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return _num(obj)
    return obj


def _unjson(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _unjson(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_unjson(v) for v in obj]
    if obj in ("inf", "-inf", "nan"):
        return float(obj)
    return obj


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, list) and all(isinstance(u, (int, float)) for u in v):
        return "(" + ", ".join(f"{u:.4g}" for u in v) + ")"
    return str(v)
