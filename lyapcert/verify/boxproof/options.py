"""The options of :func:`lyapcert.verify.certify`: their declarations, defaults and check (see
the ``certify`` docstring for what each one does)."""

from __future__ import annotations

from typing import Any

from ...options import Choice, Flag, Integer, Option, Real, defaults, seed_option, validate
from ..core.branching import SPLIT_RULES
from ..core.eq9 import ROUTE_OPTION, TANGENT_OPTION

#: ``memory_limit``'s default (MB): the leaves and the queue of boxes certify may hold
#: (:func:`~lyapcert.verify.core.boxes.held_bytes`), about 5 million boxes in 8-D.
MEMORY_LIMIT_MB = 2048
SPLITS = SPLIT_RULES
_TRISTATE = (True, False, "auto")
#: The options of :func:`~lyapcert.verify.certify`, each declared once (:mod:`lyapcert.options`; ``r_min``, a
#: parameter of its own, is :data:`~lyapcert.verify.core.excluded_ball.R_MIN`).
CERTIFY_OPTIONS: tuple[Option, ...] = (
    Integer(
        "max_boxes",
        None,
        minimum=1,
        optional=True,
        help="box evaluations before the remaining boxes are left undecided (None: no count, time and memory decide)",
    ),
    Integer("max_depth", 60, minimum=0, help="bisections of one box before it is left undecided"),
    Real("time_limit", 120.0, above=0, help="wall-time budget in seconds (checked between batches)"),
    Integer(
        "memory_limit",
        MEMORY_LIMIT_MB,
        minimum=1,
        help="megabytes the boxes held (leaves and queue) may take before the rest are left undecided",
    ),
    Integer("samples_per_box", 3, minimum=0, help="points re-checked in an unproved box (its centre plus random ones)"),
    seed_option(),
    Integer("batch", 1024, minimum=1, help="boxes evaluated together (one vectorised interval pass)"),
    ROUTE_OPTION,
    Choice("mean_value", "auto", choices=_TRISTATE, help="also use the centred form (auto: not affine)"),
    Choice(
        "affine",
        "auto",
        choices=_TRISTATE,
        help="propagate first-order affine forms besides the intervals (auto: unless the structural bound is used)",
    ),
    Integer(
        "initial_boxes",
        256,
        minimum=1,
        maximum=10**6,
        why="memory",
        help="the domain is first cut into a uniform grid of about this many boxes",
    ),
    Flag(
        "smooth_softplus", True, help="bound V with its softplus terms written as log1p(exp(z)) (a smooth derivative)"
    ),
    Choice(
        "split",
        "widest",
        choices=SPLITS,
        names=True,
        help="bisect the widest side, in absolute units or relative to the domain's sides",
    ),
    Integer("max_report", 20, minimum=0, help="open boxes and counterexamples listed in the report (all are counted)"),
    Flag("keep_leaves", True, help="keep every leaf box in the report (for plots and JSON)"),
    Flag(
        "structural_grad_bound",
        True,
        help="on the Eq. 9 route, also try the energy's own lower bound of |gradV| (and its guard ratio)",
    ),
    Choice(
        "directional",
        "auto",
        choices=_TRISTATE,
        help="on the Eq. 9 route, also bound |gradV| below by the derivative along gradV at the box's centre "
        "(auto: on)",
    ),
    TANGENT_OPTION,
    Choice(
        "second_order",
        "auto",
        choices=_TRISTATE,
        help="also use the second-order form where first-order bounds leave boxes open "
        "(auto: ill-conditioned quadratics)",
    ),
    Flag(
        "critical_points",
        True,
        help="where boxes stay open, look for zeros of gradV near them and prove them (Krawczyk): each refutes "
        "Vdot < 0",
    ),
    Flag(
        "global_route",
        True,
        help="for lyapcert's projected field on the certified energy, certify by a proved global certificate "
        "when certify_global proves one (False: the box engine alone decides)",
    ),
)
DEFAULTS: dict[str, Any] = defaults(CERTIFY_OPTIONS, normalise=False)


def check_options(opt: dict[str, Any]) -> dict[str, Any]:
    """certify's options resolved by their declarations, :data:`CERTIFY_OPTIONS`."""
    return validate(CERTIFY_OPTIONS, opt, "certify")
