"""What :func:`lyapcert.verify.audit` returns: counterexamples, how they were searched, a verdict.

The report describes a *falsification*: a search for counterexamples that either finds some
(each re-checked in float64 with the original model) or finds none. Finding none is not a
proof, and the report says so in those words.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np

from ..core.plot import plot_audit
from ..core.report_base import Record, Report, box_text, not_stored, numbers, record, records, text_footer

VERDICT_FOUND = "counterexamples found"
VERDICT_NONE = "no counterexample found by falsification (not a proof)"


@record
class Counterexample(Record):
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
    value: float = numbers()
    score: float = numbers()
    source: str = "grid"


@record
class ConditionResult(Record):
    """The search of one condition.

    Attributes:
        name, description: the condition and what it asks.
        score: the definition of the normalised score; ``criterion``: when a point counts.
        value: what :attr:`Counterexample.value` holds for this condition.
        grid_points: points of the grid this condition was evaluated on (the first stage's and
            every adaptive round's, outside the ball and with finite terms).
        adaptive_points: how many of the adaptive rounds' points were placed around this
            condition's worst points (every adaptive point is evaluated on every condition).
        grid_violations: how many of them met the criterion (before re-check and dedup).
        starts: IPOPT starts (``top_k`` worst grid points + random ones);
        solver_successes / solver_failures: IPOPT outcomes (a failure is any status other
            than ``Solve_Succeeded`` / ``Solved_To_Acceptable_Level``, including an exception;
            its last iterate is still re-checked).
        seconds: wall time of this condition's local stage.
        counterexamples: distinct re-checked counterexamples, worst first (at most
            ``max_report``); ``n_counterexamples`` counts the distinct ones among the
            re-checked candidates (the 200 worst violating grid points and every final
            iterate), while ``grid_violations`` counts every violating grid point.
        margin: the largest score found anywhere (grid and local); below the criterion's
            threshold it says by how much the condition held at the worst point found.
        margin_point: where that score was found.
        statuses: count of each IPOPT return status.
        extra: condition-specific numbers (e.g. ``c`` of the local quadratic bound).
    """

    name: str
    description: str
    score: str
    criterion: str
    value: str
    grid_points: int = 0
    adaptive_points: int = 0
    grid_violations: int = 0
    starts: int = 0
    solver_successes: int = 0
    solver_failures: int = 0
    seconds: float = 0.0
    n_counterexamples: int = 0
    margin: float | None = numbers(default=None)
    margin_point: list[float] | None = None
    statuses: dict[str, int] = dataclasses.field(default_factory=dict)
    counterexamples: list[Counterexample] = records(Counterexample, default_factory=list)
    extra: dict[str, Any] = numbers(default_factory=dict)


@record
class AuditReport(Report):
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
        adaptive: the adaptive rounds: ``rounds``, ``points``, ``half_widths`` (of the cubes
            around the centres, box scaled to the unit cube) and ``best_score`` (per condition,
            the best score before each round and after the last).
        coverage: what the box points cover, in the box scaled to the unit cube
            (:mod:`lyapcert.verify.falsify.coverage`): ``dispersion`` (a lower estimate of the
            covering radius), ``median_distance``, ``within`` (the fraction of the box within
            ``radius`` of a point, estimated, with ``within_stderr``), ``axis_bins_min``, ...
        searched: what was searched, in one line (the verdict line of the text ends with it).
        local: local stage: settings, solves, successes, failures, statuses, seconds.
        scales: the normalising constants measured on the grid (``kappa``, ``nu``, ...).
        energy, field: what was audited.
        seconds: total wall time; ``timings``: per stage.
        settings: every option that shaped the search.
        notes: things worth knowing (fallbacks, warnings, twin mismatch).
        model_terms: ``V``, ``gradV`` (and ``f``, ``Vdot``) of the audited model at the rows of
            an array, for the figure; not stored, so ``None`` in a report read from JSON.
    """

    FORMAT = "lyapcert-audit/1"
    FILE_STEM = "audit"
    TITLE = "lyapcert audit: a search for counterexamples (falsification, not a proof)"
    JSON_INDENT = 2

    verdict: str
    conditions: list[str]
    results: dict[str, ConditionResult] = records(ConditionResult)
    dim: int
    lo: list[float]
    hi: list[float]
    r_min: float
    r_min_rule: str
    far_radius: float | None
    grid: dict[str, Any] = numbers()
    local: dict[str, Any] = numbers()
    scales: dict[str, float] = numbers()
    adaptive: dict[str, Any] = numbers(default_factory=dict)
    coverage: dict[str, Any] = numbers(default_factory=dict)
    searched: str = ""
    model_terms: Callable[[np.ndarray], dict[str, np.ndarray]] | None = not_stored(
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

    @property
    def verdict_line(self) -> str:
        """The verdict in one line with what was searched: ``no counterexample found by
        falsification (not a proof); searched: ...``, or the counterexamples found per
        condition and what was searched."""
        searched = f"searched: {self.searched}" if self.searched else "searched: see the report above"
        if not self.found:
            return f"{VERDICT_NONE}; {searched}"
        per = ", ".join(f"{k} {r.n_counterexamples}" for k, r in self.results.items() if r.n_counterexamples)
        return f"{VERDICT_FOUND} ({per}); {searched}"

    # ------------------------------------------------------------------ text
    def to_text(self) -> str:
        lines = [self.TITLE, f"energy: {self.energy}", f"field:  {self.field}", self.binding_line(), *self.text_body()]
        return "\n".join(lines + text_footer(self.notes, self.seconds, self.timings, self.verdict_line))

    def text_body(self) -> list[str]:
        w = max(len(c) for c in self.conditions) if self.conditions else 10
        stages = self._stage_lines()
        lines = stages[:2] + coverage_lines(self.adaptive, self.coverage) + stages[2:]
        return lines + self._searched_lines(w) + self._condition_lines(w) + self._counterexample_lines(w)

    def _searched_lines(self, w: int) -> list[str]:
        lines = ["", f"{'condition':<{w}}  {'points':>9}  {'adaptive':>8}  {'starts':>6}  {'converged':>9}  not run"]
        for name in self.conditions:
            r = self.results[name]
            lines.append(
                f"{name:<{w}}  {r.grid_points:>9}  {r.adaptive_points:>8}  {r.starts:>6}  "
                f"{r.solver_successes:>9}  {int(r.extra.get('starts_not_run', 0))}"
            )
        return lines

    def _stage_lines(self) -> list[str]:
        g, lo = self.grid, self.local
        res = "x".join(str(r) for r in g.get("resolution", []))
        status = ", ".join(f"{k}: {v}" for k, v in sorted(lo.get("statuses", {}).items()))
        return [
            f"domain: box {box_text(self.lo, self.hi)} (dim {self.dim}); "
            f"excluded ball |x| < r_min = {self.r_min:.4g} ({self.r_min_rule})",
            (
                f"grid:   {g.get('points', 0)} scrambled Sobol points (seed {g.get('seed')}; a regular grid is poor "
                f"from 6-D on, or would have fewer than 3 points per axis), "
                if g.get("sampling") == "sobol"
                else f"grid:   {g.get('points', 0)} points ({res}, spacing {g.get('spacing', float('nan')):.3g}), "
            )
            + f"backend {g.get('backend', '?')}, {g.get('seconds', 0.0):.2f} s",
            f"local:  IPOPT from the {lo.get('top_k', 0)} worst grid points + "
            f"{lo.get('random_starts', 0)} random starts "
            f"per condition (max_iter {lo.get('max_iter', '?')}, {lo.get('mode', 'loop')}): "
            f"{lo.get('solves', 0)} solves, "
            f"{lo.get('successes', 0)} converged, {lo.get('failures', 0)} did not"
            + (f" ({status})" if status else "")
            + f", {lo.get('seconds', 0.0):.2f} s",
            "re-check: every counterexample re-evaluated in float64 with the original model "
            f"({self.timings.get('recheck', 0.0):.2f} s)",
        ]

    def _condition_lines(self, w: int) -> list[str]:
        lines = ["", f"{'condition':<{w}}  {'found':>5}  {'margin':>11}  criterion"]
        for name in self.conditions:
            r = self.results[name]
            margin = "-" if r.margin is None else f"{r.margin:.4g}"
            lines.append(f"{name:<{w}}  {r.n_counterexamples:>5}  {margin:>11}  {r.criterion}")
        lines += ["", "scores (the margin is the largest score found; a counterexample meets the criterion):"]
        lines += [f"  {name}: {self.results[name].score}" for name in self.conditions]
        for name in self.conditions:
            r = self.results[name]
            if r.extra:
                lines.append(f"  {name}: " + ", ".join(f"{k} = {_format_extra(v)}" for k, v in r.extra.items()))
        return lines

    def _counterexample_lines(self, w: int) -> list[str]:
        if not self.all_counterexamples():
            return []
        lines = ["", "counterexamples (worst first, re-checked):"]
        for name in self.conditions:
            r = self.results[name]
            for c in r.counterexamples:
                pt = ", ".join(f"{p:.6g}" for p in c.point)
                lines.append(
                    f"  {name:<{w}}  x = ({pt})  {r.value} = {c.value:.6g}  score = {c.score:.4g}  [{c.source}]"
                )
            if r.n_counterexamples > len(r.counterexamples):
                lines.append(f"  {name:<{w}}  ... {r.n_counterexamples - len(r.counterexamples)} more distinct points")
        return lines

    # ------------------------------------------------------------------ figure
    def plot(self, ax: Any = None, resolution: int = 150, demos: Any = None) -> Any:
        """2-D figure: V level sets, the field's streamlines, counterexamples by condition.

        The excluded ball is drawn dashed and the box outlined. Level sets and streamlines
        need the audited model (:attr:`model_terms`), which a report rebuilt with
        :meth:`from_json` no longer has; such a report draws the counterexamples, the ball
        and the box only.

        Args:
            ax: the axes to draw on (default: a new figure's).
            resolution: of the grid of ``V`` and the streamlines.
            demos: the :class:`~lyapcert.data.Demonstrations` the model was trained on: the
                figure is then drawn in the data's units (``target + scale * x``) with the
                demonstrations; without it, in the training coordinates the audit ran in.

        Returns:
            the axes (:func:`lyapcert.plotting.audit_figure` returns the Figure).
        """
        return plot_audit(self, ax=ax, resolution=resolution, demos=demos)


def _format_extra(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, list) and all(isinstance(u, (int, float)) for u in v):
        return "(" + ", ".join(f"{u:.4g}" for u in v) + ")"
    return str(v)


def coverage_lines(adaptive: dict[str, Any], cov: dict[str, Any]) -> list[str]:
    """The text lines of the adaptive rounds and of the coverage numbers."""
    lines = []
    if adaptive.get("rounds"):
        hw = adaptive.get("half_widths") or [float("nan")]
        lines.append(
            f"adaptive: {adaptive.get('points', 0)} points in {adaptive['rounds']} rounds around the worst points "
            f"of each box condition (cube half-widths {hw[0]:.3g} .. {hw[-1]:.3g}, box scaled to the unit cube)"
        )
    else:
        lines.append("adaptive: off (adaptive_rounds = 0)")
    if cov.get("dispersion") is not None:
        lines.append(
            f"coverage: {cov['samples']} box points; estimates from {cov['probes']} random probes, box scaled "
            f"to the unit cube: covering radius >= {cov['dispersion']:.3g} (a lower estimate: a point that far "
            f"from every sample was found), median distance to a sample {cov['median_distance']:.3g}, "
            f"{100 * cov['within']:.3g}% (+- {100 * cov['within_stderr']:.2g}%) of the box within "
            f"{cov['radius']:g} of a sample; each axis's projections fill >= {100 * cov['axis_bins_min']:.3g}% "
            f"of {cov['axis_bins']} bins"
        )
        if "grid_dispersion" in cov:
            lines[-1] += f"; the grid alone: covering radius {cov['grid_dispersion']:.3g} (exact)"
    return lines


def searched_text(points: int, dim: int, adaptive: dict[str, Any], cov: dict[str, Any], local: dict[str, Any]) -> str:
    """What was searched, in one line (:attr:`AuditReport.searched`)."""
    parts = [f"{points} points in {dim}-D" + (f" ({adaptive['points']} adaptive)" if adaptive.get("rounds") else "")]
    if cov.get("dispersion") is not None:
        parts.append(
            f"covering radius >= {cov['dispersion']:.2g} of the unit-scaled box (estimate), "
            f"{100 * cov['within']:.3g}% of it within {cov['radius']:g} of a point"
        )
    if local.get("enabled"):
        parts.append(f"{local.get('solves', 0)} local searches, {local.get('successes', 0)} converged")
        if local.get("starts_not_run"):
            parts.append(f"{local['starts_not_run']} starts not run (local_time_limit)")
    else:
        parts.append("no local search")
    return "; ".join(parts)
