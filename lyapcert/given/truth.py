"""The true region of attraction of a given system, by simulation, and the independent check of a
certified set against it.

Nothing here is a proof: it is the yardstick a proof is measured against, computed by a method
that shares no code with the verifiers (no interval arithmetic, no CasADi bounds; the field's
numpy twin, ``GivenSystem.field_numpy``).

**Integration.** :func:`simulate` integrates many points at once with the Dormand-Prince 5(4)
pair (the tableau of ``scipy``'s RK45), each point with its own step, accepted when the
embedded error estimate's RMS norm, scaled by ``atol + rtol |x|``, is at most 1; a few points of
a stiff system (``GivenSystem.stiff``, e.g. ``hi_ord_4`` with eigenvalues from -0.31 to -3979)
are integrated one by one with ``scipy``'s implicit Radau and the exact Jacobian, many with the
explicit pair at its stability limit (:func:`simulate`). A point is

* ``CONVERGED`` once its trajectory is within ``settle_radius`` of the origin (chosen per system
  far inside the linearisation's own region; e.g. ``1e-3`` where the nonlinear terms of Van der
  Pol are ``1e-9`` against the linear ones);
* ``ESCAPED`` once it reaches the system's escape set, a set *proved* disjoint from the region
  (``GivenSystem.escape``: outside a disc around Van der Pol's limit cycle; beyond the two-machine
  saddle with less energy than the saddle's), or its state is no longer finite or exceeds ``1e8``;
* ``UNDECIDED`` if neither happens by ``t_max``.

**The area.** :func:`true_region` classifies the cell centres of an ``m x ... x m`` grid of the
domain. Its ``estimate`` is the converged cells' volume plus half the undecided ones' (the
midpoint rule for the region's indicator). Its ``bracket`` is the volume of the converged cells
whose whole 3^n neighbourhood converged (below) and of the cells not surrounded by escaped ones
(above): when the region's boundary is resolved by the grid (no part of the region or of its
complement thinner than a cell), every cell the boundary crosses has a neighbour of the other
class, so the true area lies in the bracket. The estimate's error is far smaller; it is stated as
the change of the estimate from the grid of half the resolution (:func:`area_convergence`).

**Van der Pol exactly.** The region of the reversed oscillator is the inside of the forward
system's limit cycle; :func:`cycle_area` integrates the forward system onto the cycle
(DOP853, ``rtol = atol = 1e-12``), samples one period densely and takes the polygon's
shoelace area (clipped to the domain). This is independent of the grid and agrees with it.

**The check of a certificate.** :func:`check_certified_set` samples points of ``{x in X : V(x)
<= c}`` (uniform in the box, or in the report's leaf boxes that meet the set), integrates each
to convergence and counts the ones that do not converge (a certified set must hold none); then
evaluates ``V`` on every grid point of a :class:`TrueRegion` that *escaped*, a point proved
outside the region, and counts those with ``V <= c`` (must be none). Either count above zero
means the certificate is wrong (or the truth is): the check says so in ``problems``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import InvalidInputError
from .systems import GivenSystem, get

CONVERGED, UNDECIDED, ESCAPED = 1, 0, -1
#: A state beyond this norm (or not finite) counts as escaped, whatever the system.
BLOW_UP = 1e8

# Dormand-Prince 5(4): nodes, stages, the fifth-order weights, and the error weights (b - b*).
_C = np.array([0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1])
_A = [
    [],
    [1 / 5],
    [3 / 40, 9 / 40],
    [44 / 45, -56 / 15, 32 / 9],
    [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729],
    [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656],
]
_B = np.array([35 / 384, 0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84])
_E = np.array([71 / 57600, 0, -71 / 16695, 71 / 1920, -17253 / 339200, 22 / 525, -1 / 40])


@dataclass
class Simulation:
    """The fate of each point of a batch (:func:`simulate`).

    Attributes:
        status: ``(N,)`` :data:`CONVERGED`, :data:`ESCAPED` or :data:`UNDECIDED`.
        time: ``(N,)`` when it was decided (``t_max`` if undecided).
        final: ``(N, n)`` the state then.
        steps: accepted steps in all; seconds: wall time.
    """

    status: np.ndarray
    time: np.ndarray
    final: np.ndarray
    steps: int
    seconds: float


def _decide(system: GivenSystem, X: np.ndarray) -> np.ndarray:
    status = np.zeros(len(X), dtype=np.int8)
    norm2 = (X**2).sum(-1)
    bad = ~np.isfinite(norm2) | (norm2 > BLOW_UP**2)
    if system.escape is not None:
        with np.errstate(invalid="ignore", over="ignore"):
            bad |= system.escape(np.where(np.isfinite(X), X, 0.0)) & np.isfinite(norm2)
    status[norm2 <= system.settle_radius**2] = CONVERGED
    status[bad] = ESCAPED
    return status


def _dp_step(f: Any, X: np.ndarray, K0: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One Dormand-Prince step of each row with its own ``h``: the new state, its derivative
    (FSAL) and the error estimate."""
    K = [K0]
    hh = h[:, None]
    for i in range(1, 6):
        K.append(f(X + hh * sum(a * k for a, k in zip(_A[i], K, strict=False))))
    Xn = X + hh * sum(b * k for b, k in zip(_B, K, strict=True) if b)
    Kn = f(Xn)
    err = hh * sum(e * k for e, k in zip(_E, [*K, Kn], strict=True) if e)
    return Xn, Kn, err


def _explicit(system: GivenSystem, X: np.ndarray, t_max: float, rtol: float, atol: float, max_steps: int) -> Simulation:
    t0 = time.perf_counter()
    N = len(X)
    X = np.array(X, dtype=float)
    status = _decide(system, X)
    when = np.zeros(N)
    idx = np.flatnonzero(status == UNDECIDED)
    Y, t = X[idx].copy(), np.zeros(len(idx))
    K = system.field_numpy(Y)
    h = np.full(len(idx), 1e-3)
    steps = 0
    with np.errstate(over="ignore", invalid="ignore"):
        for _ in range(max_steps):
            if not len(idx):
                break
            h = np.minimum(h, t_max - t)
            Yn, Kn, err = _dp_step(system.field_numpy, Y, K, h)
            scale = atol + rtol * np.maximum(np.abs(Y), np.abs(Yn))
            norm = np.sqrt(((err / scale) ** 2).mean(-1))
            ok = norm <= 1.0
            ok |= ~np.isfinite(norm) & (h < 1e-12)  # give up shrinking: decided as escaped below
            steps += int(ok.sum())
            Y[ok], K[ok], t[ok] = Yn[ok], Kn[ok], t[ok] + h[ok]
            fac = np.where(np.isfinite(norm), 0.9 * np.maximum(norm, 1e-10) ** -0.2, 0.2)
            h = h * np.clip(fac, 0.2, 5.0)
            st = _decide(system, Y)
            st[(st == UNDECIDED) & ~np.all(np.isfinite(Y), -1)] = ESCAPED
            done = (st != UNDECIDED) | (t >= t_max)
            status[idx[done]], when[idx[done]], X[idx[done]] = st[done], t[done], Y[done]
            keep = ~done
            idx, Y, K, t, h = idx[keep], Y[keep], K[keep], t[keep], h[keep]
    when[idx], X[idx] = t, Y
    return Simulation(status, when, X, steps, time.perf_counter() - t0)


def _implicit(system: GivenSystem, X: np.ndarray, t_max: float, rtol: float, atol: float) -> Simulation:
    from scipy.integrate import solve_ivp

    t0 = time.perf_counter()
    X = np.array(X, dtype=float)
    status, when, steps = _decide(system, X), np.zeros(len(X)), 0

    def settle(t: float, y: np.ndarray) -> float:
        return float(y @ y - system.settle_radius**2)

    settle.terminal = True  # type: ignore[attr-defined]
    for i in np.flatnonzero(status == UNDECIDED):
        sol = solve_ivp(
            lambda t, y: system.field_numpy(y[None])[0], (0.0, t_max), X[i], method="Radau",
            jac=lambda t, y: system.jacobian_numpy(y), rtol=rtol, atol=atol, events=settle,
        )  # fmt: skip
        steps += sol.t.size
        X[i], when[i] = sol.y[:, -1], sol.t[-1]
        status[i] = CONVERGED if sol.status == 1 else _decide(system, X[i : i + 1])[0]
    return Simulation(status, when, X, steps, time.perf_counter() - t0)


def simulate(
    system: GivenSystem | str,
    X: np.ndarray,
    t_max: float = 200.0,
    rtol: float = 1e-9,
    atol: float = 1e-12,
    max_steps: int = 200_000,
    method: str = "auto",
) -> Simulation:
    """Integrate every row of ``X`` until it settles, escapes or reaches ``t_max`` (module
    docstring), all at once (Dormand-Prince 5(4)) with at most ``max_steps`` steps (a million
    for a stiff system), or row by row (Radau).

    ``method``: ``"explicit"`` (all rows at once), ``"radau"`` (row by row, implicit, with the
    exact Jacobian) or ``"auto"``: Radau for a stiff system and at most 8 rows, the explicit
    pair otherwise (on a stiff system its step control settles at the stability limit, about
    ``3 / |lambda_max|``: slow, but all rows at once beat Radau's ~5 s per row at ``rtol 1e-10``)."""
    system = get(system)
    X = np.asarray(X, dtype=float)
    if X.ndim != 2 or X.shape[1] != system.dim:
        raise InvalidInputError(f"simulate takes points of shape (N, {system.dim}) for {system.name}; got {X.shape}")
    if method not in ("auto", "explicit", "radau"):
        raise InvalidInputError(f"simulate: unknown method {method!r}; expected 'auto', 'explicit' or 'radau'")
    if method == "radau" or (method == "auto" and system.stiff and len(X) <= 8):
        return _implicit(system, X, t_max, max(rtol, 1e-10), atol)
    return _explicit(system, X, t_max, rtol, atol, max_steps if not system.stiff else max(max_steps, 1_000_000))


# ------------------------------------------------------------------ the true region on a grid
@dataclass
class TrueRegion:
    """The region of attraction inside the domain, classified on a cell-centred grid.

    Attributes:
        system: the name; m: cells per axis; lo, hi: the domain.
        points: ``(m^n, n)`` the cell centres (C order: the last axis fastest).
        status: ``(m^n,)`` their :class:`Simulation` status.
        estimate: the region's volume (area): converged cells plus half the undecided.
        bracket: ``(lower, upper)``: the volume of the converged cells whose neighbourhood all
            converged, and of the cells with a neighbour not escaped (module docstring).
        undecided: how many points stayed undecided; cell: one cell's volume; seconds.
    """

    system: str
    m: int
    lo: np.ndarray
    hi: np.ndarray
    points: np.ndarray = field(repr=False)
    status: np.ndarray = field(repr=False)
    estimate: float
    bracket: tuple[float, float]
    undecided: int
    cell: float
    seconds: float

    def inside(self, X: np.ndarray) -> np.ndarray:
        """Which rows of ``X`` lie in a converged cell (the grid's picture of the region)."""
        n = self.lo.size
        ijk = np.floor((np.asarray(X, dtype=float) - self.lo) / (self.hi - self.lo) * self.m).astype(int)
        ok = np.all((ijk >= 0) & (ijk < self.m), -1)
        flat = np.ravel_multi_index(tuple(np.clip(ijk, 0, self.m - 1).T), (self.m,) * n)
        return ok & (self.status[flat] == CONVERGED)


def grid(lo: Any, hi: Any, m: int) -> np.ndarray:
    """The ``m^n`` cell centres of the box (C order)."""
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    axes = [lo[i] + (np.arange(m) + 0.5) * (hi[i] - lo[i]) / m for i in range(lo.size)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, lo.size)


def _neighbourhood_all(mask: np.ndarray) -> np.ndarray:
    """``mask`` held on the whole 3^n neighbourhood of each cell (edges padded with themselves)."""
    out = mask.copy()
    for axis in range(mask.ndim):
        padded = np.pad(out, [(1, 1) if a == axis else (0, 0) for a in range(mask.ndim)], mode="edge")
        sl = [slice(None)] * mask.ndim
        parts = []
        for shift in (0, 1, 2):
            sl[axis] = slice(shift, shift + mask.shape[axis])
            parts.append(padded[tuple(sl)])
        out = parts[0] & parts[1] & parts[2]
    return out


def true_region(system: GivenSystem | str, m: int = 201, t_max: float = 200.0, rtol: float = 1e-9) -> TrueRegion:
    """Classify the ``m^n`` cell centres of the system's domain by :func:`simulate` and measure
    the region (module docstring: the estimate and its bracket)."""
    system = get(system)
    if m < 2 or m**system.dim > 5_000_000:
        raise InvalidInputError(f"true_region: m = {m} gives {m}^{system.dim} points; expected 2 <= m, m^n <= 5e6")
    t0 = time.perf_counter()
    lo, hi = np.array(system.lo), np.array(system.hi)
    X = grid(lo, hi, m)
    sim = simulate(system, X, t_max=t_max, rtol=rtol)
    cell = float(np.prod((hi - lo) / m))
    shape = (m,) * system.dim
    st = sim.status.reshape(shape)
    conv, und = st == CONVERGED, st == UNDECIDED
    lower = float(_neighbourhood_all(conv).sum()) * cell
    upper = float((~_neighbourhood_all(st == ESCAPED)).sum()) * cell
    estimate = (float(conv.sum()) + 0.5 * float(und.sum())) * cell
    return TrueRegion(
        system.name, m, lo, hi, X, sim.status, estimate, (lower, upper), int(und.sum()), cell,
        time.perf_counter() - t0,
    )  # fmt: skip


def area_convergence(
    system: GivenSystem | str, sizes: tuple[int, ...] = (51, 101, 201), **options: Any
) -> list[TrueRegion]:
    """:func:`true_region` at growing resolutions: the estimates should settle inside every
    bracket, and the last change is the stated error of the last estimate."""
    return [true_region(system, m, **options) for m in sizes]


# ------------------------------------------------------------------ Van der Pol's limit cycle
def limit_cycle(mu: float, n_points: int = 200_000) -> np.ndarray:
    """``(n_points, 2)`` points of one period of the limit cycle of the *forward* Van der Pol
    oscillator ``x1' = x2, x2' = -x1 + mu (1 - x1^2) x2`` (the reversed one's orbit), uniform in
    time (DOP853, ``rtol = atol = 1e-12``, 200 time units onto the cycle first)."""
    from scipy.integrate import solve_ivp

    def fwd(t: float, x: np.ndarray) -> list[float]:
        return [x[1], -x[0] + mu * (1 - x[0] ** 2) * x[1]]

    def up(t: float, x: np.ndarray) -> float:
        return float(x[0])

    up.direction = 1.0  # type: ignore[attr-defined]
    on = solve_ivp(fwd, (0, 200), [2.0, 0.0], method="DOP853", rtol=1e-12, atol=1e-12).y[:, -1]
    per = solve_ivp(fwd, (0, 60), on, method="DOP853", rtol=1e-12, atol=1e-12, events=up, dense_output=True)
    t_a, t_b = per.t_events[0][:2]
    return per.sol(np.linspace(t_a, t_b, n_points, endpoint=False)).T


def _clip(poly: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Sutherland-Hodgman: ``poly`` clipped to the box ``[lo, hi]`` (exact for a convex window)."""
    for axis in (0, 1):
        for bound, sign in ((lo[axis], 1.0), (hi[axis], -1.0)):
            if not len(poly):
                return poly
            d = sign * (poly[:, axis] - bound)
            nxt, dn = np.roll(poly, -1, 0), np.roll(d, -1)
            out = []
            for p, q, dp, dq in zip(poly, nxt, d, dn, strict=True):
                if dp >= 0:
                    out.append(p)
                if (dp >= 0) != (dq >= 0):
                    out.append(p + (q - p) * (dp / (dp - dq)))
            poly = np.array(out)
    return poly


def polygon_area(poly: np.ndarray) -> float:
    """The shoelace area of a closed polygon (rows are the vertices)."""
    x, y = poly[:, 0], poly[:, 1]
    return float(abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))) / 2)


def cycle_area(mu: float, lo: Any = None, hi: Any = None, n_points: int = 200_000) -> float:
    """The area inside Van der Pol's limit cycle (the reversed system's region of attraction),
    clipped to the box ``[lo, hi]`` when given (module docstring)."""
    poly = limit_cycle(mu, n_points)
    if lo is not None and hi is not None:
        poly = _clip(poly, np.asarray(lo, dtype=float), np.asarray(hi, dtype=float))
    return polygon_area(poly)


# ------------------------------------------------------------------ the check of a certified set
def energy_numpy(energy: Any, dim: int) -> Any:
    """``X (N, n) -> V (N,)`` in float64 for a ``casadi.Function`` (its first output), a torch
    module (a float64 copy: a lyapcert energy is evaluated in torch, not by the CasADi twin the
    verifier used), an object with ``to_casadi`` or a numpy callable."""
    import casadi as ca
    import torch

    if isinstance(energy, torch.nn.Module):
        import copy

        module = copy.deepcopy(energy).double().eval()

        def by_torch(X: np.ndarray) -> np.ndarray:
            with torch.no_grad():
                return module(torch.as_tensor(X, dtype=torch.float64)).reshape(-1).numpy()

        return by_torch
    if isinstance(energy, ca.Function) or hasattr(energy, "to_casadi"):
        if not isinstance(energy, ca.Function):
            x = ca.SX.sym("x", dim)
            energy = ca.Function("V", [x], [energy.to_casadi(x)])
        fn = energy

        def by_casadi(X: np.ndarray) -> np.ndarray:
            out = fn.map(len(X))(np.asarray(X, dtype=float).T)
            return np.asarray(out[0] if fn.n_out() > 1 else out, dtype=float).ravel()

        return by_casadi
    return lambda X: np.asarray(energy(X), dtype=float).reshape(-1)


@dataclass
class CertifiedSetCheck:
    """The independent look at one certified set ``{x in X : V(x) <= c}`` (module docstring).

    Attributes:
        system, c: the system and the level checked.
        sampled: points of the set integrated; converged: how many converged; not_converged:
            up to ten of the others (their starting points).
        escaped_checked: escaped grid points (proved outside the region) tested; escaped_in_set:
            how many lie in the set, and up to ten of them.
        problems: what is wrong, one line each (empty: the check passed).
        seconds: wall time.
    """

    system: str
    c: float
    sampled: int
    converged: int
    not_converged: list[list[float]]
    escaped_checked: int
    escaped_in_set: int
    escaped_examples: list[list[float]]
    problems: list[str]
    seconds: float

    @property
    def ok(self) -> bool:
        return not self.problems

    def text(self) -> str:
        if self.ok:
            return (
                f"ok: {self.converged}/{self.sampled} sampled points of the set converged; "
                f"0 of {self.escaped_checked} escaped grid points in the set"
            )
        return "FAILED: " + "; ".join(self.problems)


def sample_in_set(
    V: Any, c: float, lo: Any, hi: Any, n: int, seed: int = 0, leaves: dict[str, np.ndarray] | None = None
) -> np.ndarray:
    """Up to ``n`` points with ``V(x) <= c``, uniform in the box (or in the ``leaves`` of a
    sublevel report that may meet the set, ``v_lo <= c``, weighted by volume), by rejection
    from at most ``200 n`` draws."""
    rng = np.random.default_rng(seed)
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    if leaves is not None:
        vol = np.prod(leaves["hi"] - leaves["lo"], axis=1)
        use = (leaves["v_lo"] <= c) & (vol > 0)
        L, H, w = leaves["lo"][use], leaves["hi"][use], vol[use]
    found: list[np.ndarray] = []
    drawn, total = 0, 0
    while total < n and drawn < 200 * n:
        k = max(4 * n, 1000)
        if leaves is not None and len(w):
            pick = rng.choice(len(w), size=k, p=w / w.sum())
            X = L[pick] + rng.random((k, lo.size)) * (H[pick] - L[pick])
        else:
            X = lo + rng.random((k, lo.size)) * (hi - lo)
        drawn += k
        X = X[V(X) <= c]
        found.append(X)
        total += len(X)
    if total < n:  # a thin set (hi_ord_4's, 1e-7 of its box): points on rays from the target
        found.append(_on_rays(V, c, lo, hi, n - total, rng))
    out = np.concatenate(found) if found else np.zeros((0, lo.size))
    return out[:n]


def _on_rays(V: Any, c: float, lo: np.ndarray, hi: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    """Up to ``k`` points with ``V <= c`` (each checked) on rays from the target: along a random
    direction, the ray's last point with ``V <= c`` before it leaves the box (40 bisections,
    assuming the set meets the ray in a segment from 0, as a sublevel set of a radially
    increasing ``V`` does), then a point uniform in volume on the segment up to it."""
    d = rng.normal(size=(k, lo.size))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_box = np.min(np.where(d > 0, hi / d, np.where(d < 0, lo / d, np.inf)), axis=1)
    a, b = np.zeros(k), t_box
    for _ in range(40):
        m = 0.5 * (a + b)
        inside = V(m[:, None] * d) <= c
        a, b = np.where(inside, m, a), np.where(inside, b, m)
    X = (a * rng.random(k) ** (1.0 / lo.size))[:, None] * d
    return X[V(X) <= c]


def check_certified_set(
    system: GivenSystem | str,
    energy: Any,
    c: float | Any,
    region: TrueRegion | None = None,
    n: int = 2000,
    seed: int = 0,
    t_max: float = 200.0,
    rtol: float = 1e-9,
) -> CertifiedSetCheck:
    """The independent check of the set ``{x in X : V(x) <= c}`` of ``system``'s domain ``X``.

    ``c`` is a level, or a :class:`~lyapcert.verify.SublevelReport` (its ``c``, box and leaves;
    an uncertified report is refused). ``n`` points of the set are integrated (:func:`simulate`,
    high accuracy) and must all converge; every escaped point of ``region`` (when given) must
    have ``V > c``. ``t_max``, ``rtol``: :func:`simulate`'s."""
    t0 = time.perf_counter()
    system = get(system)
    lo, hi, leaves = np.array(system.lo), np.array(system.hi), None
    if not isinstance(c, (int, float)):
        report = c
        if not report.certified:
            raise InvalidInputError(f"check_certified_set takes a certified report; got verdict {report.verdict!r}")
        c, lo, hi, leaves = float(report.c), np.array(report.lo), np.array(report.hi), report.leaves
    V = energy_numpy(energy, system.dim)
    X = sample_in_set(V, float(c), lo, hi, n, seed, leaves)
    problems = []
    if not len(X):
        problems.append(f"no point with V <= {c:.6g} was found in the box: the set was not checked")
    sim = simulate(system, X, t_max=t_max, rtol=rtol)
    bad = X[sim.status != CONVERGED]
    if len(bad):
        problems.append(
            f"{len(bad)} of {len(X)} sampled points of {{V <= {c:.6g}}} did not converge "
            f"(e.g. x = {np.array2string(bad[0], precision=4)})"
        )
    esc, esc_in = 0, np.zeros((0, system.dim))
    if region is not None:
        E = region.points[region.status == ESCAPED]
        E = E[np.all((E >= lo) & (E <= hi), -1)]
        esc, esc_in = len(E), E[V(E) <= c] if len(E) else E
        if len(esc_in):
            problems.append(
                f"{len(esc_in)} grid points proved outside the region (escaped) have V <= {c:.6g} "
                f"(e.g. x = {np.array2string(esc_in[0], precision=4)})"
            )
    return CertifiedSetCheck(
        system.name, float(c), len(X), int((sim.status == CONVERGED).sum()), bad[:10].tolist(), esc, len(esc_in),
        esc_in[:10].tolist(), problems, time.perf_counter() - t0,
    )  # fmt: skip
