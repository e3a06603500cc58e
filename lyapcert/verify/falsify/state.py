"""What the stages of one :func:`~lyapcert.verify.audit` share (:class:`AuditState`), and its
set-up from the audit's inputs (:func:`prepare`): the problem, the box, ``r_min``, the far radius
and an empty result per condition."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from ..core.domain import resolve_domain
from ..core.local import LocalRun
from ..core.problem import Problem
from . import conditions as C
from .options import check_r_min, select_conditions
from .report import ConditionResult


def all_finite(terms: dict[str, np.ndarray], has_field: bool) -> np.ndarray:
    """Rows where ``V``, ``gradV`` (and ``f``, ``Vdot``) are all finite."""
    finite = np.isfinite(terms["V"]) & np.all(np.isfinite(terms["gradV"]), axis=1)
    if has_field:
        finite &= np.all(np.isfinite(terms["f"]), axis=1) & np.isfinite(terms["Vdot"])
    return finite


@dataclasses.dataclass
class AuditGrid:
    """The grid stage's points and terms (``V``, ``gradV``, ``f``, ``Vdot`` by row): the first
    stage's, then the adaptive rounds' appended."""

    X: np.ndarray
    terms: dict[str, np.ndarray]
    outside: np.ndarray  # |x| >= r_min
    finite: np.ndarray  # every term finite
    spacing: float
    start_distance: float  # least distance between two IPOPT starts taken from these points


@dataclasses.dataclass
class AuditState:
    """What the stages of one audit share: the checked options, the problem and its box, and
    what the stages add -- the grid and its scales, the shell samples, the grid scores and each
    condition's final IPOPT iterates."""

    opt: dict[str, Any]
    tol: C.Tolerances
    rng: np.random.Generator
    prob: Problem
    lo: np.ndarray
    hi: np.ndarray
    domain_rule: str
    r_min: float
    r_min_rule: str
    far_radius: float
    results: dict[str, ConditionResult]
    notes: list[str]
    timings: dict[str, float] = dataclasses.field(default_factory=dict)
    grid: AuditGrid | None = None
    grid_info: dict[str, Any] = dataclasses.field(default_factory=dict)
    sc: C.Scales | None = None
    #: the points of a shell condition and their scores
    samples: dict[str, tuple[np.ndarray, np.ndarray]] = dataclasses.field(default_factory=dict)
    #: the far shell's points and V there (scored once Vmax is final)
    far_shell: tuple[np.ndarray, np.ndarray] | None = None
    grid_scores: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)
    finals: dict[str, LocalRun] = dataclasses.field(default_factory=dict)
    do_local: bool = False
    ipopts: dict[str, Any] = dataclasses.field(default_factory=dict)
    #: the adaptive rounds: points, half-widths, the best score of each condition per round
    adaptive_info: dict[str, Any] = dataclasses.field(default_factory=dict)
    #: the coverage numbers of the box points (:mod:`lyapcert.verify.falsify.coverage`)
    coverage: dict[str, Any] = dataclasses.field(default_factory=dict)
    #: when the current local search must stop starting solves (``local_time_limit``), and the
    #: local stage's overall deadline
    local_deadline: float = float("inf")
    local_end: float = float("inf")

    @property
    def diameter(self) -> float:
        return float(np.linalg.norm(self.hi - self.lo))

    @property
    def grid_stage(self) -> AuditGrid:  # the grid and the scales, for the stages after the grid stage
        assert self.grid is not None, "the audit's grid stage has not run"
        return self.grid

    @property
    def scales(self) -> C.Scales:
        assert self.sc is not None, "the audit's grid stage has not measured the scales"
        return self.sc


def prepare(energy: Any, field: Any, domain: Any, opt: dict[str, Any]) -> AuditState:
    """The problem, the box, ``r_min``, the far radius and an empty result per condition."""
    tol = C.Tolerances(opt["pos_rtol"], opt["dec_rtol"], opt["crit_rtol"], opt["zero_rtol"])
    rng = np.random.default_rng(opt["seed"])
    prob = Problem(energy, field)
    lo, hi, domain_rule = resolve_domain(domain, prob.n, energy, field)
    r_min, r_rule = check_r_min(opt["r_min"], lo, hi)
    notes = []
    if np.any(lo > 0) or np.any(hi < 0):
        notes.append("the box does not contain the target (origin); the audit still treats the origin as the target")
    if prob.torch_energy and str(prob.energy.dtype) != "torch.float64":
        notes.append(
            f"the energy's dtype is {prob.energy.dtype}: the grid and the re-checks run in that precision, not float64"
        )
    if domain_rule != "given":
        notes.append(f"domain: {domain_rule}")
    far_radius = opt["far_factor"] * float(np.linalg.norm(np.maximum(np.abs(lo), np.abs(hi))))  # farthest corner
    results = {
        c: ConditionResult(name=c, **C.describe(c, tol, r_min, opt["far_factor"], prob.guard))
        for c in select_conditions(opt["conditions"], prob)
    }
    return AuditState(opt, tol, rng, prob, lo, hi, domain_rule, r_min, r_rule, far_radius, results, notes)
