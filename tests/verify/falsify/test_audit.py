"""lyapcert.verify.audit: planted violations it must find (each in the region it lies in),
correct certificates it must pass, and the report, CLI and failure accounting."""

from __future__ import annotations

import json
import math

import casadi as ca
import numpy as np
import pytest
import torch
from scipy.linalg import solve_continuous_lyapunov

from lyapcert.dynamics import StableDynamics
from lyapcert.energies import Energy, EnergyProperties, make
from lyapcert.errors import DimensionError, InvalidInputError, UnknownNameError
from lyapcert.verify import VERDICT_FOUND, VERDICT_NONE, AuditReport, Box, audit, domain_from_demos
from lyapcert.cli.audit import domain_for_run, main_audit

# small budgets: the whole file must stay well under a minute
SMALL = dict(budget=4000, top_k=3, random_starts=3, sphere_samples=400, far_directions=400)
BOX = ([-1.0, -1.0], [1.0, 1.0])


@pytest.fixture(scope="module", autouse=True)
def one_torch_thread():
    """One torch thread: torch's two threads slow down badly when another process holds a
    core of a 2-core machine, and one thread keeps the file's time predictable."""
    old = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(old)


def sx():
    return ca.SX.sym("x", 2)


def quadratic_V():
    x = sx()
    return ca.Function("V", [x], [ca.dot(x, x)])


def no_verified(report: AuditReport) -> bool:
    return "verified" not in report.to_text().lower() and "verified" not in json.dumps(report.to_json()).lower()


# =============================================================== planted violations
def test_wedge_decrease_counterexamples_lie_in_the_wedge():
    """V = |x|^2, f = -x + 20 w(x) x with w > 0 only within 30 deg of direction u: Vdot > 0
    exactly where 20 w > 1, a wedge of half-angle ~23.6 deg around u."""
    x = sx()
    phi = 0.7
    u = ca.DM([math.cos(phi), math.sin(phi)])
    w = ca.fmax(0, ca.dot(x, u) / ca.norm_2(x) - math.cos(math.radians(30)))
    f = ca.Function("f", [x], [-x + 20 * w * x])
    rep = audit(quadratic_V(), f, domain=BOX, **SMALL)
    assert rep.verdict == VERDICT_FOUND and no_verified(rep)
    dec = rep.results["decrease"]
    assert dec.n_counterexamples > 0 and dec.grid_violations > 0 and dec.margin > 0
    half = math.degrees(math.acos(math.cos(math.radians(30)) + 1 / 20))
    for c in dec.counterexamples:
        p = np.array(c.point)
        angle = math.degrees(abs(math.atan2(p[1], p[0]) - phi))
        assert angle < half + 1e-6, f"decrease counterexample outside the wedge: {c}"
        assert np.linalg.norm(p) >= rep.r_min * (1 - 1e-12) and c.value > 0
    # only the decrease condition is violated
    assert {k for k, r in rep.results.items() if r.n_counterexamples} == {"decrease"}


SPURIOUS_B = 1.95  # the planted SOS of tests/test_wsaqf_sos.py: a t^2 - b t^3 + c t^4 along x1


def planted_sos():
    V = make("sos", 2)
    Q = np.eye(V.size)
    Q[0, 2] = Q[2, 0] = -SPURIOUS_B / 2
    with torch.no_grad():
        V.L.copy_(torch.as_tensor(np.linalg.cholesky(Q - V.eps * np.eye(V.size))))
    return V


def test_sos_spurious_minimum_found_as_critical_point():
    V = planted_sos()
    x = sx()
    f = ca.Function("f", [x], [-x])  # lyapcert energy, casadi field: the mixed path
    rep = audit(V, f, domain=([-1.5, -1.5], [1.5, 1.5]), **SMALL)
    disc = math.sqrt(9 * SPURIOUS_B**2 - 32)
    t_min, t_saddle = (3 * SPURIOUS_B + disc) / 8, (3 * SPURIOUS_B - disc) / 8
    pts = np.array([c.point for c in rep.results["critical_point"].counterexamples])
    assert pts.size, rep.to_text()
    assert np.min(np.linalg.norm(pts - [t_min, 0.0], axis=1)) < 1e-6
    assert np.min(np.linalg.norm(pts - [t_saddle, 0.0], axis=1)) < 1e-6
    for c in rep.results["critical_point"].counterexamples:  # re-checked with the torch energy
        g = V.grad(torch.tensor([c.point], dtype=torch.float64))
        assert float(g.norm()) == pytest.approx(c.value, abs=1e-15) and c.value < 1e-9
    assert not rep.results["positivity"].n_counterexamples  # V is positive definite all the same


def needle_field(c, amplitude=1.04, width=0.1):
    """f = -x + a exp(-|x-c|^2/s^2) x: Vdot / |x|^2 = 2 (a e^{..} - 1) for V = |x|^2, positive
    only within s sqrt(ln a) ~ 0.0198 of c (0.7% of the box diameter) on a broad hump."""
    x = sx()
    d = x - ca.DM(c)
    return ca.Function("f", [x], [-x + amplitude * ca.exp(-ca.dot(d, d) / width**2) * x])


def test_needle_missed_by_coarse_grid_found_by_local_search():
    c = np.array([0.55, 0.35])  # midway between nodes of the 21 x 21 grid (spacing 0.1)
    f = needle_field(c)
    coarse = dict(SMALL, budget=441)
    grid_only = audit(quadratic_V(), f, domain=BOX, local=False, adaptive_rounds=0, **coarse)
    assert grid_only.grid["resolution"] == [21, 21]
    assert grid_only.results["decrease"].n_counterexamples == 0
    assert grid_only.verdict == VERDICT_NONE and grid_only.results["decrease"].margin < -0.3
    adaptive = audit(quadratic_V(), f, domain=BOX, local=False, **coarse)  # the adaptive rounds alone find it
    assert adaptive.results["decrease"].n_counterexamples >= 1 and adaptive.adaptive["points"] == 8 * 44
    both = audit(quadratic_V(), f, domain=BOX, adaptive_rounds=0, **coarse)
    dec = both.results["decrease"]
    assert dec.n_counterexamples >= 1 and both.verdict == VERDICT_FOUND
    assert all(np.linalg.norm(np.array(k.point) - c) < 0.0198 for k in dec.counterexamples)
    assert dec.counterexamples[0].source == "local"


def plant_vanishing_lambda(V, radius):
    """As tests/energies/test_ref.py: omega = alpha = 1, beta = -radius, so that the
    paper-faithful REF has lambda = 5 tanh(r - radius) = 0 on the sphere |x| = radius."""
    with torch.no_grad():
        w, b = V.direction_nets.weights[-1], V.direction_nets.biases[-1]
        w.zero_()
        b.zero_()
        b[2].fill_(-radius)


def test_paper_ref_with_vanishing_lambda_found_on_its_sphere():
    radius = 0.5
    torch.manual_seed(0)
    V = make("ref_paper", 2)
    plant_vanishing_lambda(V, radius)
    model = StableDynamics(V, hidden=[16, 16])
    rep = audit(V, model, domain=BOX, **SMALL)
    assert rep.grid["backend"] == "torch"
    hits = rep.results["positivity"].counterexamples + rep.results["critical_point"].counterexamples
    assert hits, rep.to_text()
    # V = 25 tanh(r - radius)^2 r^2 along every ray: critical where lambda = 0 (r = radius, V = 0)
    # and where lambda + r lambda' = 0, tanh(r - radius) + r sech(r - radius)^2 = 0: the
    # sphere of the rays' maxima inside it (r ~ 0.255), found since the adaptive rounds
    from scipy.optimize import brentq

    r_max = brentq(lambda r: math.tanh(r - radius) + r / math.cosh(r - radius) ** 2, 0.01, radius - 0.01)
    for c in hits:
        r = np.linalg.norm(c.point)
        assert min(abs(r - radius), abs(r - r_max)) < 1e-3, (c, r_max)
        assert c.condition == "critical_point" or abs(r - radius) < 1e-3  # V <= 0 only on the sphere
    # the projection's guard is active there too, and the field no longer decreases V
    assert rep.results["guard"].n_counterexamples and rep.results["decrease"].n_counterexamples
    # the default REF with the same planted weights is fine
    W = make("ref", 2)
    plant_vanishing_lambda(W, radius)
    ok = audit(W, None, domain=BOX, **SMALL)
    assert ok.verdict == VERDICT_NONE, ok.to_text()


def test_local_positivity_failure_inside_the_ball():
    """V = |x|^4 - rho^2 |x|^2 is negative only for |x| < rho < r_min: the positivity search
    (outside the ball) sees nothing, the local check inside the ball does."""
    x = sx()
    rho = 0.02
    r2 = ca.dot(x, x)
    V = ca.Function("V", [x], [r2 * r2 - rho**2 * r2])
    rep = audit(V, None, domain=BOX, **SMALL)
    assert rep.r_min == pytest.approx(0.01 * math.sqrt(8))
    assert rep.results["positivity"].n_counterexamples == 0
    loc = rep.results["local_positivity"]
    assert loc.n_counterexamples and loc.extra["c"] < 0
    assert all(np.linalg.norm(c.point) < rho for c in loc.counterexamples)
    assert "decrease" not in rep.conditions  # no field: energy conditions only


def test_equilibrium_and_growth_violations():
    x = sx()
    # positive definite, but falls back to 0 far out: not radially unbounded
    bounded = ca.Function("V", [x], [ca.dot(x, x) * ca.exp(-ca.dot(x, x) / 4)])
    shifted = ca.Function("f", [x], [-x + ca.DM([1e-3, 0.0])])
    rep = audit(bounded, shifted, domain=BOX, **SMALL)
    assert rep.results["equilibrium"].n_counterexamples == 1
    assert rep.results["equilibrium"].counterexamples[0].value == pytest.approx(1e-3)
    grow = rep.results["growth"]
    assert grow.n_counterexamples and grow.extra["min_V_far"] < grow.extra["Vmax_on_box"]


# =============================================================== correct certificates
def test_linear_system_with_lyapunov_equation_certificate_passes_casadi_only():
    A = np.array([[-1.0, 2.0], [-3.0, -1.5]])
    P = solve_continuous_lyapunov(A.T, -np.eye(2))
    x = sx()
    V = ca.Function("V", [x], [x.T @ P @ x])
    f = ca.Function("f", [x], [A @ x])
    rep = audit(V, f, domain=Box(lo=[-2.0, -1.0], hi=[1.0, 3.0]), **SMALL)
    assert rep.verdict == VERDICT_NONE, rep.to_text()
    assert rep.grid["backend"].startswith("casadi") and "torch" not in rep.energy + rep.field
    assert rep.results["decrease"].margin < 0 and rep.results["positivity"].margin < 0
    assert rep.results["local_positivity"].extra["c"] == pytest.approx(np.linalg.eigvalsh(P).min(), rel=1e-3)
    assert rep.local["solves"] == rep.local["successes"] + rep.local["failures"] > 0
    assert no_verified(rep) and rep.verdict == "no counterexample found by falsification (not a proof)"
    text = json.dumps(rep.to_json())
    again = AuditReport.from_json(json.loads(text))
    assert again.to_json() == rep.to_json() and again.verdict == rep.verdict


@pytest.fixture(scope="module")
def trained_ref():
    from lyapcert.data import load_lasa
    from lyapcert.fit.pipeline import fit_model

    demos = load_lasa("Angle", downsample=10)
    run = fit_model(demos, "ref", field_options={"hidden": [64, 64]}, epochs=150, progress=False)
    return run


def test_trained_ref_model_has_no_counterexample(trained_ref):
    run = trained_ref
    rep = audit(run.model.energy, run.model, domain=domain_from_demos(run.demos), **SMALL)
    for name in ("decrease", "critical_point", "guard", "positivity", "local_positivity"):
        assert rep.results[name].n_counterexamples == 0, rep.to_text()
    assert rep.verdict == VERDICT_NONE and no_verified(rep)
    # the guard stays far away even at the ball: |gradV|^2 >> 1e-12 (log10 ratio well below 0)
    assert rep.results["guard"].margin < -6
    assert rep.results["decrease"].extra["search"].startswith("the smooth piece of Eq. 5")
    assert rep.grid["twin_max_rel_diff"] < 1e-8
    # a FittedModel carries its data: the domain defaults to its demonstrations' box
    rep2 = audit(run, **dict(SMALL, top_k=0, random_starts=0))
    np.testing.assert_allclose(rep2.lo, domain_from_demos(run.demos)[0])


# =============================================================== accounting and errors
def test_ipopt_failures_are_counted_not_raised():
    A = np.array([[-1.0, 2.0], [-3.0, -1.5]])
    P = solve_continuous_lyapunov(A.T, -np.eye(2))
    x = sx()
    V, f = ca.Function("V", [x], [x.T @ P @ x]), ca.Function("f", [x], [A @ x])
    for mode in ("loop", "thread"):
        rep = audit(V, f, domain=BOX, max_iter=1, local_mode=mode, **SMALL)
        loc = rep.local
        assert loc["failures"] > 0 and loc["solves"] == loc["successes"] + loc["failures"]
        per = sum(r.solver_successes + r.solver_failures for r in rep.results.values())
        assert per == loc["solves"]
        if mode == "loop":
            assert loc["statuses"].get("Maximum_Iterations_Exceeded", 0) > 0
        assert rep.verdict == VERDICT_NONE  # a failed start is no counterexample


def test_errors_are_clear():
    V = quadratic_V()
    with pytest.raises(InvalidInputError, match="needs a domain"):
        audit(V, None)
    with pytest.raises(UnknownNameError, match="unknown audit option"):
        audit(V, None, domain=BOX, budgett=10)
    x3 = ca.SX.sym("x", 3)
    with pytest.raises(DimensionError, match="dimension"):
        audit(V, ca.Function("f", [x3], [-x3]), domain=BOX)
    x = sx()
    with pytest.raises(DimensionError, match="scalar"):
        audit(ca.Function("V", [x], [x]), None, domain=BOX)
    with pytest.raises(InvalidInputError, match="lo < hi"):
        audit(V, None, domain=([1, 1], [-1, -1]))
    with pytest.raises(InvalidInputError, match="needs a field"):
        audit(V, None, domain=BOX, conditions=["decrease"])


class HandQuadratic(Energy):
    """A user's own energy subclass: V = x^T diag(1, 4) x."""

    properties = EnergyProperties(True, True, True, True, True, "Cinf")

    def __init__(self):
        super().__init__(2)

    def _energy(self, x):
        return x[:, 0] ** 2 + 4 * x[:, 1] ** 2

    def _casadi(self, x):
        return x[0] ** 2 + 4 * x[1] ** 2


class RotatingField:
    """Any object with to_casadi(x): a stable spiral."""

    dim = 2

    def to_casadi(self, x):
        return ca.vertcat(-x[0] + 0.5 * x[1], -0.5 * x[0] - x[1])


def test_user_energy_subclass_and_duck_typed_field():
    rep = audit(HandQuadratic(), RotatingField(), domain=BOX, conditions=["positivity", "decrease", "critical_point"], **SMALL)
    assert rep.conditions == ["positivity", "decrease", "critical_point"]
    # Vdot = -2 x1^2 - 8 x2^2 - 3 x1 x2 < 0: no counterexample
    assert rep.verdict == VERDICT_NONE, rep.to_text()


def test_plot_save_and_reload(tmp_path):
    x = sx()
    f = ca.Function("f", [x], [-x + 3 * ca.fmax(0, x[0] - 0.5) * x])
    rep = audit(quadratic_V(), f, domain=BOX, **SMALL)
    assert rep.results["decrease"].n_counterexamples
    ax = rep.plot()
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any(t.startswith("decrease") for t in labels) and any("excluded ball" in t for t in labels)
    paths = rep.save(tmp_path)
    assert paths["json"].exists() and paths["figure"].stat().st_size > 1000
    again = AuditReport.from_json(json.loads(paths["json"].read_text()))
    again.plot()  # no model any more: points, ball and box only
    import matplotlib.pyplot as plt

    plt.close("all")


def test_cli_audit_writes_json_and_png(trained_ref, tmp_path, capsys):
    run = trained_ref
    run.save(tmp_path, figure=False)
    code = main_audit([str(tmp_path), "--budget", "2000", "--top-k", "2", "--random-starts", "2"])
    out = capsys.readouterr().out
    assert code == 0 and "audit box: bounding box of LASA 'Angle'" in out and VERDICT_NONE in out
    data = json.loads((tmp_path / "audit.json").read_text())
    assert data["verdict"] == VERDICT_NONE and (tmp_path / "audit.png").exists()
    # the LASA box of the run, in its coordinates, holds the training data
    lo, hi, _ = domain_for_run(run.info, 2)
    X, _ = run.demos.stacked(scaled=True)
    assert np.all(X >= lo) and np.all(X <= hi)
    # non-LASA data: the run's saved extent of its demonstrations, padded by the margin, is the
    # same box as the demonstrations' own bounding box
    info = dict(run.info, data="my_paths")
    for margin in (0.1, 0.25):
        lo, hi, rule = domain_for_run(info, 2, margin=margin)
        want_lo, want_hi = run.demos.bounding_box(scaled=True, margin=margin)
        np.testing.assert_array_equal(lo, want_lo)
        np.testing.assert_array_equal(hi, want_hi)
        assert "run's demonstrations" in rule
    # ... and a run that saved no box (older files): --box is required
    info = {k: v for k, v in info.items() if k != "data_box"}
    with pytest.raises(InvalidInputError, match="--box"):
        domain_for_run(info, 2)
    lo, hi, _ = domain_for_run(info, 2, box=[-1, -2, 1, 2])
    assert lo.tolist() == [-1, -2] and hi.tolist() == [1, 2]
    lo, hi, _ = domain_for_run(dict(info, scale=2.0, target=[1.0, 1.0]), 2, box=[-1, -1, 3, 3], data_units=True)
    assert lo.tolist() == [-1, -1] and hi.tolist() == [1, 1]


def test_growth_shell_moves_out_for_a_slowly_growing_energy():
    """V = 10 |x|^2 exp(-|x|^2) + 1e-4 |x|^2 is radially unbounded, but its far values exceed the box
    maximum (10/e at |x| = 1) only beyond ~270: the adaptive shell finds that; capping the shell at
    10x the farthest corner reports the growth proxy."""
    x = ca.SX.sym("x", 2)
    r2 = ca.dot(x, x)
    V = ca.Function("V", [x], [10 * r2 * ca.exp(-r2) + 1e-4 * r2])
    f = ca.Function("f", [x], [-x])
    box = (np.array([-1.0, -1.0]), np.array([1.0, 1.0]))
    rep = audit(V, f, domain=box, budget=2000, top_k=2, random_starts=2)
    g = rep.results["growth"]
    assert g.n_counterexamples == 0 and g.extra["far_factor_used"] == pytest.approx(1000.0)
    capped = audit(V, f, domain=box, budget=2000, top_k=2, random_starts=2, far_factor_max=10.0)
    assert capped.results["growth"].n_counterexamples > 0
