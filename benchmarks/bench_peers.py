"""The peers' own benchmarks, certified by lyapcert: regions of attraction and box certificates.

    python benchmarks/bench_peers.py              # all rows (training the 2 x 30 tanh V takes ~3 min)
    python benchmarks/bench_peers.py --quick      # shorter training, smaller budgets
    python benchmarks/bench_peers.py --no-train   # skip the learned V

Systems (``/work/shared/benchmarks/peer-systems.md``; the equations checked against the peers'
sources, see the notes printed at the end):

* LyZNet's reversed Van der Pol, mu = 1: ``x1' = -x2, x2' = x1 - (1 - x1^2) x2``. Its region of
  attraction is the inside of the limit cycle, area 13.72. Rows: the quadratic ``V`` of ``A^T P
  + P A = -I`` (the box certificate of main, then the largest sublevel set, beside the level
  sampled on a 801 x 801 grid), and a learned 2 x 30 tanh ``V`` (below), given to the verifier
  as a plain ``torch.nn.Module`` through :func:`lyapcert.verify.from_torch`, and again as an ONNX
  file (float32) through :func:`lyapcert.verify.from_onnx`.
* fossil's ``poly_1`` (3-D polynomial) with ``V = |x|^2``: the box ``[-1, 1]^3`` and the largest
  sublevel set in ``[-3, 3]^3`` (analytically ``c* = 7.464``).
* fossil's ``hi_ord_4`` (4-D linear, stiff; ``cond(P) = 1.8e5``) with the Lyapunov-equation
  ``V``: the box ``[-2, 2]^4`` minus the default ball, with the second-order form (default for an
  ill-conditioned quadratic) and without it, and the largest sublevel set (``r_min = 1e-3``:
  ``V`` grows only like ``1.3e-4 x4^2`` along ``x4``, so ``{V <= c}`` fits the box only for
  ``c < 5.0e-4`` and the ball must lie below that).

**The learned V.** ``W(x) = N(x) - N(0)`` with ``N`` a 2 x 30 tanh network (LyZNet's size). Its
target is ``log(1 + J(x))``, ``J(x) = int_0^inf |x(t)|^2 dt`` along the trajectory from ``x``
(RK4, ``dt = 0.01``, 40 s; ``J = inf`` outside the region of attraction), clipped at ``J = 25``:
for the exact ``J``, ``d/dt log(1 + J) = -|x|^2 / (1 + J) < 0``, and its level sets fill the
region of attraction as the level grows. Stage 1 fits the target plus that decay rate (a
Zubov-type residual and a hinge on ``Vdot``) on 100000 samples (60000 uniform in the box,
40000 near the boundary of the simulated region); stage 2 shapes the level set ``{W <= 2.8}`` (points with ``J <=
16`` below it, with ``J >= 25`` above it) with the hinge on ``Vdot`` where ``W <= 2.8 + 0.09``.
Float32 Adam, one thread, fixed seeds. The verifier then proves the largest level of the
float64 network; training and certification times are reported apart. The training is
:func:`lyapcert.fit_certificate` (``energy="network"``) with the options of :data:`LEARNED_V`,
which keep this benchmark's level 2.8 (the package's defaults shape a higher level, see
``docs/verification/fit-certificate.md``).

The peers' figures are theirs, from their papers (as listed in peer-systems.md), on their
machines and with their verifiers (dReal). This machine has 2 shared cores; the load average is
printed.
"""

from __future__ import annotations

import argparse
import io
import os
import time

import casadi as ca
import numpy as np
import torch
from scipy.linalg import solve_continuous_lyapunov

from lyapcert.given.fit import fit_certificate, verifier_energy
from lyapcert.verify import certify, from_onnx, largest_sublevel

VDP_BOX = ([-2.5, -3.2], [2.5, 3.2])
VDP_ROA_AREA = 13.72
LYZNET = "LyZNet (theirs): 2 x 30 tanh V, dReal, area >= 13.10 in ~970 s"


# ------------------------------------------------------------------ systems
def vdp_field() -> ca.Function:
    x = ca.SX.sym("x", 2)
    return ca.Function("vdp", [x], [ca.vertcat(-x[1], x[0] - (1 - x[0] ** 2) * x[1])])


def quadratic(P: np.ndarray) -> ca.Function:
    x = ca.SX.sym("x", P.shape[0])
    return ca.Function("V", [x], [ca.bilin(ca.DM(P), x, x)])


def linear(A: np.ndarray) -> ca.Function:
    x = ca.SX.sym("x", A.shape[0])
    return ca.Function("f", [x], [ca.mtimes(ca.DM(A), x)])


def poly_1() -> tuple[ca.Function, ca.Function]:
    x = ca.SX.sym("x", 3)
    f = ca.vertcat(-(x[0] ** 3) - x[0] * x[2] ** 2, -x[1] - x[0] ** 2 * x[1], -x[2] + 3 * x[0] ** 2 * x[2] - 3 * x[2])
    return ca.Function("V", [x], [ca.dot(x, x)]), ca.Function("poly_1", [x], [f])


def hi_ord_4() -> tuple[ca.Function, ca.Function, float]:
    A = np.array([[0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1], [-576, -2400, -4180, -3980.0]])
    P = solve_continuous_lyapunov(A.T, -np.eye(4))
    return quadratic(P), linear(A), float(np.linalg.cond(P))


# ------------------------------------------------------------------ the sampled level of a quadratic V
def sampled_level(V: ca.Function, f: ca.Function, box, r_min: float, m: int = 801) -> float:
    """The smallest ``V`` where ``Vdot >= 0`` (outside the ball) on an ``m x m`` grid of the box."""
    g1, g2 = np.linspace(box[0][0], box[1][0], m), np.linspace(box[0][1], box[1][1], m)
    P = np.stack(np.meshgrid(g1, g2), -1).reshape(-1, 2)
    P = P[np.linalg.norm(P, axis=1) > r_min]
    x = ca.SX.sym("x", 2)
    F = ca.Function("t", [x], [V(x), ca.dot(ca.gradient(V(x), x), f(x))]).map(P.shape[0])
    v, vd = (np.array(o).ravel() for o in F(P.T))
    return float(v[vd >= 0].min())


def sampled_check(V: ca.Function, f: ca.Function, rep, m: int = 200_000, seed: int = 5) -> str:
    """An independent look at a certified report: ``Vdot < 0`` at random points of ``{V <= c}``
    outside the ball, ``V > c`` on random points of the box's faces (float64, CasADi)."""
    if not rep.certified:
        return ""
    rng = np.random.default_rng(seed)
    lo, hi = np.array(rep.lo), np.array(rep.hi)
    P = rng.uniform(lo, hi, size=(m, lo.size))
    axis = rng.integers(0, lo.size, m // 10)
    F = rng.uniform(lo, hi, size=(m // 10, lo.size))
    F[np.arange(F.shape[0]), axis] = np.where(rng.random(F.shape[0]) < 0.5, lo[axis], hi[axis])
    x = ca.SX.sym("x", lo.size)
    T = ca.Function("t", [x], [V(x), ca.dot(ca.gradient(V(x), x), f(x))])
    v, vd = (np.array(o).ravel() for o in T.map(m)(P.T))
    vf = np.array(T.map(F.shape[0])(F.T)[0]).ravel()
    inside = (v <= rep.c) & (np.linalg.norm(P, axis=1) >= rep.r_min)
    bad = int((vd[inside] >= 0).sum() + (vf <= rep.c).sum())
    return f"sampled check: {inside.sum()} points of the set, {F.shape[0]} of the faces, {bad} violations"


# ------------------------------------------------------------------ the learned V
#: The learned V's training as this benchmark ran it before it moved into the package
#: (lyapcert.given, energy="network"): the level shaped at 2.8 between J = 16 and J = 25.
LEARNED_V = {"energy": "network", "hidden": [30, 30], "j_inner": 16.0, "j_clip": 25.0, "level": 2.8}


# ------------------------------------------------------------------ rows
def area_text(rep) -> str:
    v = rep.volume
    return f"{v['estimate']:.4g} [{v['lower']:.4g}, {v['upper']:.4g}]"


def sublevel_row(name: str, rep, extra: str = "") -> str:
    proof_s = rep.seconds - rep.timings.get("volume", 0.0)
    if not rep.certified:
        return f"| {name} | {rep.verdict} | | | {rep.seconds:.1f} | {extra} |"
    return (
        f"| {name} | c = {rep.c:.5g} (refuted from {rep.c_refuted:.5g}) | {area_text(rep)} | "
        f"{rep.boxes['evaluated']} | {proof_s:.1f} + {rep.timings.get('volume', 0.0):.1f} | {extra} |"
    )


def box_row(name: str, rep, extra: str = "") -> str:
    return (
        f"| {name} | {rep.verdict} | box {rep.lo} .. {rep.hi} minus B({rep.r_min:.3g}) | {rep.boxes['evaluated']} | "
        f"{rep.seconds:.1f} | {extra} |"
    )


def run_vdp_quadratic(rows: list[str], tl: float) -> None:
    A = np.array([[0.0, -1.0], [1.0, -1.0]])
    V, f = quadratic(solve_continuous_lyapunov(A.T, -np.eye(2))), vdp_field()
    rep = certify(V, f, domain=([-0.816] * 2, [0.816] * 2), time_limit=tl)
    rows.append(box_row("VdP, quadratic V, box certificate (main)", rep, "inscribed {V <= 0.555}: area 1.56"))
    box = ([-3.0, -3.0], [3.0, 3.0])
    rep = largest_sublevel(V, f, box, time_limit=tl)
    sampled = sampled_level(V, f, box, rep.r_min)
    rows.append(
        sublevel_row(
            "VdP, quadratic V, largest sublevel set in [-3, 3]^2",
            rep,
            f"sampled level {sampled:.5g}: c is {100 * rep.c / sampled:.2f}% of it; " + sampled_check(V, f, rep),
        )
    )


def run_vdp_learned(rows: list[str], tl: float, quick: bool) -> None:
    steps1, steps2 = (3000, 1500) if quick else (8000, 3000)
    res = fit_certificate(vdp_field(), VDP_BOX, steps=steps1, shape_steps=steps2, proof={"time_limit": tl}, **LEARNED_V)
    rep, secs = res.report, res.timings
    train = ", ".join(f"{k} {secs[k]:.0f} s" for k in ("simulation", "stage 1", "stage 2"))
    rows.append(
        sublevel_row(
            "VdP, learned 2 x 30 tanh V (lyapcert.fit_certificate, energy='network')",
            rep,
            f"true region 13.72; training {train}; "
            f"{sampled_check(verifier_energy(res.energy, *map(np.array, VDP_BOX)), vdp_field(), rep)}; {LYZNET}",
        )
    )
    rows.append(onnx_row(res.energy, tl))


def onnx_row(model: torch.nn.Module, tl: float) -> str:
    """The same learned V saved as ONNX (float32, torch's exporter, as a peer would hand it
    over) and read back with :func:`lyapcert.verify.from_onnx`: the same weights, so the same level."""
    try:
        import onnx
    except ImportError:
        return "| VdP, learned V read from ONNX | skipped: the export extra (onnx) is not installed | | | | |"
    buf = io.BytesIO()
    torch.onnx.export(
        model.float().eval(),
        torch.zeros(1, 2),
        buf,
        dynamo=False,
        input_names=["x"],
        output_names=["V"],
        dynamic_axes={"x": {0: "N"}},
    )
    proto = onnx.load_from_string(buf.getvalue())
    t0 = time.perf_counter()
    V = from_onnx(proto, name="learned_V_onnx", check_box=VDP_BOX, check_points=2000)
    t_conv = time.perf_counter() - t0
    rep = largest_sublevel(V, vdp_field(), VDP_BOX, time_limit=tl)
    return sublevel_row(
        "VdP, the learned V read from an ONNX file (float32)",
        rep,
        f"ops {sorted({n.op_type for n in proto.graph.node})}; "
        f"conversion and its check against ONNX Runtime at 2000 points {t_conv:.2f} s",
    )


def run_fossil(rows: list[str], tl: float, quick: bool) -> None:
    V, f = poly_1()
    rows.append(box_row("fossil poly_1, V = |x|^2", certify(V, f, domain=([-1.0] * 3, [1.0] * 3), time_limit=tl)))
    rep = largest_sublevel(V, f, ([-3.0] * 3, [3.0] * 3), time_limit=tl)
    rows.append(sublevel_row("fossil poly_1, V = |x|^2, largest sublevel set in [-3, 3]^3", rep, "analytic c* = 7.464"))
    V, f, cond = hi_ord_4()
    box4 = ([-2.0] * 4, [2.0] * 4)
    rows.append(
        box_row(
            "fossil hi_ord_4, Lyapunov-equation V",
            certify(V, f, domain=box4, time_limit=tl),
            f"cond(P) = {cond:.3g}; second-order form (auto)",
        )
    )
    budget = 200_000 if quick else 3_000_000
    rows.append(
        box_row(
            "fossil hi_ord_4, first-order bounds only",
            certify(V, f, domain=box4, time_limit=min(tl, 60.0), max_boxes=budget, second_order=False),
            "second_order=False (main's bounds)",
        )
    )
    rep = largest_sublevel(V, f, box4, r_min=1e-3, time_limit=tl)
    rows.append(
        sublevel_row(
            "fossil hi_ord_4, largest sublevel set in [-2, 2]^4 (r_min = 1e-3)",
            rep,
            "min V on the box boundary is 5.0e-4 (the x4 direction)",
        )
    )


NOTES = """notes:
- LyZNet's figure is theirs (peer-systems.md): a verified sublevel region of area >= 13.10 for a learned
  2 x 30 tanh V with dReal, in about 970 s, on their machine. Ours: certification seconds are the search
  plus the twin check ('+' the volume computation), training apart.
- fossil: poly_1 here is benchmarks_lyap.poly_1 (fossil's domain there is the ball |x| <= 10 and it learns a
  V with 5 square neurons); hi_ord_4 is fossil's *barrier-certificate* benchmark (benchmarks_bc, domain the
  ball |x| <= 2); the Lyapunov-equation V and the boxes are ours. peer-systems.md lists no timings of fossil's.
- A sublevel certificate proves {V <= c} in the box forward invariant with V > 0 and Vdot < 0 on it minus
  B(r_min), V > c on the box's boundary and V < c on B(r_min): every trajectory from it enters B(r_min).
  Area: estimate [proved lower, proved upper]."""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="shorter training and budgets")
    ap.add_argument("--no-train", action="store_true", help="skip the learned Van der Pol V")
    ap.add_argument("--time-limit", type=float, default=120.0, help="certification budget per row (s)")
    ap.add_argument("--threads", type=int, default=1, help="torch threads")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    rows = ["| system and V | result | area / volume | boxes | seconds | notes |", "|---|---|---|---|---|---|"]
    run_vdp_quadratic(rows, args.time_limit)
    if not args.no_train:
        run_vdp_learned(rows, args.time_limit, args.quick)
    run_fossil(rows, args.time_limit, args.quick)
    print("\n".join(rows))
    print(NOTES)
    print(f"load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
