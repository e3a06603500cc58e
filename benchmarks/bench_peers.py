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
40000 near the limit cycle); stage 2 shapes the level set ``{W <= 2.8}`` (points with ``J <=
16`` below it, with ``J >= 25`` above it) with the hinge on ``Vdot`` where ``W <= 2.8 + 0.09``.
Float32 Adam, one thread, fixed seeds. The verifier then proves the largest level of the
float64 network; training and certification times are reported apart.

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

from lyapcert.verify import certify, from_onnx, from_torch, largest_sublevel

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
def vdp_np(X: np.ndarray) -> np.ndarray:
    return np.stack([-X[:, 1], X[:, 0] - (1 - X[:, 0] ** 2) * X[:, 1]], -1)


def rk4(f, X: np.ndarray, dt: float) -> np.ndarray:
    k1 = f(X)
    k2 = f(X + 0.5 * dt * k1)
    k3 = f(X + 0.5 * dt * k2)
    k4 = f(X + dt * k3)
    return X + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def cost_to_go(X: np.ndarray, dt: float = 0.01, horizon: float = 40.0, blow: float = 8.0) -> np.ndarray:
    """``J = int |x(t)|^2 dt`` along the reversed Van der Pol (trapezoid on RK4 steps, the tail by
    the linearisation's ``x^T P x``); ``inf`` where the trajectory leaves ``|x| <= blow``."""
    X, J, alive = X.copy(), np.zeros(len(X)), np.ones(len(X), dtype=bool)
    for _ in range(int(horizon / dt)):
        Xa = X[alive]
        Xn = rk4(vdp_np, Xa, dt)
        q1 = (Xn**2).sum(-1)
        J[alive] += 0.5 * dt * ((Xa**2).sum(-1) + q1)
        X[alive] = Xn
        out = np.zeros(len(X), dtype=bool)
        out[alive] = q1 > blow**2
        J[out], alive = np.inf, alive & ~out
    P = np.array([[1.5, -0.5], [-0.5, 1.0]])
    J[alive] += np.einsum("ij,jk,ik->i", X[alive], P, X[alive])
    return J


def limit_cycle(dt: float = 0.001) -> np.ndarray:
    """Points of the Van der Pol limit cycle (the forward system, integrated onto it)."""

    def fwd(X):
        return np.stack([X[:, 1], -X[:, 0] + (1 - X[:, 0] ** 2) * X[:, 1]], -1)

    X = np.array([[2.0, 0.0]])
    for _ in range(30000):
        X = rk4(fwd, X, dt)
    pts = []
    for _ in range(6700):
        X = rk4(fwd, X, dt)
        pts.append(X[0].copy())
    return np.array(pts)


class LearnedV(torch.nn.Module):
    """``W(x) = N(x) - N(0)``, ``N`` a 2 x 30 tanh network: what the verifier is given."""

    def __init__(self) -> None:
        super().__init__()
        self.net = torch.nn.Sequential(
            torch.nn.Linear(2, 30), torch.nn.Tanh(), torch.nn.Linear(30, 30), torch.nn.Tanh(), torch.nn.Linear(30, 1)
        )
        self.register_buffer("zero", torch.zeros(1, 2))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return (self.net(x) - self.net(self.zero))[:, 0]


def vdp_torch(x: torch.Tensor) -> torch.Tensor:
    return torch.stack([-x[:, 1], x[:, 0] - (1 - x[:, 0] ** 2) * x[:, 1]], -1)


def v_and_vdot(model: LearnedV, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    x = x.clone().requires_grad_(True)
    v = model(x)
    (g,) = torch.autograd.grad(v.sum(), x, create_graph=True)
    return v, (g * vdp_torch(x)).sum(-1)


def train_learned_v(steps1: int, steps2: int, seed: int = 0) -> tuple[LearnedV, dict[str, float]]:
    """The two training stages of the module docstring; returns the model and the seconds."""
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    cyc = limit_cycle()
    U = rng.uniform(VDP_BOX[0], VDP_BOX[1], (60000, 2))
    C = cyc[rng.integers(0, len(cyc), 40000)] + rng.normal(0, 0.08, (40000, 2))
    X = np.concatenate([U, C])
    J = cost_to_go(X)
    t_data = time.perf_counter() - t0
    torch.manual_seed(seed)
    model = LearnedV()
    Xt = torch.tensor(X, dtype=torch.float32)
    Jc = torch.tensor(np.minimum(J, 25.0), dtype=torch.float32)
    T = torch.log1p(Jc)
    t1 = time.perf_counter()
    _stage1(model, Xt, Jc, T, torch.tensor(J < 25.0), steps1)
    t2 = time.perf_counter()
    _stage2(model, Xt, Jc, T, torch.tensor(J <= 16.0), torch.tensor(J >= 25.0), steps2)
    t3 = time.perf_counter()
    return model, {"data": t_data, "stage 1": t2 - t1, "stage 2": t3 - t2, "total": t3 - t0}


def _stage1(model, X, Jc, T, inside, steps: int) -> None:
    """Fit ``log(1 + J)`` and its decay rate ``-|x|^2 / (1 + J)`` (residual and hinge)."""
    Xin, Jin = X[inside], Jc[inside]
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, steps, eta_min=1e-5)
    for _ in range(steps):
        i, j = torch.randint(0, len(X), (4096,)), torch.randint(0, len(Xin), (4096,))
        fit = ((model(X[i]) - T[i]) ** 2).mean()
        _, vd = v_and_vdot(model, Xin[j])
        q = (Xin[j] ** 2).sum(-1)
        rate = -q / (1 + Jin[j])
        loss = (
            fit
            + 0.3 * (((vd - rate) / (q + 0.05)) ** 2).mean()
            + 3.0 * ((torch.relu(vd - 0.3 * rate) / (q + 0.05)) ** 2).mean()
        )
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()


def _stage2(model, X, Jc, T, inner, outer, steps: int, level: float = 2.8, m: float = 0.03) -> None:
    """Shape ``{W <= level}``: points with small ``J`` below it, large ``J`` above it, ``Vdot``
    well below 0 where ``W <= level + 3 m``."""
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, steps, eta_min=1e-5)
    for _ in range(steps):
        i = torch.randint(0, len(X), (8192,))
        v, vd = v_and_vdot(model, X[i])
        q = (X[i] ** 2).sum(-1)
        loss = 0.1 * ((v - T[i]) ** 2).mean()
        for sel, gap in ((inner[i], torch.relu(v - (level - m))), (outer[i], torch.relu((level + m) - v))):
            if sel.any():
                loss = loss + 10 * (gap[sel] ** 2).mean()
        rel = (v.detach() <= level + 3 * m) & (q > 0.0025)
        if rel.any():
            loss = loss + 30 * ((torch.relu(vd + 0.3 * q / (1 + Jc[i])) / (q + 0.05))[rel] ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()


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
    model, secs = train_learned_v(steps1, steps2)
    t0 = time.perf_counter()
    V = from_torch(model, 2, name="learned_V", check_box=VDP_BOX, check_points=20000)
    t_conv = time.perf_counter() - t0
    rep = largest_sublevel(V, vdp_field(), VDP_BOX, time_limit=tl)
    train = ", ".join(f"{k} {v:.0f} s" for k, v in secs.items())
    rows.append(
        sublevel_row(
            "VdP, learned 2 x 30 tanh V (lyapcert)",
            rep,
            f"true region 13.72; training {train}; conversion and its check at 20000 points "
            f"{t_conv:.2f} s; {sampled_check(V, vdp_field(), rep)}; {LYZNET}",
        )
    )
    rows.append(onnx_row(model, tl))


def onnx_row(model: LearnedV, tl: float) -> str:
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
