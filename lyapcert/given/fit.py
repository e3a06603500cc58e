"""``fit_certificate``: a Lyapunov function of a *given* field, aimed at the largest provable
region of attraction, and the proof of its largest sublevel set.

    result = lyapcert.fit_certificate("van_der_pol_mu_1", energy="network")
    result.report.c, result.report.volume      # the proved level, its area with proved bounds

The pipeline (each step argued in its module):

1. the field and its box, checked (:mod:`lyapcert.given.problem`): a ``casadi.Function``, a
   torch callable or a system name of :mod:`lyapcert.given.systems`;
2. samples, uniform and concentrated at the boundary of the simulated region
   (:mod:`lyapcert.given.samples`), and their cost-to-go ``J = int |x|^2 dt`` by RK4
   (:mod:`lyapcert.given.targets`): the Zubov-type target ``T = log(1 + J)``;
3. the two training stages (:mod:`lyapcert.given.training`): the fit of ``T`` with its decay
   law and a decrease hinge, then the shaping of the level set ``{V <= level}`` around the
   region's boundary;
4. :func:`~lyapcert.verify.largest_sublevel` of the float64 copy of the trained ``V`` on the
   box: the level proved, and the area (volume) of ``{V <= c}`` with proved lower and upper
   bounds. Nothing of steps 1-3 is trusted: the verdict is the verifier's alone;
5. ``refine`` counterexample-guided rounds (default 0, see below): 200 000 points of the box are sampled,
   those in the shaped band (``V <= level + 3 margin``) where ``Vdot >= -0.05 |x|^2`` are the
   hard points, the shaping continues ``refine_steps`` steps with a decrease hinge on them
   (:func:`~lyapcert.given.training.refine_stage`), and the new weights are proved again. The
   round is kept only if its proof is better (certified, with a larger proved lower bound of the
   area); otherwise the weights go back. Both proofs are complete, so keeping the better one
   claims nothing more than its own report. Measured on ``van_der_pol_mu_1`` (defaults, one
   run, load ~2): the round did not raise the certified area (13.15; the first decrease failure
   stays at the same point of the level set), so it is off by default.

The result (:class:`~lyapcert.given.result.GivenFit`) holds the float64 energy, the report
(bound to the energy's and the field's hashes), the timings and the options; it saves
atomically and loads with the binding checked.

**Defaults.** ``samples = 60000`` uniform and ``boundary_samples = 40000`` points: 2-D grids of
spacing about 0.01-0.02 on the peers' boxes, the boundary band sampled about ten times more
densely; ``near_samples = 8000`` in the ball of 5% of the box's half-side around the target,
where the decrease hinge is relative to ``|x|^2`` (:func:`~lyapcert.given.training.near_hinge`:
without it the fits of the two-machine system were refuted just outside the proof's ball);
``face_samples = 4000`` on the box's faces, taken as outside, with the inner samples within
``FACE_BAND = 2%`` of the side of a face left out of the shaping (the set must end inside the
box; :func:`~lyapcert.given.samples.on_faces`).
``target = "log"`` fits ``log(1 + J)``; ``"zubov"`` fits ``1 - exp(-alpha J)`` with ``alpha``
estimated so that it is linear in the distance to the region's boundary
(:func:`training_target`): measured on ``van_der_pol_mu_1`` (one run, load ~2) it certified
13.15 against the log target's 13.38, so ``log`` stays the default.
``direction_weight = 0``: the shaping stage's loss turning ``gradV`` towards ``gradJ``
(:func:`~lyapcert.given.training.direction_loss`; ``gradJ`` by central differences of the
simulated ``J``, :func:`~lyapcert.given.samples.target_directions`, ``2 n`` more simulations of
the samples with ``j_inner / 4 <= J < j_clip``) is off by default: measured (one run each, load
~1.5), weight 10 raised Van der Pol mu = 1 from 13.37 to 13.59 and lowered mu = 3 (18.35 to
17.05) and the two-machine system (9.41 to 8.41, its level then set by ``V`` on the box's faces);
weight 1 gave 13.54 / 18.32 / 8.39. ``GivenSystem.fit_options`` holds it for mu = 1.
The shaping band (:func:`shaping_band`) is ``j_inner .. j_clip``, with the margin at most an
eighth of its width.
``j_clip = 25`` clips ``J`` where the target stops mattering (a trajectory that
accrues ``int |x|^2 dt = 25`` has stayed near the boundary for several of its escape times),
``j_inner = 16`` and ``level = 2.8 = log(1 + 15.4)`` place the shaped level between them, with
the margin ``0.03``. ``steps = 8000`` and ``shape_steps = 3000`` of batch 4096 take about 3 min
on one core for the 2 x 30 network (``lyapcert.given`` is for the benchmark-sized run; the
tests pass small budgets). ``dt = 0.01`` (shortened to ``1 / rho(A)`` for a stiff
linearisation) and ``horizon = 40`` s.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Iterator
from typing import Any

import numpy as np
import torch

from ..energies import names as energy_names
from ..errors import InvalidInputError
from ..fingerprint import model_sha256
from ..options import Choice, Integer, Option, Real, Settings, Widths, defaults, seed_option, validate
from ..verify import from_torch, largest_sublevel
from ..verify.core.report_base import SOURCE_HASH_ATTRIBUTE
from .problem import given_problem, system
from .result import GivenFit
from .samples import near_radius, target_directions, training_samples
from .targets import Target, zubov_rate
from .training import PlainNetwork, TrainingData, as_float64, candidate, hard_points, refine_stage, train

#: Inner samples closer to a face than this fraction of the box's side are not pushed below the
#: level (the face samples are pushed above it; a band keeps the two from fighting).
FACE_BAND = 0.02
#: The candidates: the plain network of the peers and every registered family.
ENERGIES = ("network", *energy_names())

#: The options of :func:`fit_certificate`, each declared once (the CLI's flags follow).
FIT_OPTIONS: tuple[Option, ...] = (
    Choice("energy", "network", choices=ENERGIES, help="the candidate V: the plain network or a registered family"),
    Widths("hidden", [30, 30], non_empty=True, help="hidden widths of the plain network (tanh)"),
    Settings("energy_options", {}, help="options of the energy family (energies.options(name))"),
    Integer("samples", 60_000, minimum=16, help="uniform training samples in the box"),
    Integer("boundary_samples", 40_000, minimum=0, help="training samples near the simulated region's boundary"),
    Integer(
        "face_samples",
        4000,
        minimum=0,
        help="training samples on the box's faces, taken as outside (V must exceed the level there)",
    ),
    Integer(
        "near_samples",
        8000,
        minimum=0,
        help="training samples in a small ball around the target, where the decrease hinge is made relative",
    ),
    Real("dt", 0.01, above=0, help="RK4 step of the cost-to-go simulation (shortened for a stiff field)"),
    Real("horizon", 40.0, above=0, help="simulated time of the cost-to-go"),
    Real("j_clip", 25.0, above=0, help="the cost-to-go is clipped here (the points above count as outside)"),
    Real("j_inner", 16.0, above=0, help="points with cost-to-go up to this are shaped below the level"),
    Real(
        "level",
        None,
        above=0,
        optional=True,
        help="the level of V the shaping stage aims at (None: midway between log(1 + j_inner) and log(1 + j_clip))",
    ),
    Real("margin", 0.03, above=0, help="the shaping stage's margin around the level"),
    Choice(
        "target",
        "log",
        choices=("log", "zubov"),
        help="the transform of the cost-to-go fitted: log(1 + J) or Zubov's 1 - exp(-alpha J)",
    ),
    Real(
        "zubov_alpha",
        None,
        above=0,
        optional=True,
        help="alpha of the Zubov target (None: estimated from the samples, so that 1 - exp(-alpha J) is linear in "
        "the distance to the region's boundary)",
    ),
    Real(
        "direction_weight",
        0.0,
        at_least=0,
        help="weight of the shaping stage's loss turning gradV towards gradJ (central differences of the simulated "
        "cost-to-go; 0: off, and no extra simulation)",
    ),
    Integer("steps", 8000, minimum=0, help="Adam steps of the Zubov-type fit"),
    Integer("shape_steps", 3000, minimum=0, help="Adam steps of the level-set shaping"),
    Integer("batch", 4096, minimum=1, help="samples per Adam step"),
    Integer(
        "refine",
        0,
        minimum=0,
        help="counterexample-guided rounds after the first proof (the shaping continued with a decrease hinge on "
        "sampled points of the band where it is weak; the better proof is kept)",
    ),
    Integer("refine_steps", 1000, minimum=0, help="Adam steps of each counterexample-guided round"),
    Real("lr", 3e-3, above=0, help="Adam's learning rate (cosine schedule; the shaping stage uses a third)"),
    Integer("threads", 1, minimum=1, maximum=256, why="cores", help="torch threads during training"),
    seed_option("of the samples and the initial weights"),
    Settings("proof", {}, help="options of largest_sublevel (time_limit, max_boxes, ...)"),
)
DEFAULTS: dict[str, Any] = defaults(FIT_OPTIONS, normalise=False)


def fit_certificate(field: Any, domain: Any = None, r_min: float | None = None, **options: Any) -> GivenFit:
    """Fit ``V`` for the given field on the box and prove its largest sublevel set (module docstring).

    Args:
        field: a ``casadi.Function`` ``R^n -> R^n``, a torch callable of a ``(batch, n)``
            float64 tensor, or a system name of :mod:`lyapcert.given.systems`.
        domain: the box ``(lo, hi)``, holding the equilibrium ``0`` inside (default: the named
            system's; required otherwise).
        r_min: the radius of the ball left out of the proof (default: the named system's
            ``r_min`` where it has one, else largest_sublevel's).

    Options: see :data:`FIT_OPTIONS` (``energy="network"`` or a family name, ``hidden``,
    ``energy_options``, the sample sizes, the simulation's ``dt``/``horizon``/``j_clip``, the
    shaping's ``j_inner``/``level``/``margin``, the training budgets, ``seed``, and ``proof``:
    options of :func:`~lyapcert.verify.largest_sublevel`).

    Returns:
        a :class:`~lyapcert.given.result.GivenFit`.
    """
    opt = validate(FIT_OPTIONS, options, "fit_certificate", normalise=True)
    if opt["j_inner"] >= opt["j_clip"]:
        raise InvalidInputError(
            f"fit_certificate needs j_inner < j_clip (the inner points lie inside the clipped region); got "
            f"j_inner = {opt['j_inner']:g}, j_clip = {opt['j_clip']:g}"
        )
    t0 = time.perf_counter()
    prob = given_problem(field, domain)
    rng = np.random.default_rng(opt["seed"])
    X, F, J, J_faces = training_samples(prob, opt, rng)
    directions = target_directions(prob, opt, X, J) if opt["direction_weight"] > 0 else None
    t_data = time.perf_counter() - t0
    target = training_target(opt, X, J)
    band = shaping_band(opt, J_faces, target)
    data = TrainingData.of(
        X,
        F,
        J,
        opt["j_clip"],
        band["j_inner"],
        near_radius(prob) if opt["near_samples"] else 0.0,
        face_band=(prob.lo, prob.hi, FACE_BAND),
        target=target,
        directions=directions,
    )
    opt_band = {**opt, "margin": band["margin"]}
    with torch_threads(opt["threads"]):
        torch.manual_seed(opt["seed"])
        model = candidate(opt["energy"], prob.dim, opt["hidden"], dict(opt["energy_options"]))
        secs = train(model, data, opt_band, band["level"], opt["seed"])
    if r_min is None and prob.source == "name":
        r_min = system(prob.name).r_min
    t1 = time.perf_counter()
    energy, report = _prove(model, prob, r_min, opt)
    t_proof = time.perf_counter() - t1
    energy, report, t_more = _refine(model, data, prob, r_min, opt_band, band["level"], (energy, report), secs)
    t_proof += t_more
    timings = {"simulation": t_data, **secs, "proof": t_proof, "total": time.perf_counter() - t0}
    return GivenFit(
        energy=energy,
        report=report,
        system=prob.name,
        source=prob.source,
        lo=prob.lo.tolist(),
        hi=prob.hi.tolist(),
        timings=timings,
        options=opt,
        samples={
            "total": len(X),
            "inside": int(np.sum(J < opt["j_clip"])),
            "band": band,
            "directions": 0 if directions is None else int(np.sum(directions[1])),
        },
        field=prob.field_casadi,
    )


@contextlib.contextmanager
def torch_threads(n: int) -> Iterator[None]:
    """torch's intra-op threads set to ``n`` while the block runs."""
    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def _prove(model: torch.nn.Module, prob: Any, r_min: float | None, opt: dict[str, Any]) -> tuple[Any, Any]:
    """The float64 copy of ``model`` and the proof of its largest sublevel set."""
    energy = as_float64(model)
    V = verifier_energy(energy, prob.lo, prob.hi)
    return energy, largest_sublevel(V, prob.field_casadi, prob.domain, r_min=r_min, **dict(opt["proof"]))


def _refine(
    model: torch.nn.Module,
    data: TrainingData,
    prob: Any,
    r_min: float | None,
    opt: dict[str, Any],
    level: float,
    proved: tuple[Any, Any],
    secs: dict[str, float],
) -> tuple[Any, Any, float]:
    """The counterexample-guided rounds (option ``refine``): sample the band for weak decrease
    (:func:`~lyapcert.given.training.hard_points`), continue the shaping with a hinge there
    (:func:`~lyapcert.given.training.refine_stage`), prove again, and keep the round only if it
    proves more (:func:`_better`; else the weights go back and the rounds stop). Returns the
    energy and report kept and the seconds of the extra proofs (``secs`` gets the training's)."""
    energy, report = proved
    t_proof = 0.0
    for r in range(opt["refine"]):
        t0 = time.perf_counter()
        saved = {k: v.clone() for k, v in model.state_dict().items()}
        hard = hard_points(model, prob.lo, prob.hi, prob.field_np, level, opt["margin"], 200_000, opt["seed"] + r)
        if not len(hard[0]):
            break
        with torch_threads(opt["threads"]):
            refine_stage(model, data, hard, opt, level)
        secs[f"refine {r + 1}"] = time.perf_counter() - t0
        t1 = time.perf_counter()
        energy2, report2 = _prove(model, prob, r_min, opt)
        t_proof += time.perf_counter() - t1
        if not _better(report2, report):
            model.load_state_dict(saved)
            break
        energy, report = energy2, report2
    return energy, report, t_proof


def _better(new: Any, old: Any) -> bool:
    """Whether the report ``new`` proves more than ``old``: certified where ``old`` is not, or a
    larger proved lower bound of the volume."""
    if not new.certified:
        return False
    return not old.certified or float(new.volume["lower"]) > float(old.volume["lower"])


def training_target(opt: dict[str, Any], X: np.ndarray, J: np.ndarray) -> Target:
    """The :class:`~lyapcert.given.targets.Target` of the options: ``log``, or ``zubov`` with
    ``zubov_alpha`` or the rate estimated from the samples between ``j_inner / 2`` and ``j_clip``
    (:func:`~lyapcert.given.targets.zubov_rate`; ``1 / j_clip`` when it cannot be estimated,
    e.g. a region holding the whole box)."""
    if opt["target"] == "log":
        return Target("log")
    alpha = opt["zubov_alpha"]
    if alpha is None:
        alpha = zubov_rate(X, J, 0.5 * float(opt["j_inner"]), float(opt["j_clip"])) or 1.0 / float(opt["j_clip"])
    return Target("zubov", float(alpha))


def shaping_band(opt: dict[str, Any], J_faces: np.ndarray, target: Target | None = None) -> dict[str, Any]:
    """The band the shaping stage places the level in: ``{"j_inner", "j_outer", "level",
    "margin", "faces_in_region", "target", "alpha"}``.

    The inner points are ``J <= j_inner``, the outer ones ``J >= j_outer = j_clip``. The level is
    ``level``, or midway in the target's units between ``j_inner`` and ``j_outer``; the margin is
    ``margin``, at most an eighth of the band's width in those units (so that a band at a small
    ``J``, or the Zubov target's narrow one, still has room). ``faces_in_region``: the fraction
    of the face samples whose cost-to-go is finite (1 when the region holds the whole box, as
    for ``poly_1`` and ``hi_ord_4``).

    A band moved below the faces' least ``J`` when every face sample converges was tried and
    dropped: on ``poly_1`` the least ``J`` on the faces is 1.17, and ``{J <= 1.17}`` holds only
    6.8 of the box's 216 (``|x|^2`` certifies 85.6), so the network's certified volume fell from
    41.7 to 13.2 (docs/verification/fit-certificate.md)."""
    target = Target("log") if target is None else target
    j_inner, j_outer = float(opt["j_inner"]), float(opt["j_clip"])
    lo, hi = float(target.value(j_inner)), float(target.value(j_outer))
    level = float(opt["level"]) if opt["level"] is not None else 0.5 * (lo + hi)
    margin = min(float(opt["margin"]), (hi - lo) / 8)
    faces = float(np.mean(np.isfinite(J_faces))) if J_faces.size else float("nan")
    return {
        "j_inner": j_inner,
        "j_outer": j_outer,
        "level": level,
        "margin": margin,
        "faces_in_region": faces,
        "target": target.kind,
        "alpha": target.alpha,
    }


def verifier_energy(energy: torch.nn.Module, lo: np.ndarray, hi: np.ndarray) -> Any:
    """What the verifier is given: a family energy as it is, the plain network through
    :func:`~lyapcert.verify.from_torch` (checked on the box), tagged with the network's hash
    so that the report is bound to its weights."""
    if not isinstance(energy, PlainNetwork):
        return energy
    fn = from_torch(energy, energy.dim, name="V", check_box=(lo, hi), check_points=2000)
    setattr(fn, SOURCE_HASH_ATTRIBUTE, (model_sha256(energy), "the network's weights and configuration"))
    return fn
