"""The options of :func:`lyapcert.verify.audit`: their defaults and their checks (see the
``audit`` docstring for what each one does)."""

from __future__ import annotations

from typing import Any

import numpy as np

from ...errors import InvalidInputError, UnknownNameError
from ...options import Choice, Flag, Integer, Option, Real, Settings, Strings, by_name, defaults, seed_option, validate
from ..core.excluded_ball import R_MIN, checked_r_min
from . import conditions as C

_TOLERANCE = "a tolerance, see lyapcert.verify.falsify.conditions"

#: The options of :func:`~lyapcert.verify.audit`, each declared once (:mod:`lyapcert.options`).
AUDIT_OPTIONS: tuple[Option, ...] = (
    Integer(
        "budget",
        100_000,
        minimum=4,
        maximum=10**7,
        why="memory",
        help="points of the search's first stage: up to 5-D a regular grid with floor(budget^(1/n)) points per "
        "axis, or, from 6-D on (or when that is fewer than 3 per axis), this many scrambled Sobol points",
    ),
    Integer(
        "adaptive_rounds",
        8,
        minimum=0,
        maximum=50,
        why="time",
        help="rounds of adaptive sampling after the first stage, each concentrating adaptive_points new Sobol "
        "points in shrinking cubes around the worst points so far of each box condition (0: off)",
    ),
    Integer(
        "adaptive_points",
        None,
        optional=True,
        minimum=1,
        maximum=10**7,
        why="memory",
        help="points of each adaptive round, shared equally by the box conditions and their centres "
        "(None: budget // 10, at least 1)",
    ),
    Integer(
        "adaptive_centres",
        5,
        minimum=1,
        maximum=1000,
        why="time",
        help="worst points (spread out) of each box condition that an adaptive round samples around",
    ),
    Integer(
        "coverage_probes",
        4000,
        minimum=0,
        maximum=10**6,
        why="time",
        help="random probes of the coverage estimate (dispersion, fraction within coverage_radius; 0: not measured)",
    ),
    Real(
        "coverage_radius",
        0.1,
        above=0,
        help="radius, in the box scaled to the unit cube, of the coverage report's fraction of the box within it",
    ),
    Real(
        "local_time_limit",
        None,
        optional=True,
        above=0,
        help="seconds of the IPOPT local searches, shared by the conditions (None: no limit); starts left "
        "when it is spent are not run and are counted",
    ),
    R_MIN,
    Integer(
        "top_k",
        10,
        minimum=0,
        maximum=10_000,
        why="time",
        help="IPOPT starts from the worst grid points, per condition",
    ),
    Integer("random_starts", 20, minimum=0, maximum=10_000, why="time", help="random IPOPT starts per condition"),
    Integer("max_iter", 100, minimum=1, maximum=100_000, why="time", help="IPOPT iterations per start"),
    seed_option("seed of the random starts and of the Sobol points"),
    Strings(
        "conditions",
        None,
        optional=True,
        single=True,
        help="names of the conditions to search (None: every applicable one of lyapcert.verify.CONDITIONS)",
    ),
    Choice(
        "grid_backend", "auto", choices=("auto", "torch", "casadi"), names=True, help="how the grid stage evaluates"
    ),
    Choice("local_mode", "thread", choices=("loop", "thread"), names=True, help="how the IPOPT starts run"),
    Choice("nlp_symbol", "auto", choices=("auto", "SX", "MX"), names=True, help="CasADi symbols of the IPOPT problems"),
    Integer("sphere_samples", 2000, minimum=0, help="points of each local positivity shell around the target"),
    Real("far_factor", 10.0, above=1, help="the far growth shell starts at this factor x the farthest box corner"),
    Real(
        "far_factor_max",
        1e6,
        at_least=0,
        help="the far shell moves out by factors of 10 up to this factor (>= far_factor)",
    ),
    Integer("far_directions", 2000, minimum=0, help="directions of the far growth shell"),
    Integer("max_report", 10, minimum=0, help="counterexamples listed per condition (all are counted)"),
    Real("dedup_rtol", 1e-3, at_least=0, help="counterexamples closer than this (relative) are one"),
    Real("pos_rtol", 1e-9, at_least=0, help=_TOLERANCE + " (positivity)"),
    Real("dec_rtol", 1e-9, at_least=0, help=_TOLERANCE + " (decrease)"),
    Real("crit_rtol", 1e-6, at_least=0, help=_TOLERANCE + " (critical points)"),
    Real("zero_rtol", 1e-9, at_least=0, help=_TOLERANCE + " (the target)"),
    Settings("ipopt_options", None, optional=True, help="more IPOPT options"),
    Flag("local", True, help="run the IPOPT local searches (False: the grid stage only)"),
)
#: ``{name: declaration}`` of :data:`AUDIT_OPTIONS`.
AUDIT = by_name(AUDIT_OPTIONS)
DEFAULTS: dict[str, Any] = defaults(AUDIT_OPTIONS, normalise=False)


def check_options(options: dict[str, Any]) -> dict[str, Any]:
    """The audit's options resolved by their declarations (:func:`lyapcert.options.validate`),
    then the one rule between two of them, ``far_factor_max >= far_factor``."""
    opt = validate(AUDIT_OPTIONS, options, "audit")
    if opt["adaptive_points"] is None:
        opt["adaptive_points"] = max(opt["budget"] // 10, 1)
    if opt["far_factor_max"] < opt["far_factor"]:
        raise InvalidInputError(
            f"audit option far_factor_max must be >= far_factor ({opt['far_factor']}), got {opt['far_factor_max']}"
        )
    return opt


#: Smallest ``r_min`` relative to the box's radius: the local positivity shells reach down to
#: ``r_min / 100``, where ``V ~ (1e-14)^2 Vtyp`` would already be far below the rounding of ``V(0)``.
MIN_R_MIN_RATIO = 1e-12


def check_r_min(r_min: Any, lo: np.ndarray, hi: np.ndarray) -> tuple[float, str]:
    """``(r_min, rule)``, the given or default radius checked by the verifiers' one rule
    (:func:`~lyapcert.verify.core.excluded_ball.checked_r_min`: a finite number > 0 less than the
    box's radius ``R``, its farthest point from the target), and ``r_min >= 1e-12 R``."""
    return checked_r_min(
        r_min,
        lo,
        hi,
        min_ratio=MIN_R_MIN_RATIO,
        fix="give a smaller r_min (lyapcert audit --r-min; default 0.01 x box diameter)",
    )


def select_conditions(requested: Any, prob: Any) -> list[str]:
    """The conditions to search, in :data:`~lyapcert.verify.falsify.conditions.CONDITIONS` order."""
    applicable = [
        c
        for c in C.CONDITIONS
        if (c not in C.NEEDS_FIELD or prob.has_field) and (c != "guard" or prob.guard is not None)
    ]
    if requested is None:
        return applicable
    req = [requested] if isinstance(requested, str) else list(requested)
    for c in req:
        if c not in C.CONDITIONS:
            raise UnknownNameError(f"unknown condition {c!r}; expected some of {C.CONDITIONS}")
        if c not in applicable:
            why = "a field exposing .guard (StableDynamics)" if c == "guard" else "a field"
            raise InvalidInputError(f"condition {c!r} needs {why}")
    return [c for c in C.CONDITIONS if c in req]
