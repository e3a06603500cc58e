"""Benchmark of ``lyapcert.verify.audit``: grid throughput, IPOPT searches per second, needle.

    python benchmarks/bench_verify.py              # everything, Markdown tables on stdout
    python benchmarks/bench_verify.py --quick      # smaller sizes

1. **Grid throughput** (points/s for ``V``, ``gradV``, ``f`` and ``Vdot`` together, float64)
   of a REF + DS model, the torch path (``model.terms`` in batches of 20000) beside the
   CasADi path (the SX expressions through ``Function.map(N, 'serial')`` and
   ``Function.map(N, 'thread', 2)``). Two models: REF with a DS of 2 x 64 (quickly trained
   on LASA Angle) and REF with the default DS of 2 x 200 (fresh weights).
2. **IPOPT local searches per second** (one search = one IPOPT solve from one start, at the
   audit's default ``max_iter = 100``) for the same models: the energy-only searches
   (positivity, critical point, SX NLPs of REF alone) and the decrease search (REF + DS),
   generic (``Vdot`` with its kink at the projection switch) and as the two smooth pieces
   of Eq. 5 the audit uses, SX beside MX; each run with the solver called in a loop and as
   ``solver.map(N, 'thread', 2)``. Here every start runs both pieces, so starts lying in the
   other piece often end "not converged" (IPOPT declares the piece locally infeasible from
   there, sometimes slowly); the audit runs each start on the piece it lies in. The last
   table runs whole audits at their defaults.
3. **The needle** (``tests/verify/falsify/test_audit.py``): ``V = |x|^2``, ``f = -x + a exp(-|x-c|^2/s^2) x``,
   ``Vdot > 0`` only on a disc of radius ``rho`` around ``c`` on a broad hump. Grid + local at a
   coarse budget (21 x 21) beside the grid alone given the same wall time (its budget
   raised until it takes as long), for several ``rho``; which found it.

The targets of the issue are >= 2e5 grid points/s and >= 50 IPOPT local searches/s. The
machine has 2 cores and is shared; the load average is printed, and each number is the best
of ``--repeats`` runs.
"""

from __future__ import annotations

import argparse
import math
import os
import time

import casadi as ca
import numpy as np
import torch

from lyapcert.data import load_lasa
from lyapcert.fit.pipeline import build_model, fit_model
from lyapcert.verify import audit, domain_from_demos
from lyapcert.verify.core.local import LocalSearch, ipopt_options
from lyapcert.verify.core.problem import Problem


def best_of(repeats, fn):
    times, out = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return min(times), out


def models(quick: bool):
    torch.manual_seed(0)
    t = time.perf_counter()
    run = fit_model(
        load_lasa("Angle", downsample=10), "ref", field_options={"hidden": [64, 64]}, epochs=150, progress=False
    )
    print(f"(trained REF + DS 2x64 on Angle in {time.perf_counter() - t:.1f} s)")
    big = build_model(2, "ref")  # default DS 2 x 200
    return {"REF + DS 2x64 (trained)": run.model, "REF + DS 2x200 (fresh)": big}, domain_from_demos(run.demos)


def grid_throughput(mods, lo, hi, repeats, quick):
    rows = []
    rng = np.random.default_rng(0)
    for name, m in mods.items():
        prob = Problem(m.energy, m)
        N = 20_000 if quick else 100_000
        X = rng.uniform(lo, hi, size=(N, 2))
        prob.grid_terms(X[:1000], "torch")
        t_torch, _ = best_of(repeats, lambda prob=prob, X=X: prob.grid_terms(X, "torch"))
        Nc = min(N, 20_000)
        Xc = X[:Nc]
        prob.casadi_terms(Xc[:2000], mode="serial")
        prob.casadi_terms(Xc[:2000], mode="thread")
        t_ser, _ = best_of(repeats, lambda prob=prob, Xc=Xc: prob.casadi_terms(Xc, mode="serial"))
        t_thr, _ = best_of(repeats, lambda prob=prob, Xc=Xc: prob.casadi_terms(Xc, mode="thread"))
        rows.append((name, prob.terms_function.n_instructions(), N / t_torch, Nc / t_ser, Nc / t_thr))
    print("\n### Grid throughput (V, gradV, f, Vdot; float64; points/s)\n")
    print(f"torch threads: {torch.get_num_threads()}\n")
    print("| model | SX instructions | torch `terms` | casadi map serial | casadi map thread (2) |")
    print("|---|---:|---:|---:|---:|")
    for name, ins, a, b, c in rows:
        print(f"| {name} | {ins} | {a:,.0f} | {b:,.0f} | {c:,.0f} |")


def ipopt_rate(mods, lo, hi, repeats, quick):
    rng = np.random.default_rng(1)
    n_starts = 20 if quick else 40
    r_min = 0.01 * float(np.linalg.norm(hi - lo))
    starts = rng.uniform(lo, hi, size=(n_starts, 2))
    starts = starts[np.linalg.norm(starts, axis=1) >= r_min]
    opts = ipopt_options(100)
    rows = []
    for name, m in mods.items():
        prob = Problem(m.energy, m)
        x = prob.x
        r2 = ca.dot(x, x)
        ball = [(r2, r_min**2, np.inf)]
        searches = {
            "positivity (V only, SX)": (x, prob.V / r2, ball),
            "critical point (V only, SX)": (x, ca.dot(prob.gradV, prob.gradV) / r2, ball),
            "decrease, generic Vdot (SX)": (x, -prob.Vdot / r2, ball),
        }
        for sym in ("SX", "MX"):
            pieces = prob.stable_dynamics_pieces(sym)
            xp = pieces["x"]
            r2p = ca.dot(xp, xp)
            searches[f"decrease, piece inactive ({sym})"] = (
                xp,
                -pieces["inactive"] / r2p,
                [(r2p, r_min**2, np.inf), (pieces["switch"], -np.inf, 0.0)],
            )
            searches[f"decrease, piece active ({sym})"] = (
                xp,
                -pieces["active"] / r2p,
                [(r2p, r_min**2, np.inf), (pieces["switch"], 0.0, np.inf)],
            )
        for label, (xs, obj, cons) in searches.items():
            s = LocalSearch(xs, obj, cons, opts, "bench")
            s.run(starts[:2], lo, hi, "loop")
            t_loop, run_loop = best_of(repeats, lambda s=s: s.run(starts, lo, hi, "loop"))
            s.run(starts[:2], lo, hi, "thread")
            t_thr, run_thr = best_of(repeats, lambda s=s: s.run(starts, lo, hi, "thread"))
            k = len(starts)
            rows.append((name, label, k / t_loop, k / t_thr, run_loop.successes, run_loop.failures, run_thr.successes))
    print(f"\n### IPOPT local searches per second (max_iter 100, {len(starts)} random starts)\n")
    print(
        "| model | search | loop, solves/s | map thread (2), solves/s | "
        "loop: converged / not | thread: converged (KKT) |"
    )
    print("|---|---|---:|---:|---:|---:|")
    for name, label, a, b, ok, bad, okt in rows:
        print(f"| {name} | {label} | {a:.0f} | {b:.0f} | {ok} / {bad} | {okt} |")


def whole_audit(mods, lo, hi):
    print("\n### Whole audit at the defaults (1e5 grid points, 10 + 20 starts per condition)\n")
    print("| model | grid s | grid points/s | local s | solves | solves/s | converged | total s | verdict |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---|")
    for name, m in mods.items():
        rep = audit(m, domain=(lo, hi))
        g, L = rep.grid, rep.local
        print(
            f"| {name} | {g['seconds']:.2f} | {g['points_per_second']:,.0f} | {L['seconds']:.2f} | {L['solves']} | "
            f"{L['solves_per_second']:.0f} | {L['successes']} | {rep.seconds:.2f} | {rep.verdict} |"
        )


def needle_field(c, rho, s=0.1):
    x = ca.SX.sym("x", 2)
    a = math.exp((rho / s) ** 2)  # Vdot / |x|^2 = 2 (a exp(-d^2/s^2) - 1) > 0 iff d < rho
    d = x - ca.DM(c)
    return ca.Function("f", [x], [-x + a * ca.exp(-ca.dot(d, d) / s**2) * x])


def needle(quick):
    x = ca.SX.sym("x", 2)
    V = ca.Function("V", [x], [ca.dot(x, x)])
    box = ([-1.0, -1.0], [1.0, 1.0])
    c = np.array([0.55, 0.35])
    common = dict(top_k=10, random_starts=20, conditions=["decrease"])
    rows = []
    for rho in (2e-2, 2e-3, 2e-4) if not quick else (2e-2, 2e-3):
        f = needle_field(c, rho)
        both = audit(V, f, domain=box, budget=441, **common)
        T = both.seconds
        found_both = both.results["decrease"].n_counterexamples > 0
        # grid alone with the same wall time: raise the budget until it takes ~T
        budget = 441
        grid = audit(V, f, domain=box, budget=budget, local=False, **common)
        for _ in range(8):
            rate = grid.grid["points"] / max(grid.seconds, 1e-6)
            budget = int(max(budget * 1.2, min(rate * T, 4e7)))
            grid = audit(V, f, domain=box, budget=budget, local=False, **common)
            if grid.seconds >= 0.8 * T:
                break
        found_grid = grid.results["decrease"].n_counterexamples > 0
        rows.append(
            (
                rho,
                T,
                found_both,
                both.results["decrease"].margin,
                grid.grid["points"],
                grid.grid["spacing"],
                grid.seconds,
                found_grid,
            )
        )
    print("\n### Needle: grid + local (21 x 21 grid) vs grid alone at the same wall time\n")
    print(
        "| disc radius rho | grid+local s | grid+local found | margin | "
        "grid-alone points | spacing | grid-alone s | grid alone found |"
    )
    print("|---:|---:|---|---:|---:|---:|---:|---|")
    for rho, T, fb, mg, pts, sp, tg, fg in rows:
        print(
            f"| {rho:g} | {T:.3f} | {'yes' if fb else 'no'} | {mg:.3g} | "
            f"{pts:,} | {sp:.2g} | {tg:.3f} | {'yes' if fg else 'no'} |"
        )


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's choice)")
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    print(
        f"load average before: {os.getloadavg()[0]:.2f} (2 cores); casadi {ca.__version__}, torch {torch.__version__}"
    )
    mods, (lo, hi) = models(args.quick)
    grid_throughput(mods, lo, hi, args.repeats, args.quick)
    ipopt_rate(mods, lo, hi, max(1, args.repeats - 1), args.quick)
    whole_audit(mods, lo, hi)
    needle(args.quick)
    print(f"\nload average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
