"""The audit's local searches: IPOPT through CasADi.

Each search is an NLP in the state ``x`` only::

    minimise  -score(x)   subject to   lbx <= x <= ubx,   lbg <= g(x) <= ubg

built once per condition (``nlpsol`` with an SX expression; the decrease pieces of a
StableDynamics field may use MX, see :meth:`Problem.stable_dynamics_pieces`) and solved from
every start. Two ways of running the starts are implemented:

* ``"loop"`` -- call the solver once per start and read ``solver.stats()``: the exact IPOPT
  return status of every start;
* ``"thread"`` -- ``solver.map(N, 'thread', 2)``: all starts in one call on two threads.
  A mapped solver has no per-start status, so a start counts as converged when its KKT
  residual ``|grad f + J_g^T lam_g + lam_x|_inf`` is below ``1e-6 max(1, |grad f|_inf)`` and
  its constraints hold to ``1e-6``.

``"thread"`` is the audit's default (``benchmarks/bench_verify.py`` compares the two);
``local_mode="loop"`` gives the exact IPOPT statuses. A single start always runs in the
loop. An IPOPT failure -- any status but ``Solve_Succeeded`` or
``Solved_To_Acceptable_Level``, or an exception -- is counted, never raised; the last iterate
of a failed start is still re-checked, since a counterexample is a counterexample however
it was reached.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import casadi as ca
import numpy as np

SUCCESS_STATUSES = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


@dataclasses.dataclass
class LocalRun:
    """Final iterates of one NLP from several starts."""

    points: np.ndarray
    successes: int = 0
    failures: int = 0
    statuses: dict[str, int] = dataclasses.field(default_factory=dict)

    def merge(self, other: LocalRun) -> LocalRun:
        st = dict(self.statuses)
        for k, v in other.statuses.items():
            st[k] = st.get(k, 0) + v
        pts = np.vstack([self.points, other.points]) if self.points.size else other.points
        return LocalRun(pts, self.successes + other.successes, self.failures + other.failures, st)


def empty_run(n: int) -> LocalRun:
    return LocalRun(np.zeros((0, n)))


class LocalSearch:
    """One NLP (objective to minimise, constraints) and its IPOPT solver."""

    def __init__(
        self, x: Any, objective: Any, constraints: list[tuple[Any, float, float]], options: dict[str, Any], name: str
    ) -> None:
        self.n = int(x.numel())
        g = ca.vertcat(*[c for c, _, _ in constraints]) if constraints else ca.DM.zeros(0, 1)
        if not isinstance(g, type(x)):
            g = type(x)(g)
        self.lbg = np.array([lb for _, lb, _ in constraints], dtype=float)
        self.ubg = np.array([ub for _, _, ub in constraints], dtype=float)
        self.solver = ca.nlpsol(name, "ipopt", {"x": x, "f": objective, "g": g}, options)
        self._x, self._f, self._g = x, objective, g
        self._kkt: ca.Function | None = None  # the KKT residual, built on the first mapped run

    def run(self, starts: np.ndarray, lbx: np.ndarray, ubx: np.ndarray, mode: str = "loop") -> LocalRun:
        starts = np.atleast_2d(np.asarray(starts, dtype=float))
        if starts.shape[0] == 0:
            return empty_run(self.n)
        # IPOPT wants starts inside the bounds
        starts = np.clip(starts, lbx, ubx)
        if mode == "thread" and starts.shape[0] > 1:
            return self._run_map(starts, lbx, ubx)
        return self._run_loop(starts, lbx, ubx)

    def _run_loop(self, starts: np.ndarray, lbx: np.ndarray, ubx: np.ndarray) -> LocalRun:
        pts: list[np.ndarray] = []
        statuses: dict[str, int] = {}
        ok, bad = 0, 0
        for x0 in starts:
            try:
                res = self.solver(x0=x0, lbx=lbx, ubx=ubx, lbg=self.lbg, ubg=self.ubg)
                status = str(self.solver.stats().get("return_status", "unknown"))
                x = np.array(res["x"], dtype=float).ravel()
            except Exception as exc:  # IPOPT or evaluation error: counted, never raised
                status = f"exception: {type(exc).__name__}"
                x = None
            statuses[status] = statuses.get(status, 0) + 1
            if status in SUCCESS_STATUSES:
                ok += 1
            else:
                bad += 1
            if x is not None and np.all(np.isfinite(x)):
                pts.append(x)
        return LocalRun(np.array(pts).reshape(-1, self.n), ok, bad, statuses)

    def _run_map(self, starts: np.ndarray, lbx: np.ndarray, ubx: np.ndarray) -> LocalRun:
        N = starts.shape[0]
        try:
            res = self.solver.map(N, "thread", 2)(
                x0=starts.T,
                lbx=np.tile(lbx[:, None], N),
                ubx=np.tile(ubx[:, None], N),
                lbg=np.tile(self.lbg[:, None], N),
                ubg=np.tile(self.ubg[:, None], N),
            )
        except Exception as exc:
            return LocalRun(np.zeros((0, self.n)), 0, N, {f"exception: {type(exc).__name__}": N})
        X = np.array(res["x"], dtype=float).reshape(self.n, N).T
        lam_g = np.array(res["lam_g"], dtype=float).reshape(-1, N)
        lam_x = np.array(res["lam_x"], dtype=float).reshape(self.n, N)
        if self._kkt is None:
            lg = type(self._x).sym("lam_g", self._g.numel(), 1)
            lx = type(self._x).sym("lam_x", self.n, 1)
            grad = ca.gradient(self._f, self._x)
            resid = grad + (ca.mtimes(ca.jacobian(self._g, self._x).T, lg) if self._g.numel() else 0) + lx
            self._kkt = ca.Function("kkt", [self._x, lg, lx], [ca.norm_inf(resid), ca.norm_inf(grad), self._g])
        kkt, gr, g = (np.array(o, dtype=float) for o in self._kkt.map(N)(X.T, lam_g, lam_x))
        kkt, gr = kkt.ravel(), gr.ravel()
        g = g.reshape(-1, N)
        feas = (
            np.all(
                (g >= self.lbg[:, None] - 1e-6 * (1 + np.abs(self.lbg[:, None])))
                & (g <= self.ubg[:, None] + 1e-6 * (1 + np.abs(self.ubg[:, None]))),
                axis=0,
            )
            if g.size
            else np.ones(N, bool)
        )
        conv = np.isfinite(kkt) & (kkt <= 1e-6 * np.maximum(1.0, gr)) & feas & np.all(np.isfinite(X), axis=1)
        ok = int(conv.sum())
        statuses: dict[str, int] = {}
        if ok:
            statuses["converged (KKT check)"] = ok
        if N - ok:
            statuses["not converged (KKT check)"] = N - ok
        finite = np.all(np.isfinite(X), axis=1)
        return LocalRun(X[finite], ok, N - ok, statuses)


def ipopt_options(max_iter: int, extra: dict[str, Any] | None = None) -> dict[str, Any]:
    opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.max_iter": int(max_iter)}
    for k, v in (extra or {}).items():
        opts[k if (k.startswith("ipopt.") or k in ("print_time", "expand", "error_on_fail")) else f"ipopt.{k}"] = v
    return opts


def newton_polish(grad_hess: Any, X: np.ndarray, steps: int = 10) -> np.ndarray:
    """Refine near-critical points by Newton steps on ``gradV(x) = 0`` (pseudo-inverse of the
    Hessian, so that a whole manifold of critical points -- a sphere -- is fine); a step is
    kept only when it reduces ``|gradV|``."""
    out = []
    for x in np.atleast_2d(X):
        x = x.copy()
        g, H = (np.array(o, dtype=float) for o in grad_hess(x))
        g = g.ravel()
        for _ in range(steps):
            try:
                step = -np.linalg.pinv(H, rcond=1e-12) @ g
            except np.linalg.LinAlgError:
                break
            xn = x + step
            gn, Hn = (np.array(o, dtype=float) for o in grad_hess(xn))
            gn = gn.ravel()
            if not (np.all(np.isfinite(gn)) and np.linalg.norm(gn) < np.linalg.norm(g)):
                break
            x, g, H = xn, gn, Hn
            if np.linalg.norm(g) == 0:
                break
        out.append(x)
    return np.array(out).reshape(-1, X.shape[-1] if X.ndim == 2 else len(X))
