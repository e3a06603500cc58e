"""``certify_global(model)``: prove a projected field globally asymptotically stable on ``R^n``.

For lyapcert's projected field (Eq. 5, :class:`~lyapcert.dynamics.StableDynamics`) with the
relative guard ``G = gamma V^2 / |x|^2``, Eq. 9 gives ``Vdot = a - ReLU(a + rho) <= -rho``
wherever ``|gradV|^2 >= G``. So the field is globally asymptotically stable (Lyapunov's
theorem with a C1, positive-definite, radially unbounded ``V`` and ``Vdot < 0`` off the
target) once these *obligations* hold, each about the energy alone except the first two:

1. ``binding`` -- the field is lyapcert's Eq. 5 as its class defines it (no override, hook or
   non-finite weight) and the model as called equals its CasADi twin on samples spread over
   ``|x|`` from ``1e-6`` to ``1e6`` (:mod:`lyapcert.verify.core.binding`);
2. ``guard`` -- the field uses the relative guard (the absolute one lapses at the target) and
   ``rho`` is positive definite, with ``rho_scale`` above float64 rounding (the field's options
   are read through their checked accessors: an unknown ``guard_mode`` or a ``gamma`` outside
   ``(0, 1]`` is an error, never read as another mode);
2b. ``equilibrium`` -- ``f(0) = 0`` and ``f`` continuous at the target
   (:mod:`lyapcert.verify.core.equilibrium`): no bound away from the target says so;
2c. ``smoothness`` -- ``V`` is C1 away from the target, as the energy's own claim derived from its
   options says (``V.smoothness``; REF with ``activation="relu"`` is only C0 and is refuted:
   its ``gradV``, hence the field, jumps); proved only for a registered family;
0. ``conversion`` (only for a function made by ``from_torch`` / ``from_onnx``) -- re-checked
   against its source on cubes ``[-r, r]^n`` from ``rho0`` to ``rho_inf`` before anything else
   (a mismatch is a refusal naming the point); always *open*, since samples on boxes say
   nothing of ``R^n``: a converted function is never proved globally;
3. ``positive_definite`` -- ``V(0) = 0 < V(x)`` for ``x != 0``;
4. ``radially_unbounded`` -- ``V(x) -> inf`` as ``|x| -> inf``;
5. ``guard_inactive`` -- ``|gradV(x)| |x| >= sqrt(gamma) V(x)`` for every ``x != 0``;
6. ``decrease`` -- from 3 and 5 by Eq. 9: ``Vdot <= -rho < 0`` for every ``x != 0``.

3 and 4 hold by construction for the exact registered families (each declares them, and
the shared property tests check them over random weights); 5 is discharged per family by
:mod:`lyapcert.verify.globally.families`. For any other energy (a subclass, a user energy, the
paper-faithful REF) obligations 3 and 5 go to the compactified branch and bound of
:mod:`lyapcert.verify.globally.search`, whose ends (``|x|_inf < rho_0``, ``> rho_inf``) stay
open: such a model is at best *undecided*, never proved. A field that is not lyapcert's
projected one gets the same search for ``decrease`` directly.

The verdict is ``"globally asymptotically stable (proved)"`` only when every obligation is
proved; otherwise ``"not proved: ..."`` names the first refuted or open one.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from ...dynamics import StableDynamics
from ...energies import at_least
from ...errors import InvalidInputError
from ...options import Integer, Option, Real, seed_option, validate
from ..core.binding import twin_mismatch
from ..core.equilibrium import STATEMENT as EQUILIBRIUM_STATEMENT
from ..core.equilibrium import equilibrium
from ..core.preconditions import (
    RHO_SCALE_MIN,
    converted,
    projected_field_check,
    recheck_conversions,
    refuse_nonfinite_weights,
    smoothness_of,
)
from ..core.problem import Problem
from ..core.report_base import Record, Report, binding, numbers, record, records
from .falsifier import falsify_global, log_radius_points
from .families import PROPERTY_TESTS, exact_family, prove_guard_inactive
from .search import search

VERDICT_GLOBAL = "globally asymptotically stable (proved)"

#: The keyword options of :func:`certify_global`, each declared once (:mod:`lyapcert.options`;
#: the signature repeats the defaults for the reader, and a test holds them equal).
GLOBAL_OPTIONS: tuple[Option, ...] = (
    Real("rho0", 1e-6, above=0, help="inner radius of the annulus rho0 <= |x|_inf <= rho_inf of the general search"),
    Real("rho_inf", 1e6, above=0, help="outer radius of that annulus (> rho0)"),
    Real("time_limit", 30.0, above=0, help="time budget of that search, in seconds"),
    Integer("max_cells", 200_000, minimum=1, help="cell budget of that search"),
    seed_option("of the samples"),
    Integer(
        "binding_samples",
        2048,
        minimum=1,
        maximum=10**7,
        why="memory",
        help="points at which the model is held equal to its twin",
    ),
    Integer(
        "falsifier_samples",
        20_000,
        minimum=0,
        maximum=10**7,
        why="memory",
        help="points of the global falsifier (0: no falsifier)",
    ),
)


@record
class Obligation(Record):
    """One obligation of the global proof: its statement, ``status`` (``proved``, ``refuted``,
    ``open``), how it was discharged and the evidence (numbers, boxes, counterexamples)."""

    name: str
    statement: str
    status: str
    method: str
    evidence: str = ""


@record
class GlobalCertificate(Report):
    """The result of :func:`certify_global`."""

    FORMAT = "lyapcert-global-certificate/1"
    FILE_STEM = "global_certificate"
    TITLE = "lyapcert global certificate (R^n)"
    JSON_INDENT = 1

    verdict: str = ""
    proved: bool = False
    dim: int = 0
    gamma: float = 0.0
    obligations: list[Obligation] = records(Obligation, default_factory=list)
    falsifier: dict[str, Any] = numbers(default_factory=dict)

    def obligation(self, name: str) -> Obligation:
        return next(o for o in self.obligations if o.name == name)

    def text_body(self) -> list[str]:
        lines = [f"guard: G = gamma V^2 / |x|^2, gamma = {self.gamma:g}", "obligations:"]
        for o in self.obligations:
            lines.append(f"  [{o.status:>7}] {o.name}: {o.statement}")
            lines.append(f"            how: {o.method}")
            if o.evidence:
                lines.append(f"            evidence: {o.evidence}")
        return lines

    def plot(self, ax: Any = None, demos: Any = None) -> Any:
        """The obligations as coloured bars (no state-space figure: ``demos`` changes nothing)."""
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots(figsize=(6, 0.5 + 0.4 * len(self.obligations)))
        colours = {"proved": "#2ca02c", "refuted": "#d62728", "open": "#ff7f0e"}
        for i, o in enumerate(self.obligations):
            ax.barh(i, 1, color=colours.get(o.status, "grey"))
            ax.text(0.02, i, f"{o.name}: {o.status}", va="center")
        ax.set_yticks([])
        ax.set_xticks([])
        ax.set_title(self.verdict)
        return ax


def certify_global(
    model: Any,
    *,
    rho0: float = 1e-6,
    rho_inf: float = 1e6,
    time_limit: float = 30.0,
    max_cells: int = 200_000,
    seed: int = 0,
    binding_samples: int = 2048,
    falsifier_samples: int = 20_000,
) -> GlobalCertificate:
    """Prove ``model`` (a StableDynamics, a FittedModel, or a ``(energy, field)`` pair with a
    field that is not projected) globally asymptotically stable; see the module docstring.

    Args:
        rho0: the inner radius of the annulus ``rho0 <= |x|_inf <= rho_inf`` (model
            coordinates) searched by the compactified branch and bound when no family proof
            applies.
        rho_inf: the outer radius of that annulus.
        time_limit: time budget of that search, in seconds.
        max_cells: cell budget of that search.
        seed: of the samples.
        binding_samples: points at which the model is held equal to its twin.
        falsifier_samples: points of the global falsifier (:func:`~lyapcert.verify.
            global_falsifier.falsify_global`), ``|x|`` log-uniform over ``[rho0^2, rho_inf^2]``
            (near the target and far beyond the annulus), refined by IPOPT; whatever the proofs
            say, a float64 violation refutes its obligation (0: no falsifier).
    """
    t_start = time.perf_counter()
    settings = {"rho0": rho0, "rho_inf": rho_inf, "time_limit": time_limit, "max_cells": max_cells, "seed": seed}
    validate(
        GLOBAL_OPTIONS,
        {**settings, "binding_samples": binding_samples, "falsifier_samples": falsifier_samples},
        "certify_global",
    )
    energy, field = _split(model)
    if not (0 < rho0 < rho_inf < math.inf):
        raise InvalidInputError(f"need 0 < rho0 < rho_inf < inf, got rho0 = {rho0!r}, rho_inf = {rho_inf!r}")
    prob = Problem(energy, field)
    refuse_nonfinite_weights(prob)
    projected, why = projected_field_check(prob)
    guard = prob.guard if projected else None  # projected: the field has a guard (projected_field_check)
    gamma = guard.value if guard is not None and guard.mode == "relative" else 0.0  # Guard: a checked mode
    rng = np.random.default_rng(seed)
    eq = equilibrium(prob, projected)
    obligations = _conversion(prob, rho0, rho_inf) + [
        _binding(prob, rng, binding_samples, rho0, rho_inf, projected),
        _guard_obligation(prob, projected, why),
        Obligation("equilibrium", EQUILIBRIUM_STATEMENT, eq.status, eq.method, eq.evidence),
        _smoothness(prob),
    ]
    obligations += _energy_obligations(prob, projected, gamma, rho0, rho_inf, time_limit, max_cells, seed)
    found = None
    if falsifier_samples > 0:
        found = falsify_global(
            prob, gamma, projected, samples=falsifier_samples, r_lo=rho0 * rho0, r_hi=rho_inf * rho_inf, seed=seed
        )
        _refute_where_falsified(obligations, found)
    _derive_decrease(obligations)
    verdict = _verdict(obligations)
    return GlobalCertificate(
        energy=prob.energy_description,
        field=prob.field_description,
        seconds=time.perf_counter() - t_start,
        timings={},
        **binding(prob.energy, prob.field),
        settings=settings,
        notes=[] if projected else [f"Eq. 9 does not apply: {why}"],
        verdict=verdict,
        proved=verdict == VERDICT_GLOBAL,
        dim=prob.n,
        gamma=gamma,
        obligations=obligations,
        falsifier={} if found is None else found.as_dict(),
    )


def _split(model: Any) -> tuple[Any, Any]:
    if isinstance(model, tuple) and len(model) == 2:
        return model
    if hasattr(model, "model") and hasattr(model, "demos"):
        model = model.model
    if isinstance(model, StableDynamics):
        return model.energy, model
    raise InvalidInputError(
        f"certify_global needs a StableDynamics, a FittedModel or an (energy, field) pair, got {type(model).__name__}"
    )


def _binding(
    prob: Problem, rng: np.random.Generator, m: int, rho0: float, rho_inf: float, projected: bool
) -> Obligation:
    X = log_radius_points(rng, prob.n, m, rho0, rho_inf)
    bad = twin_mismatch(prob, X, eq5=projected)
    statement = "the model as called equals its CasADi twin (V, gradV, f), weights finite"
    if bad is not None:
        return Obligation("binding", statement, "refuted", "float64 comparison on samples", bad.describe())
    return Obligation(
        "binding",
        statement,
        "proved",
        f"compared at {X.shape[0]} points, |x| log-uniform in [{rho0:g}, {rho_inf:g}]",
        "by samples: a mismatch on a set the samples miss is not seen",
    )


def _conversion(prob: Problem, rho0: float, rho_inf: float, boxes: int = 7, points: int = 256) -> list[Obligation]:
    """A converted energy or field (from_torch / from_onnx) re-checked against its source on the
    cubes ``[-r, r]^n``, ``r`` geometric from ``rho0`` to ``rho_inf`` (a mismatch is a refusal);
    the obligation stays open: samples on boxes say nothing of the rest of ``R^n``."""
    if not converted(prob):
        return []
    n = prob.n
    for k, r in enumerate(np.geomspace(rho0, rho_inf, boxes)):
        recheck_conversions(prob, -r * np.ones(n), r * np.ones(n), "certify_global", points=points, seed=k)
    what = " and ".join(w for w, _ in converted(prob))
    return [
        Obligation(
            "conversion",
            "the converted functions compute what their sources compute, on R^n",
            "open",
            f"the converted {what} re-checked against the source at {points} points in each cube [-r, r]^n, "
            f"r = {rho0:g} .. {rho_inf:g} ({boxes} cubes): all agree",
            "a sample on boxes, not R^n: the converter's op-by-op reading is the argument, and no global "
            "proof rests on it",
        )
    ]


def _smoothness(prob: Problem) -> Obligation:
    """``V`` in C1 away from the target, as the energy itself claims it (derived from its options)."""
    s, said = smoothness_of(prob.energy)
    statement = "V is C1 away from the target (Lyapunov's theorem; Eq. 5's field contains gradV)"
    if prob.torch_field and prob.field.energy is not prob.energy:  # Eq. 5 on another energy: its gradient is in f
        fs, fsaid = smoothness_of(prob.field.energy)
        if fs is not None and not at_least(fs, "C1"):
            return Obligation(
                "smoothness",
                statement,
                "refuted",
                "the field's own energy",
                f"the field projects onto an energy that is only {fs} ({fsaid}), so the field jumps",
            )
    if s is None:
        return Obligation("smoothness", statement, "open", "no claim", said)
    if at_least(s, "C1"):
        if exact_family(prob.energy) is None:  # a subclass or a user's family: its own word, not checked here
            return Obligation(
                "smoothness", statement, "open", "the class's declaration, not a registered family's", said
            )
        return Obligation(
            "smoothness", statement, "proved", f"by construction of the family; checked by {PROPERTY_TESTS}", said
        )
    return Obligation(
        "smoothness",
        statement,
        "refuted",
        "by construction of the family",
        f"{said}: gradV jumps, so does the projected field; refit with a smooth activation (e.g. 'tanh')",
    )


def _guard_obligation(prob: Problem, projected: bool, why: str) -> Obligation:
    statement = "Eq. 5 with the relative guard and rho positive definite (Eq. 9 applies)"
    if not projected:
        return Obligation("guard", statement, "open", "not lyapcert's projected field", why)
    f, guard = prob.field, prob.guard
    assert guard is not None  # projected: the field has a guard (projected_field_check)
    if guard.mode == "absolute":  # Guard checks its mode: "relative" or "absolute", nothing else
        return Obligation(
            "guard",
            statement,
            "refuted",
            "the absolute guard max(|gradV|^2, guard) lapses where |gradV|^2 < guard, always around the target",
            f"guard_mode = {guard.mode!r}; refit with guard_mode='relative'",
        )
    return Obligation(
        "guard",
        statement,
        "proved",
        "by construction of StableDynamics (Eq. 5, Eq. 9)",
        f"gamma = {f.gamma:g}, rho = {f.rho_scale:g} {'V' if f.rho_mode == 'energy' else '|x|^2'}, "
        f"rho_scale >= {RHO_SCALE_MIN:g}",
    )


def _energy_obligations(
    prob: Problem,
    projected: bool,
    gamma: float,
    rho0: float,
    rho_inf: float,
    time_limit: float,
    max_cells: int,
    seed: int,
) -> list[Obligation]:
    family = exact_family(prob.energy) if prob.torch_energy else None
    pd_stmt, ru_stmt = "V(0) = 0 < V(x) for x != 0", "V(x) -> inf as |x| -> inf"
    g_stmt = f"|gradV| |x| >= sqrt(gamma) V for x != 0 (gamma = {gamma:g})"
    out: list[Obligation] = []
    family_guard = (
        prove_guard_inactive(prob.energy, math.sqrt(gamma), time_limit) if family and projected and gamma > 0 else None
    )
    issues = prob.energy.float64_construction_issues() if family is not None else []
    if family is not None:  # by construction, if the float64 weights keep what the construction gives
        how = f"by construction: {family.__name__} declares it; checked by {PROPERTY_TESTS}"
        status, how = ("open", how + ", but not in these float64 weights") if issues else ("proved", how)
        out += [
            Obligation("positive_definite", pd_stmt, status, how, "; ".join(issues)),
            Obligation("radially_unbounded", ru_stmt, status, how, "; ".join(issues)),
        ]
    guard_by_family = family_guard is not None and family_guard.status == "proved"
    conditions = [] if family else ["positivity"]
    conditions += (["guard"] if not guard_by_family else []) if projected else ["decrease"]
    found = None
    if conditions and (gamma > 0 or not projected):
        found = search(prob, conditions, gamma, rho0, rho_inf, time_limit=time_limit, max_cells=max_cells, seed=seed)
    ends = f"the ends |x|_inf < {rho0:g} and > {rho_inf:g} are not covered by a general search"
    if family is None:
        out.append(_from_search("positive_definite", pd_stmt, found, "positivity", ends))
        out.append(
            Obligation("radially_unbounded", ru_stmt, "open", "no family proof", "intervals cannot bound V at infinity")
        )
    if projected:
        if guard_by_family:
            assert family_guard is not None  # guard_by_family: it was proved
            out.append(Obligation("guard_inactive", g_stmt, "proved", family_guard.method, family_guard.evidence))
        elif gamma > 0:
            extra = "" if family_guard is None else f"family bound: {family_guard.evidence}; "
            out.append(_from_search("guard_inactive", g_stmt, found, "guard", extra + ends))
        else:
            out.append(Obligation("guard_inactive", g_stmt, "open", "no relative guard", ""))
        out.append(Obligation("decrease", "Vdot <= -rho < 0 for x != 0", "open", EQ9_DECREASE))
        _derive_decrease(out)
    else:
        out.append(_from_search("decrease", "Vdot < 0 for x != 0", found, "decrease", ends))
    return out


EQ9_DECREASE = "Eq. 9 from positive_definite and guard_inactive (real arithmetic; float64 margin as in certify)"


def _refute_where_falsified(obligations: list[Obligation], found: Any) -> None:
    """Whatever the proofs say, an obligation the global falsifier ``found`` violated in float64
    is refuted, its line leading the evidence."""
    for o in obligations:
        line = found.describe(o.name)
        if line:
            o.status, o.evidence = "refuted", line + ("; " + o.evidence if o.evidence else "")


def _derive_decrease(obligations: list[Obligation]) -> None:
    """On the Eq. 9 route, ``decrease`` holds exactly when ``positive_definite`` and
    ``guard_inactive`` do; a float64 counterexample of its own refutes it whatever they say."""
    dec = next((o for o in obligations if o.name == "decrease"), None)
    if dec is None or dec.method != EQ9_DECREASE or dec.evidence.startswith("falsified"):
        return
    deps = [o.status for o in obligations if o.name in ("positive_definite", "guard_inactive")]
    dec.status = "proved" if all(s == "proved" for s in deps) else ("refuted" if "refuted" in deps else "open")


def _from_search(name: str, statement: str, found: Any, condition: str, ends: str) -> Obligation:
    if found is None:
        return Obligation(name, statement, "open", "not searched", ends)
    status = found.status[condition]
    cx = [c for c in found.counterexamples if c["condition"] == condition]
    evidence = f"{found.cells} cells, {found.samples} samples in {found.seconds:.2f} s"
    if cx:
        evidence += f"; counterexample at x = {np.array2string(np.array(cx[0]['point']), precision=6)}"
    elif found.open_cells:
        c = found.open_cells[0]
        evidence += (
            f"; open cells, e.g. |x|_inf in [{c['rho_inf_norm'][0]:.3g}, {c['rho_inf_norm'][1]:.3g}] "
            f"on face {c['face']} ({c['reason']})"
        )
    if status == "proved":
        status = "open"  # the annulus is proved, but the ends are not
        evidence += f"; proved on the annulus; {ends}"
    return Obligation(
        name,
        statement,
        status,
        f"compactified branch and bound on {found.rho0:g} <= |x|_inf <= {found.rho_inf:g}",
        evidence,
    )


def _verdict(obligations: list[Obligation]) -> str:
    for status in ("refuted", "open"):
        bad = [o for o in obligations if o.status == status]
        if bad:
            return f"not proved: {bad[0].name} {status} ({bad[0].evidence or bad[0].method})"
    return VERDICT_GLOBAL
