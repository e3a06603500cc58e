"""The given systems: the peers' own benchmark fields, by name, with what is known about them.

``get(name)`` returns a :class:`GivenSystem`: the field ``x' = f(x)`` three times from one
definition (a ``casadi.Function`` for the verifiers, a numpy function on ``(N, n)`` batches for
simulation, a torch function for training), its domain (the box the peers verify in), its
equilibrium (the origin, checked: ``f(0) = 0`` exactly in float64), the linearisation ``A`` and
the quadratic ``V = x^T P x`` of ``A^T P + P A = -I``, and the known facts (:class:`Known`): the
true region's area inside the domain with how it was computed, analytic largest sublevel
levels where they exist, and the peers' published figures (:class:`PeerFigure`), labelled as
theirs with their hardware.

The equations are those of ``/work/shared/benchmarks/peer-systems.md`` (LyZNet's reproduction
systems and fossil's ``poly_1`` and ``hi_ord_4``); ``tests/given/test_systems.py`` checks every
twin against a formula written out again there, independently of this file.

Names: ``van_der_pol_mu_1``, ``van_der_pol_mu_3``, ``two_machine``, ``poly_1``, ``hi_ord_4``
(:data:`NAMES`); ``get`` also accepts ``-`` for ``_`` and any case.
"""

from __future__ import annotations

import math
import types
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from ..errors import InvalidInputError, UnknownNameError

#: ``f`` written once over a namespace ``m`` (numpy, torch or casadi) and the state's components
#: ``x`` (a sequence of columns, or of SX scalars): the list of the components of ``f``.
Rhs = Callable[[Sequence[Any], Any], list[Any]]


@dataclass(frozen=True)
class PeerFigure:
    """One published figure of a peer tool on a system (theirs: their machine, their verifier).

    Attributes:
        tool: the tool and its certificate (e.g. ``"LyZNet: 2 x 30 tanh V, Zubov PDE, CROWN"``).
        area: the certified area (volume) they report; ``None`` when they report none.
        area_error: its stated uncertainty (``None``: none stated).
        level: their verified level, in their ``V``'s scale (not comparable across certificates).
        seconds: their wall time in all (``None``: not stated).
        hardware: their machine, as they state it (``"not stated"`` when they do not).
        note: how the area was measured, and their release gate.
    """

    tool: str
    area: float | None
    area_error: float | None
    level: float | None
    seconds: float | None
    hardware: str
    note: str


@dataclass(frozen=True)
class Known:
    """What is known about a system, and how.

    Attributes:
        true_area: area (volume) of the region of attraction inside the domain; ``None`` when
            not computed (3-D and 4-D: see ``note``).
        true_area_error: its stated error (a bound on the error of the method used).
        true_area_method: how ``true_area`` was computed (:mod:`lyapcert.given.truth`).
        sublevel: analytic largest levels of named energies in the domain (``{"x^T x": 7.46}``).
        sublevel_method: how each analytic level follows (the argument, in words).
        peers: the published figures, theirs.
        note: anything else a reader needs.
    """

    true_area: float | None = None
    true_area_error: float | None = None
    true_area_method: str = ""
    sublevel: dict[str, float] = field(default_factory=dict)
    sublevel_method: dict[str, str] = field(default_factory=dict)
    peers: tuple[PeerFigure, ...] = ()
    note: str = ""


@dataclass(frozen=True)
class GivenSystem:
    """A given field ``x' = f(x)`` with its domain, equilibrium and known facts (module docstring).

    Attributes:
        name: the registry name; title: a line for tables.
        dim: the state dimension; lo, hi: the domain box (the peers' verification domain).
        equation: ``f`` in words, as in peer-systems.md.
        rhs: ``f`` written once (:data:`Rhs`); use the twins below.
        known: :class:`Known`.
        stiff: explicit integrators need steps far below the time scale of interest
            (:mod:`lyapcert.given.truth` integrates such a system implicitly).
        settle_radius: a trajectory within this distance of the origin counts as converged in
            :mod:`lyapcert.given.truth`: a ball far inside a region known to be attracted (the
            linearisation's; ``poly_1``: the analytic ``|x|^2 < 7.46``, see its note).
        escape: ``(X) -> bool array``: states proved outside the region of attraction (a
            trajectory reaching one never converges; the argument is in the system's note);
            ``None``: no such set is used.
        quadratic: ``"lyapunov"``: :meth:`quadratic_energy` is ``x^T P x`` with ``A^T P + P A =
            -I``; ``"identity"``: ``x^T x`` (``poly_1``, whose linearisation has the eigenvalue
            0, so that the Lyapunov equation has no positive definite solution).
        r_min: the ball the proofs leave out (``None``: largest_sublevel's default, 1% of the
            box's diameter). ``hi_ord_4``: ``1e-3``, since its Lyapunov quadratic has
            ``cond(P) ~ 1.8e5``: the default ball's ``max V`` (0.39) exceeds ``min V`` on the box's
            faces (0.08), so no sublevel set could hold it. A smaller ball is a stronger statement.
        fit_options: options of :func:`~lyapcert.fit_certificate` measured better than its
            defaults for the plain network on this system; ``benchmarks/bench_given_systems.py``
            passes them to the network's row (and records them there; a ``proof`` entry joins the
            benchmark's proof options); ``fit_certificate`` itself does not read them, so a
            system's name gives the same defaults as any other field.
    """

    name: str
    title: str
    dim: int
    lo: tuple[float, ...]
    hi: tuple[float, ...]
    equation: str
    rhs: Rhs = field(repr=False)
    known: Known = field(repr=False)
    stiff: bool = False
    settle_radius: float = 1e-3
    escape: Callable[[np.ndarray], np.ndarray] | None = field(default=None, repr=False)
    quadratic: str = "lyapunov"
    r_min: float | None = None
    fit_options: dict[str, Any] = field(default_factory=dict)

    @property
    def domain(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """The box ``(lo, hi)``."""
        return self.lo, self.hi

    @property
    def equilibrium(self) -> np.ndarray:
        """The equilibrium studied: the origin (``f(0) = 0``, checked by the tests)."""
        return np.zeros(self.dim)

    @property
    def box_volume(self) -> float:
        return float(np.prod(np.subtract(self.hi, self.lo)))

    @cached_property
    def field_casadi(self) -> Any:
        """``f`` as a ``casadi.Function`` ``x -> f(x)`` (SX, dense; what the verifiers take)."""
        import casadi as ca

        x = ca.SX.sym("x", self.dim)
        comps = self.rhs([x[i] for i in range(self.dim)], _casadi_math(ca))
        return ca.Function(self.name, [x], [ca.vertcat(*comps)], ["x"], ["f"])

    def field_numpy(self, X: np.ndarray) -> np.ndarray:
        """``f`` on a batch ``X`` of shape ``(N, dim)`` (float64); returns ``(N, dim)``."""
        X = np.asarray(X, dtype=float)
        comps = self.rhs([X[:, i] for i in range(self.dim)], np)
        return np.stack([np.broadcast_to(c, X.shape[:1]) for c in comps], -1)

    def field_torch(self, x: Any) -> Any:
        """``f`` on a torch batch ``x`` of shape ``(N, dim)`` (differentiable; its dtype kept)."""
        import torch

        comps = self.rhs([x[:, i] for i in range(self.dim)], torch)
        return torch.stack([c.expand(x.shape[0]) if c.dim() == 0 else c for c in comps], -1)

    @cached_property
    def jacobian_casadi(self) -> Any:
        """``df/dx`` as a ``casadi.Function`` (CasADi's exact derivative)."""
        import casadi as ca

        s = ca.SX.sym("x", self.dim)
        return ca.Function("J", [s], [ca.jacobian(self.field_casadi(s), s)])

    def jacobian_numpy(self, x: np.ndarray) -> np.ndarray:
        """``df/dx`` at one point ``x`` (float64)."""
        return np.array(self.jacobian_casadi(np.asarray(x, dtype=float)), dtype=float)

    def linearisation(self) -> np.ndarray:
        """``A = df/dx(0)``."""
        return self.jacobian_numpy(self.equilibrium)

    def lyapunov_matrix(self) -> np.ndarray:
        """``P`` of ``A^T P + P A = -I`` (symmetric positive definite when ``A`` is Hurwitz), or
        the identity for ``quadratic="identity"``.

        Raises:
            InvalidInputError: ``A`` is not Hurwitz (then no such ``P`` is positive definite).
        """
        from scipy.linalg import solve_continuous_lyapunov

        if self.quadratic == "identity":
            return np.eye(self.dim)
        A = self.linearisation()
        worst = float(np.linalg.eigvals(A).real.max())
        if worst >= 0:
            raise InvalidInputError(
                f"{self.name}: the linearisation at the origin is not Hurwitz (largest real part of an "
                f"eigenvalue {worst:.3g}, expected < 0), so A^T P + P A = -I has no positive definite P; "
                "use another energy"
            )
        P = solve_continuous_lyapunov(A.T, -np.eye(self.dim))
        return 0.5 * (P + P.T)

    def quadratic_energy(self) -> Any:
        """``V(x) = x^T P x`` with :meth:`lyapunov_matrix` as a ``casadi.Function`` (the
        linearisation's certificate, or fossil's ``|x|^2`` for ``poly_1``; a row of every
        comparison table)."""
        import casadi as ca

        x = ca.SX.sym("x", self.dim)
        return ca.Function("V", [x], [ca.bilin(ca.DM(self.lyapunov_matrix()), x, x)], ["x"], ["V"])


def _casadi_math(ca: Any) -> Any:
    return types.SimpleNamespace(sin=ca.sin, cos=ca.cos)


# ------------------------------------------------------------------ the systems
def _van_der_pol(mu: float) -> Rhs:
    def rhs(x: Sequence[Any], m: Any) -> list[Any]:
        return [-x[1], x[0] - mu * (1 - x[0] ** 2) * x[1]]

    return rhs


#: The two-machine power system's load angle ``delta = pi / 3``.
DELTA = math.pi / 3


def _two_machine(x: Sequence[Any], m: Any) -> list[Any]:
    return [x[1] * 1.0, -0.5 * x[1] - (m.sin(x[0] + DELTA) - math.sin(DELTA))]


def _poly_1(x: Sequence[Any], m: Any) -> list[Any]:
    return [
        -(x[0] ** 3) - x[0] * x[2] ** 2,
        -x[1] - x[0] ** 2 * x[1],
        -x[2] + 3 * x[0] ** 2 * x[2] - 3 * x[2],
    ]


#: fossil's ``hi_ord_4``: ``x' = A x``.
HI_ORD_4_A = np.array([[0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1], [-576, -2400, -4180, -3980.0]])


def _hi_ord_4(x: Sequence[Any], m: Any) -> list[Any]:
    return [x[1] * 1.0, x[2] * 1.0, x[3] * 1.0, -576 * x[0] - 2400 * x[1] - 4180 * x[2] - 3980 * x[3]]


def two_machine_energy(X: np.ndarray) -> np.ndarray:
    """``E(x) = x2^2 / 2 - cos(x1 + delta) + cos(delta) - x1 sin(delta)`` on ``(N, 2)``: along
    the two-machine field ``dE/dt = -x2^2 / 2 <= 0``, and ``E(0) = 0``."""
    x1, x2 = X[:, 0], X[:, 1]
    return 0.5 * x2**2 - np.cos(x1 + DELTA) + math.cos(DELTA) - x1 * math.sin(DELTA)


#: ``E`` at the saddle ``(pi - 2 delta, 0) = (pi/3, 0)``, the lowest pass out of the origin's well.
SADDLE = math.pi - 2 * DELTA
SADDLE_ENERGY = float(two_machine_energy(np.array([[SADDLE, 0.0]]))[0])


def _two_machine_escape(X: np.ndarray) -> np.ndarray:
    """Beyond the saddle ``x1 > pi/3`` with ``E`` below the saddle's: ``E`` never increases and
    the potential ``E(x1, 0)`` is at least ``E(saddle)`` at ``x1 = pi/3``, so the trajectory
    can never cross back to ``x1 <= pi/3``; it cannot reach the origin (``x1 = 0``)."""
    return (X[:, 0] > SADDLE) & (two_machine_energy(X) < SADDLE_ENERGY - 1e-9)


def _vdp_escape(radius: float) -> Callable[[np.ndarray], np.ndarray]:
    def escape(X: np.ndarray) -> np.ndarray:
        """Outside the disc of ``radius``: the limit cycle lies inside it (its extent is in
        the note), and the region of attraction is exactly the cycle's inside, so a state
        there is not in the region (it diverges)."""
        return (X**2).sum(-1) > radius**2

    return escape


_LYZNET = "LyZNet (theirs): 2 x 30 tanh V, Zubov-PDE training, CROWN verification"
_LYZNET_NOTE = (
    "area sampled by them (8 Sobol banks of 2^17 points); their release gate is an area >= {gate} "
    "({pct} of their simulated region); Automatica 2025 benchmark reproduction"
)
_VDP_NOTE = (
    "the region of attraction of the reversed Van der Pol oscillator is the inside of the forward "
    "system's limit cycle, which spans |x1| <= {x1}, |x2| <= {x2} (inside the domain)"
)
_TRUE_METHOD_CYCLE = (
    "the limit cycle of the forward system (solve_ivp DOP853, rtol = atol = 1e-12, after 200 time units "
    "onto the cycle), one period, shoelace area of the polygon clipped to the domain "
    "(lyapcert.given.truth.cycle_area); the error bounds the polygon's chord error; confirmed by the "
    "grid classification (truth.true_region)"
)
_TRUE_METHOD_GRID = (
    "801 x 801 cell-centred grid of the domain, every point integrated (vectorised Dormand-Prince "
    "5(4), rtol 1e-9) until it settles at the origin or reaches the escape set "
    "(lyapcert.given.truth.true_region); the error is five times the estimate's change from the 401 x 401 "
    "grid (4e-4), well inside the grid's boundary-cell bracket [9.850, 10.030]"
)


def _registry() -> dict[str, GivenSystem]:
    # The true areas are filled in from lyapcert.given.truth (see each method string);
    # tests/given/test_truth.py recomputes them at a smaller size and checks them.
    return {s.name: s for s in (*_van_der_pol_systems(), _two_machine_system(), *_fossil_systems())}


#: The benchmark's proof options for the network rows: the finer volume refinement (100 000
#: boxes instead of 40 000, about 12 s more) brings the proved bounds of the area within 0.01 of
#: the estimate, where the issue's targets sit.
FINE_VOLUME_PROOF: dict[str, Any] = {"volume_boxes": 100_000}

#: The network's options for Van der Pol mu = 1 (fit-certificate.md, "Training"): the direction
#: loss (13.37 -> 13.59; on mu = 3 and the two-machine system it lowered the area, so it is not a
#: default), then smaller batches and more steps in about the same time (13.59 -> 13.65; seeds 1
#: and 2: 13.62, 13.58).
VDP_1_FIT_OPTIONS: dict[str, Any] = {
    "direction_weight": 10.0,
    "batch": 1024,
    "steps": 20_000,
    "shape_steps": 16_000,
    "proof": FINE_VOLUME_PROOF,
}
#: ... for mu = 3: the band where its cost-to-go saturates, and a wider network. ``{J <= 16}`` is
#: already the whole region here, so the default band 16 / 25 shapes the level onto the cycle
#: itself; 9 / 14 puts it where ``{J <= 11}`` holds 20.0. 2 x 30: 18.35 -> 19.27; 2 x 40: 19.50
#: (seeds 1 and 2: 19.40, 19.34).
VDP_3_FIT_OPTIONS: dict[str, Any] = {
    "hidden": [40, 40],
    "j_inner": 9.0,
    "j_clip": 14.0,
    "proof": FINE_VOLUME_PROOF,
}


def _van_der_pol_systems() -> tuple[GivenSystem, GivenSystem]:
    vdp1 = GivenSystem(
        name="van_der_pol_mu_1",
        title="reversed Van der Pol, mu = 1",
        dim=2,
        lo=(-2.5, -3.5),
        hi=(2.5, 3.5),
        equation="x1' = -x2, x2' = x1 - (1 - x1^2) x2",
        rhs=_van_der_pol(1.0),
        known=Known(
            true_area=VDP_TRUE_AREA[1.0],
            true_area_error=1e-4,
            true_area_method=_TRUE_METHOD_CYCLE,
            peers=(
                PeerFigure(
                    _LYZNET,
                    13.1710,
                    0.0011,
                    0.916,
                    154.0,
                    "NVIDIA H100",
                    _LYZNET_NOTE.format(gate=13.1032, pct="95.64%"),
                ),
                PeerFigure(
                    "LyZNet (theirs): neural V, dReal verification",
                    13.10,
                    None,
                    None,
                    970.0,
                    "not stated",
                    "an earlier figure: area >= 13.10 in about 970 s",
                ),
            ),
            note=_VDP_NOTE.format(x1=2.009, x2=2.678),
        ),
        escape=_vdp_escape(4.0),
        fit_options=VDP_1_FIT_OPTIONS,
    )
    vdp3 = GivenSystem(
        name="van_der_pol_mu_3",
        title="reversed Van der Pol, mu = 3",
        dim=2,
        lo=(-3.0, -6.0),
        hi=(3.0, 6.0),
        equation="x1' = -x2, x2' = x1 - 3 (1 - x1^2) x2",
        rhs=_van_der_pol(3.0),
        known=Known(
            true_area=VDP_TRUE_AREA[3.0],
            true_area_error=1e-4,
            true_area_method=_TRUE_METHOD_CYCLE,
            peers=(
                PeerFigure(
                    _LYZNET,
                    17.9931,
                    0.0017,
                    0.839,
                    146.0,
                    "NVIDIA H100",
                    _LYZNET_NOTE.format(gate=17.5327, pct="85.12%"),
                ),
            ),
            note=_VDP_NOTE.format(x1=2.023, x2=5.065),
        ),
        escape=_vdp_escape(7.0),
        fit_options=VDP_3_FIT_OPTIONS,
    )
    return vdp1, vdp3


def _two_machine_system() -> GivenSystem:
    return GivenSystem(
        name="two_machine",
        title="two-machine power system",
        dim=2,
        lo=(-2.0, -3.0),
        hi=(3.0, 1.5),
        equation="x1' = x2, x2' = -0.5 x2 - (sin(x1 + delta) - sin(delta)), delta = pi/3",
        rhs=_two_machine,
        known=Known(
            true_area=TWO_MACHINE_TRUE_AREA[0],
            true_area_error=TWO_MACHINE_TRUE_AREA[1],
            true_area_method=_TRUE_METHOD_GRID,
            peers=(
                PeerFigure(
                    _LYZNET, 8.2155, 0.0009, 0.745, 218.0, "NVIDIA H100", _LYZNET_NOTE.format(gate=8.2025, pct="82.52%")
                ),
            ),
            note=(
                "the region is bounded by the stable manifold of the saddle (pi/3, 0), far from an ellipse; "
                "escape set: x1 > pi/3 with the energy E below the saddle's (see two_machine_energy)"
            ),
        ),
        settle_radius=1e-3,
        escape=_two_machine_escape,
        fit_options={"proof": FINE_VOLUME_PROOF},
    )


def _fossil_systems() -> tuple[GivenSystem, GivenSystem]:
    poly = GivenSystem(
        name="poly_1",
        title="fossil poly_1 (3-D polynomial)",
        dim=3,
        lo=(-3.0, -3.0, -3.0),
        hi=(3.0, 3.0, 3.0),
        equation="x1' = -x1^3 - x1 x3^2, x2' = -x2 - x1^2 x2, x3' = -x3 + 3 x1^2 x3 - 3 x3",
        rhs=_poly_1,
        known=Known(
            sublevel={"x^T x": 4 + 2 * math.sqrt(3)},
            sublevel_method={"x^T x": POLY_1_ARGUMENT},
            peers=(
                PeerFigure(
                    "fossil (theirs): V = |x|^2 on [-1, 1]^3",
                    None,
                    None,
                    None,
                    None,
                    "not stated",
                    "fossil's experiments/benchmarks/models.py, class Poly1",
                ),
            ),
            note=(
                "the domain [-3, 3]^3 holds the analytic level's ball (radius 2.732); fossil verifies on [-1, 1]^3; "
                "x1' = -x1^3 decays only like 1/sqrt(2t), so a trajectory counts as converged in the ball of "
                "radius 0.1 (invariant and attracted to the origin by the analytic argument, V = |x|^2 decreasing "
                "off the origin for |x|^2 < 7.46)"
            ),
        ),
        quadratic="identity",
        settle_radius=0.1,
    )
    hi4 = GivenSystem(
        name="hi_ord_4",
        title="fossil hi_ord_4 (4-D linear, stiff)",
        dim=4,
        lo=(-2.0,) * 4,
        hi=(2.0,) * 4,
        equation="x' = A x, A = [[0,1,0,0],[0,0,1,0],[0,0,0,1],[-576,-2400,-4180,-3980]]",
        rhs=_hi_ord_4,
        known=Known(
            sublevel={"x^T P x": hi_ord_4_level()},
            sublevel_method={"x^T P x": HI_ORD_4_ARGUMENT},
            peers=(
                PeerFigure(
                    "fossil (theirs): quadratic V",
                    None,
                    None,
                    None,
                    None,
                    "not stated",
                    "fossil's class HighOrd4; cond(P) about 1.8e5",
                ),
            ),
            note="linear and Hurwitz: the region of attraction is all of R^4 (the box's volume, 256)",
        ),
        stiff=True,
        r_min=1e-3,
    )
    return poly, hi4


# ------------------------------------------------------------------ the known values
#: Area inside the limit cycle of Van der Pol (both cycles lie inside their domains), by
#: :func:`lyapcert.given.truth.cycle_area` (``n_points = 200000`` per period); the stated error
#: 1e-4 is far above the polygon's chord error (about 1e-9 at that resolution) and the change
#: from half the points (below 1e-8). Recomputed by ``tests/given/test_truth.py``.
VDP_TRUE_AREA = {1.0: 13.7222, 3.0: 20.4914}
#: The two-machine region inside its domain, by :func:`lyapcert.given.truth.true_region` on an
#: 801 x 801 grid (9.93993; 401 x 401: 9.93954, 201 x 201: 9.94097; bracket at 801: [9.850,
#: 10.030]), and its stated error: five times the last change (see ``_TRUE_METHOD_GRID``).
#: Van der Pol on the same grid, as a cross-check of the cycle: 13.7214 (mu = 1, 401 x 401:
#: 13.7250), 20.4918 (mu = 3; 401 x 401: 20.4863).
TWO_MACHINE_TRUE_AREA = (9.9399, 0.002)

POLY_1_ARGUMENT = (
    "Vdot = 2 x.f = -2 (x1^4 + x2^2 (1 + x1^2) + x3^2 (4 - 2 x1^2)) is negative off the origin unless "
    "x1^2 > 2; the least V = x1^2 + x3^2 on Vdot = 0 (x2 = 0, x3^2 = x1^4 / (2 x1^2 - 4)) is at "
    "x1^2 = 2 + 2/sqrt(3), where V = 4 + 2 sqrt(3) = 7.4641; the ball V <= c lies in [-3, 3]^3 for "
    "c < 9, so the largest level is c* = 4 + 2 sqrt(3) (not attained: Vdot = 0 on the level set)"
)
HI_ORD_4_ARGUMENT = (
    "Vdot = x^T (A^T P + P A) x = -|x|^2 < 0 off the origin, so only the box limits the level: the "
    "least x^T P x on the face x_i = h is h^2 / (P^-1)_ii, and c* = min_i h^2 / (P^-1)_ii for h = 2 "
    "(not attained: V = c* touches the box)"
)


def hi_ord_4_level(h: float = 2.0) -> float:
    """``c* = min_i h^2 / (P^-1)_ii`` for fossil's ``hi_ord_4`` and ``A^T P + P A = -I``
    (:data:`HI_ORD_4_ARGUMENT`)."""
    from scipy.linalg import solve_continuous_lyapunov

    P = solve_continuous_lyapunov(HI_ORD_4_A.T, -np.eye(4))
    return float(h**2 / np.diag(np.linalg.inv(0.5 * (P + P.T))).max())


_SYSTEMS: dict[str, GivenSystem] = {}
#: The registered names, in the order of the tables.
NAMES = ("van_der_pol_mu_1", "van_der_pol_mu_3", "two_machine", "poly_1", "hi_ord_4")


def names() -> tuple[str, ...]:
    """The registered systems' names."""
    return NAMES


def get(name: str | GivenSystem) -> GivenSystem:
    """The system registered as ``name`` (case and ``-``/``_`` ignored); a
    :class:`GivenSystem` is returned as it is.

    Raises:
        UnknownNameError: no such system; the message lists the names.
    """
    if isinstance(name, GivenSystem):
        return name
    if not _SYSTEMS:
        _SYSTEMS.update(_registry())
    key = str(name).strip().lower().replace("-", "_")
    if key not in _SYSTEMS:
        raise UnknownNameError(
            f"unknown system {name!r}: expected one of {', '.join(NAMES)}; "
            "or pass the field itself (a casadi.Function or a torch callable)"
        )
    return _SYSTEMS[key]
