"""The options of :func:`lyapcert.verify.audit`: their defaults and their checks (see the
``audit`` docstring for what each one does)."""

from __future__ import annotations

from typing import Any

import numpy as np

from ...errors import InvalidInputError, UnknownNameError
from . import conditions as C
from ..core.excluded_ball import as_radius, checked_r_min

DEFAULTS: dict[str, Any] = {
    "budget": 100_000,
    "r_min": None,
    "top_k": 10,
    "random_starts": 20,
    "max_iter": 100,
    "seed": 0,
    "conditions": None,
    "grid_backend": "auto",
    "local_mode": "thread",
    "nlp_symbol": "auto",
    "sphere_samples": 2000,
    "far_factor": 10.0,
    "far_factor_max": 1e6,
    "far_directions": 2000,
    "max_report": 10,
    "dedup_rtol": 1e-3,
    "pos_rtol": 1e-9,
    "dec_rtol": 1e-9,
    "crit_rtol": 1e-6,
    "zero_rtol": 1e-9,
    "ipopt_options": None,
    "local": True,
}


def check_options(options: dict[str, Any]) -> dict[str, Any]:
    """``DEFAULTS`` updated with ``options``, each checked (type, range, allowed values)."""
    unknown = sorted(set(options) - set(DEFAULTS))
    if unknown:
        raise UnknownNameError(f"unknown audit option(s) {unknown}; valid options: {sorted(DEFAULTS)}")
    opt = {**DEFAULTS, **options}
    for key in ("budget", "top_k", "random_starts", "max_iter", "sphere_samples", "far_directions", "max_report"):
        v = opt[key]
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
            raise InvalidInputError(f"audit option {key} must be an integer >= 0, got {v!r}")
    if opt["budget"] < 4:
        raise InvalidInputError(f"audit option budget must be >= 4 grid points, got {opt['budget']}")
    if opt["max_iter"] < 1:
        raise InvalidInputError(f"audit option max_iter must be >= 1, got {opt['max_iter']}")
    for key in ("far_factor", "far_factor_max", "dedup_rtol", "pos_rtol", "dec_rtol", "crit_rtol", "zero_rtol"):
        v = opt[key]
        if not isinstance(v, (int, float)) or not np.isfinite(v) or v < 0:
            raise InvalidInputError(f"audit option {key} must be a finite number >= 0, got {v!r}")
    if opt["far_factor"] <= 1:
        raise InvalidInputError(f"audit option far_factor must be > 1, got {opt['far_factor']}")
    if opt["far_factor_max"] < opt["far_factor"]:
        raise InvalidInputError(
            f"audit option far_factor_max must be >= far_factor ({opt['far_factor']}), got {opt['far_factor_max']}"
        )
    if opt["r_min"] is not None and not (as_radius(opt["r_min"]) or 0) > 0:  # a bool is not a radius, nor inf
        raise InvalidInputError(f"audit option r_min must be a finite number > 0, got {str(opt['r_min'])[:40]}")
    if opt["local_mode"] not in ("loop", "thread"):
        raise InvalidInputError(f"audit option local_mode must be 'loop' or 'thread', got {opt['local_mode']!r}")
    if opt["nlp_symbol"] not in ("auto", "SX", "MX"):
        raise InvalidInputError(f"audit option nlp_symbol must be 'auto', 'SX' or 'MX', got {opt['nlp_symbol']!r}")
    return opt


#: Smallest ``r_min`` relative to the box's radius: the local positivity shells reach down to
#: ``r_min / 100``, where ``V ~ (1e-14)^2 Vtyp`` would already be far below the rounding of ``V(0)``.
MIN_R_MIN_RATIO = 1e-12


def check_r_min(r_min: Any, lo: np.ndarray, hi: np.ndarray) -> tuple[float, str]:
    """``(r_min, rule)``, the given or default radius checked by the verifiers' one rule
    (:func:`~lyapcert.verify.core.excluded_ball.checked_r_min`: a finite number > 0 less than the
    box's radius ``R``, its farthest point from the target), and ``r_min >= 1e-12 R``."""
    return checked_r_min(r_min, lo, hi, min_ratio=MIN_R_MIN_RATIO,
                         fix="give a smaller r_min (lyapcert audit --r-min; default 0.01 x box diameter)")


def select_conditions(requested: Any, prob: Any) -> list[str]:
    """The conditions to search, in :data:`~lyapcert.verify.falsify.conditions.CONDITIONS` order."""
    applicable = [c for c in C.CONDITIONS if (c not in C.NEEDS_FIELD or prob.has_field) and (c != "guard" or prob.guard is not None)]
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
