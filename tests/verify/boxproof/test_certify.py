"""lyapcert.verify.certify: sound (no box holding a planted violation is ever proved) and
complete where it should be (a stable linear system, a trained REF model), plus the report,
its JSON and figure, the options and the CLI."""

from __future__ import annotations

import json
import math

import casadi as ca
import numpy as np
import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st
from scipy.linalg import solve_continuous_lyapunov

from lyapcert.dynamics import StableDynamics
from lyapcert.energies import make
from lyapcert.errors import InvalidInputError, UnknownNameError
from lyapcert.verify import VERDICT_CERTIFIED, CertificateReport, certify, domain_from_demos
from lyapcert.cli.audit import main_audit
from lyapcert.verify.core.boxes import Boxes, BoxQueue, Leaves

BOX = ([-1.0, -1.0], [1.0, 1.0])


@pytest.fixture(scope="module", autouse=True)
def one_torch_thread():
    """As tests/test_verify.py: one torch thread keeps the time predictable on 2 busy cores."""
    old = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(old)


def sx(n=2):
    return ca.SX.sym("x", n)


def quadratic_V(n=2):
    x = sx(n)
    return ca.Function("V", [x], [ca.dot(x, x)])


def grid(lo, hi, m=201):
    axes = [np.linspace(a, b, m) for a, b in zip(lo, hi)]
    return np.stack([g.ravel() for g in np.meshgrid(*axes, indexing="ij")], axis=1)


def values(fn, P):
    return np.array(fn.map(P.shape[0])(P.T), dtype=float).ravel()


def assert_sound(rep, fn, condition, lo, hi, margin):
    """No leaf proved for ``condition`` holds a grid point where ``fn`` violates it by more
    than ``margin`` (a violation in real arithmetic, far beyond float64 rounding)."""
    P = grid(lo, hi)
    v = values(fn, P)
    bad = P[(v <= -margin) if condition == "positivity" else (v >= margin)]
    bad = bad[np.linalg.norm(bad, axis=1) >= rep.r_min]
    assert bad.shape[0] > 0, "the planted violation is not on the grid"
    hits = rep.proved_boxes_containing(bad, condition)
    assert hits.size == 0, f"{hits.size} proved boxes hold a planted violation of {condition}"
    return bad


# =============================================================== planted violations
def test_energy_with_a_negative_dip_is_refuted_never_proved():
    x = sx()
    c = ca.DM([0.45, -0.3])
    d = x - c
    expr = ca.dot(x, x) - 0.5 * ca.exp(-ca.dot(d, d) / 0.01)  # V < 0 on a small disc around c
    V = ca.Function("V", [x], [expr])
    rep = certify(V, None, domain=BOX, max_boxes=20000, time_limit=30)
    assert not rep.certified and rep.verdict.startswith("not certified") and rep.conditions == ["positivity"]
    bad = assert_sound(rep, V, "positivity", *BOX, margin=1e-9)
    assert rep.n_counterexamples > 0
    for cex in rep.counterexamples:
        assert cex.condition == "positivity" and cex.V <= 0
        assert float(values(V, np.array([cex.point]))[0]) <= 0
    # the counterexamples lie in the dip, and most of the domain is still proved
    P = np.array([cex.point for cex in rep.counterexamples])
    assert np.all(np.linalg.norm(P - np.array([0.45, -0.3]), axis=1) < 0.2)
    assert rep.proved_fraction["positivity"] > 0.9 and rep.fractions["refuted"] > 0
    assert bad.shape[0] > 10


def test_wedge_field_decrease_is_refuted_inside_the_wedge_only():
    """V = |x|^2, f = -x + 20 w(x) x (tests/test_verify.py): Vdot > 0 in a wedge around u."""
    x = sx()
    phi = 0.7
    u = ca.DM([math.cos(phi), math.sin(phi)])
    w = ca.fmax(0, ca.dot(x, u) / ca.norm_2(x) - math.cos(math.radians(30)))
    f = ca.Function("f", [x], [-x + 20 * w * x])
    rep = certify(quadratic_V(), f, domain=BOX, max_boxes=30000, time_limit=40)
    assert rep.verdict.startswith("not certified") and rep.routes["decrease"].startswith("Vdot < 0")
    vdot = ca.Function("vd", [x], [ca.dot(2 * x, -x + 20 * w * x)])
    assert_sound(rep, vdot, "decrease", *BOX, margin=1e-9)
    half = math.degrees(math.acos(math.cos(math.radians(30)) + 1 / 20))
    for cex in rep.counterexamples:
        assert cex.condition == "decrease" and cex.Vdot >= 0
        ang = math.degrees(abs(math.atan2(cex.point[1], cex.point[0]) - phi))
        assert ang < half + 1e-6 and np.linalg.norm(cex.point) >= rep.r_min
    assert rep.proved_fraction["positivity"] > 0.99
    assert 0.6 < rep.proved_fraction["decrease"] < 0.95


def test_needle_violation_is_never_proved():
    """The falsifier's needle (Vdot > 0 only within 0.02 of c, 0.7% of the box diameter)."""
    x = sx()
    c = np.array([0.55, 0.35])
    d = x - ca.DM(c)
    fx = -x + 1.04 * ca.exp(-ca.dot(d, d) / 0.1**2) * x
    f = ca.Function("f", [x], [fx])
    rep = certify(quadratic_V(), f, domain=BOX, max_boxes=20000, time_limit=30)
    assert not rep.certified
    vdot = ca.Function("vd", [x], [ca.dot(2 * x, fx)])
    assert_sound(rep, vdot, "decrease", *BOX, margin=1e-12)
    assert all(np.linalg.norm(np.array(k.point) - c) < 0.0198 for k in rep.counterexamples)
    # whatever is open or refuted sits at the needle
    for ob in rep.open_boxes:
        assert np.all(np.array(ob.lo) <= c + 0.05) and np.all(np.array(ob.hi) >= c - 0.05)


SPURIOUS_B = 1.95  # the planted SOS of tests/test_wsaqf_sos.py (and test_verify.py)


def test_sos_spurious_minimum_breaks_decrease_between_saddle_and_minimum():
    V = make("sos", 2)
    Q = np.eye(V.size)
    Q[0, 2] = Q[2, 0] = -SPURIOUS_B / 2
    with torch.no_grad():
        V.L.copy_(torch.as_tensor(np.linalg.cholesky(Q - V.eps * np.eye(V.size))))
    x = sx()
    f = ca.Function("f", [x], [-x])  # Vdot = -x . gradV > 0 where V falls outward
    rep = certify(V, f, domain=([-1.5, -1.5], [1.5, 1.5]), max_boxes=20000, time_limit=30)
    disc = math.sqrt(9 * SPURIOUS_B**2 - 32)
    t_min, t_saddle = (3 * SPURIOUS_B + disc) / 8, (3 * SPURIOUS_B - disc) / 8
    inner = np.stack([np.linspace(t_saddle + 1e-3, t_min - 1e-3, 50), np.zeros(50)], axis=1)
    assert rep.proved_boxes_containing(inner, "decrease").size == 0
    assert rep.verdict.startswith("not certified")
    assert any(c.condition == "decrease" and t_saddle - 0.05 < c.point[0] < t_min + 0.05 for c in rep.counterexamples)
    # V itself is positive definite: without the field, positivity is proved on the whole box
    assert certify(V, None, domain=([-1.5, -1.5], [1.5, 1.5]), max_boxes=20000, time_limit=30).certified


def test_eq9_route_never_proves_decrease_at_a_critical_point_of_V():
    """The projected field on the planted SOS: V > 0 at its spurious minimum and saddle, but
    gradV = 0 there, so Eq. 9 gives no decrease; the route must need |gradV|^2 > guard, and no
    box holding either critical point may be proved for the decrease."""
    V = make("sos", 2)
    Q = np.eye(V.size)
    Q[0, 2] = Q[2, 0] = -SPURIOUS_B / 2
    with torch.no_grad():
        V.L.copy_(torch.as_tensor(np.linalg.cholesky(Q - V.eps * np.eye(V.size))))
    torch.manual_seed(0)
    field = StableDynamics(V, hidden=[8, 8])
    rep = certify(V, field, domain=([-1.5, -1.5], [1.5, 1.5]), max_boxes=20000, time_limit=30)
    disc = math.sqrt(9 * SPURIOUS_B**2 - 32)
    critical = np.array([[(3 * SPURIOUS_B + disc) / 8, 0.0], [(3 * SPURIOUS_B - disc) / 8, 0.0]])
    assert rep.route_counts["decrease"].get("eq9", 0) > 0  # the route was taken elsewhere
    assert rep.proved_boxes_containing(critical, "decrease").size == 0
    assert not rep.certified


@pytest.mark.parametrize("affine", [True, False])
def test_paper_ref_with_vanishing_lambda_is_not_certified_across_its_sphere(affine):
    """omega = alpha = 1, beta = -0.5: lambda = 5 tanh(r - 0.5) vanishes on |x| = 0.5, where
    V = 0 and gradV = 0 (so the guard of Eq. 5 is active)."""
    radius = 0.5
    torch.manual_seed(0)
    V = make("ref_paper", 2)
    with torch.no_grad():
        w, b = V.direction_nets.weights[-1], V.direction_nets.biases[-1]
        w.zero_()
        b.zero_()
        b[2].fill_(-radius)
    model = StableDynamics(V, hidden=[16, 16])
    rep = certify(V, model, domain=BOX, max_boxes=6000, time_limit=20, affine=affine)
    assert not rep.certified and rep.routes["decrease"].startswith("Eq. 9")
    t = np.linspace(0, 2 * np.pi, 400)
    sphere = radius * np.stack([np.cos(t), np.sin(t)], axis=1)
    assert rep.proved_boxes_containing(sphere, "positivity").size == 0
    assert rep.proved_boxes_containing(sphere, "decrease").size == 0
    # inside the sphere lambda < 0, and gradV = 0 on the ring where lambda' r + lambda = 0:
    # no decrease proof may reach it (REF's structural bound needs lambda >= 0 on the box)
    from scipy.optimize import brentq

    ring_r = brentq(lambda r: r / np.cosh(r - radius) ** 2 + np.tanh(r - radius), 1e-6, radius)
    ring = ring_r * np.stack([np.cos(t), np.sin(t)], axis=1)
    assert np.all(V.grad(torch.as_tensor(ring)).norm(dim=1).numpy() < 1e-9)
    assert rep.proved_boxes_containing(ring, "decrease").size == 0
    # what stays open is where V or gradV nearly vanish: the sphere, and the ring inside it
    # where d(lambda r)/dr = 0 (lambda < 0 there: the paper's V has a spurious critical circle).
    # V reaches ~35 on the box; V < 0.1 is within ~0.13 of the sphere.
    C = np.array([0.5 * (np.array(o.lo) + np.array(o.hi)) for o in rep.open_boxes])
    v, g = V.value_and_grad(torch.as_tensor(C))
    assert np.all((v.numpy() < (1e-2 if affine else 0.1)) | (g.norm(dim=1).numpy() < 0.1))


# =============================================================== completeness
def linear_system(n=2):
    A = np.array([[-1.0, 2.0], [-3.0, -1.5]]) if n == 2 else np.array([[-1.0, 2.0, 0.0], [-3.0, -1.5, 1.0], [0.0, -1.0, -2.0]])
    P = solve_continuous_lyapunov(A.T, -np.eye(n))
    x = sx(n)
    return ca.Function("V", [x], [ca.bilin(ca.DM(P), x, x)]), ca.Function("f", [x], [ca.mtimes(ca.DM(A), x)])


@pytest.mark.parametrize("n, affine", [(2, True), (2, False), (3, True)])
def test_linear_system_with_lyapunov_equation_V_is_certified(n, affine):
    V, f = linear_system(n)
    lo, hi = -np.ones(n), np.ones(n)
    rep = certify(V, f, domain=(lo, hi), r_min=0.02, time_limit=30, affine=affine)
    assert rep.certified and rep.verdict == VERDICT_CERTIFIED, rep.to_text()
    assert rep.n_open == 0 and rep.n_counterexamples == 0
    assert rep.fractions["proved"] + rep.fractions["excluded"] == pytest.approx(1.0)
    assert rep.fractions["excluded"] < 0.001
    assert rep.routes["decrease"].startswith("Vdot < 0")
    if not affine:  # plain intervals: the mean-value form proves the decrease near the ball
        assert rep.route_counts["decrease"].get("mean_value", 0) > 0
    # the leaves tile the domain
    vols = np.prod(rep.leaves["hi"] - rep.leaves["lo"], axis=1).sum()
    assert vols == pytest.approx(np.prod(hi - lo))
    # an unstable A is not certified
    x = sx(n)
    A_bad = -np.eye(n)
    A_bad[0, 0] = 0.3
    bad = certify(V, ca.Function("f", [x], [ca.mtimes(ca.DM(A_bad), x)]), domain=(lo, hi), r_min=0.02, time_limit=30,
                  affine=affine)
    assert bad.verdict.startswith("not certified")


def test_budget_leaves_boxes_undecided_never_proved():
    V, f = linear_system()
    rep = certify(V, f, domain=BOX, r_min=1e-3, max_boxes=300, initial_boxes=64)
    assert rep.verdict.startswith("undecided:") and "boxes open (volume fraction" in rep.verdict
    assert not rep.certified and rep.n_open > 0 and rep.boxes["evaluated"] <= 300
    total = sum(rep.fractions.values())
    assert total == pytest.approx(1.0) and rep.fractions["undecided"] > 0
    assert rep.proved_fraction["decrease"] <= 1 - rep.fractions["undecided"] + 1e-12
    ob = rep.open_boxes[0]
    assert ob.reason == "boxes" and ob.failed and all(np.array(ob.lo) <= np.array(ob.hi))
    deep = certify(V, f, domain=BOX, r_min=1e-3, max_depth=6, initial_boxes=1)
    assert deep.verdict.startswith("undecided:") and all(o.reason == "depth" for o in deep.open_boxes)
    assert any("Vdot <=" in o.bounds or "V >=" in o.bounds for o in deep.open_boxes)


@pytest.fixture(scope="module")
def trained_ref():
    from lyapcert.data import load_lasa
    from lyapcert.fit.pipeline import fit_model

    demos = load_lasa("Angle", downsample=10)
    return fit_model(demos, "ref", field_options={"hidden": [64, 64]}, epochs=150, progress=False)


def test_trained_ref_model_is_certified_or_names_its_open_boxes(trained_ref):
    run = trained_ref
    rep = certify(run.model.energy, run.model, domain=domain_from_demos(run.demos), time_limit=45, global_route=False)
    assert rep.routes["decrease"].startswith("Eq. 9") and rep.settings["route_used"] == "eq9"
    assert rep.n_counterexamples == 0, rep.to_text()
    if rep.certified:
        assert rep.fractions["proved"] + rep.fractions["excluded"] == pytest.approx(1.0)
        eq9_family = ("eq9", "guard_ratio", "directional")  # Eq. 9 with one lower bound of |gradV|^2 or another
        assert sum(rep.route_counts["decrease"].get(k, 0) for k in eq9_family) == rep.boxes["proved"]
    else:  # the report says which boxes stay open and what their bounds were
        assert rep.verdict.startswith("undecided") and rep.open_boxes
        text = rep.to_text()
        assert "open boxes" in text and all(o.failed and o.bounds for o in rep.open_boxes)
    # a FittedModel carries its data: the domain defaults to its demonstrations' box
    rep2 = certify(run, max_boxes=5, initial_boxes=16, global_route=False)
    np.testing.assert_allclose(rep2.lo, domain_from_demos(run.demos)[0])
    assert not rep2.certified  # 5 of the 16 initial boxes are evaluated, and nothing is claimed


@pytest.mark.parametrize("dim", [2, pytest.param(3, marks=pytest.mark.slow)])  # 3-D: 50 s, the same argument
def test_structural_gradient_bound_only_adds_proofs_and_certifies_a_random_ref(dim):
    """A default REF with any projected field is a certificate by construction (V > 0,
    gradV != 0 away from the target, then Eq. 9). With REF's structural bound of |gradV| the
    branch and bound proves it; without, under the same budget, it evaluates at least as many
    boxes (the bound only adds proofs), and neither run finds a counterexample."""
    torch.manual_seed(dim)
    V = make("ref", dim)
    field = StableDynamics(V, hidden=[16, 16])
    box = (-np.ones(dim), np.ones(dim))
    kw = dict(domain=box, r_min=0.1, max_boxes=12000, time_limit=60, global_route=False)  # the engine
    with_bound = certify(V, field, **kw)
    without = certify(V, field, structural_grad_bound=False, **kw)
    assert with_bound.certified, with_bound.to_text()
    assert "structural bound" in with_bound.routes["decrease"]
    assert "structural bound" not in without.routes["decrease"]
    assert with_bound.boxes["evaluated"] <= without.boxes["evaluated"]
    assert with_bound.n_counterexamples == without.n_counterexamples == 0


def test_energy_only_and_other_energy_fields_use_the_direct_route():
    torch.manual_seed(0)
    V = make("qf", 2)
    rep = certify(V, None, domain=BOX, time_limit=20)
    assert rep.certified and rep.conditions == ["positivity"] and "decrease" not in rep.proved_fraction
    # a StableDynamics around another energy: Eq. 9 does not apply to this V
    W = make("qf", 2)
    model = StableDynamics(W, hidden=[8, 8])
    rep2 = certify(V, model, domain=BOX, max_boxes=2000, time_limit=20)
    assert rep2.settings["route_used"] == "direct" and any("Eq. 9 does not apply" in n for n in rep2.notes)
    with pytest.raises(InvalidInputError, match="eq9"):
        certify(V, model, domain=BOX, route="eq9")


# =============================================================== report, options, CLI
def test_report_json_text_and_plot(tmp_path):
    x = sx()
    f = ca.Function("f", [x], [-x + 3 * ca.fmax(0, x[0] - 0.5) * x])  # unstable for x0 > 0.83
    rep = certify(quadratic_V(), f, domain=BOX, max_boxes=4000, time_limit=20)
    assert rep.n_counterexamples > 0 and rep.verdict == f"not certified: {rep.n_counterexamples} counterexamples"
    text = rep.to_text()
    assert "counterexamples" in text and rep.verdict in text and "verified" not in text.lower()
    data = json.loads(json.dumps(rep.to_json()))
    again = CertificateReport.from_json(data)
    assert again.to_json() == rep.to_json() and again.verdict == rep.verdict
    np.testing.assert_array_equal(again.leaves["proved"], rep.leaves["proved"])
    paths = rep.save(tmp_path)
    assert paths["json"].name == "certificate.json" and paths["figure"].stat().st_size > 1000
    ax = CertificateReport.from_json(paths["json"].read_text()).plot()
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any(t.startswith("proved") for t in labels) and any(t.startswith("counterexamples") for t in labels)
    import matplotlib.pyplot as plt

    plt.close("all")


def test_options_are_checked():
    V = quadratic_V()
    with pytest.raises(UnknownNameError, match="unknown certify option"):
        certify(V, None, domain=BOX, max_boxs=10)
    with pytest.raises(UnknownNameError, match="route"):
        certify(V, None, domain=BOX, route="fast")
    with pytest.raises(InvalidInputError, match="r_min"):
        certify(V, None, domain=BOX, r_min=-1.0)
    with pytest.raises(InvalidInputError, match="needs a domain"):
        certify(V, None)
    with pytest.raises(InvalidInputError, match="time_limit"):
        certify(V, None, domain=BOX, time_limit=0)


def test_cli_audit_certify_writes_certificate(trained_ref, tmp_path, capsys):
    run = trained_ref
    run.save(tmp_path, figure=False)
    code = main_audit([str(tmp_path), "--budget", "2000", "--top-k", "2", "--random-starts", "2", "--certify",
                       "--certify-time", "40", "--no-figure"])
    out = capsys.readouterr().out
    assert "lyapcert certify" in out and "verdict:" in out
    data = json.loads((tmp_path / "certificate.json").read_text())
    assert data["format"] == "lyapcert-certificate/1" and data["r_min"] > 0
    assert not (tmp_path / "certificate.png").exists()  # --no-figure
    assert code == (1 if data["n_counterexamples"] else 0)


def test_cli_audit_certify_takes_the_global_route_and_says_so(trained_ref, tmp_path, capsys):
    """--certify --global: the global certificate made there is reused by certify, and one line
    says which route proved what; --no-global-route leaves the box to the engine."""
    trained_ref.save(tmp_path, figure=False)
    base = [str(tmp_path), "--budget", "500", "--top-k", "0", "--random-starts", "0", "--certify", "--no-figure"]
    main_audit([*base, "--global", "--certify-time", "30"])
    out = capsys.readouterr().out
    data = json.loads((tmp_path / "certificate.json").read_text())
    glob = json.loads((tmp_path / "global_certificate.json").read_text())
    assert glob["proved"], glob["verdict"]  # a default REF: its family's argument proves it
    assert data["proof_route"] == "global" and data["global_route"]["reused"] is True
    assert data["model_sha256"] == glob["model_sha256"]
    assert "certify: certified on D minus B(r_min); route: global" in out
    main_audit([*base, "--no-global-route", "--certify-time", "3"])
    out = capsys.readouterr().out
    data = json.loads((tmp_path / "certificate.json").read_text())
    assert data["proof_route"] == "engine" and "global_route=False" in data["global_route"]["reason"]
    assert "; route: engine -- the box branch and bound decided every condition" in out


# =============================================================== the box store
@st.composite
def box_sets(draw, max_boxes=8):
    """Random boxes: dimension 1-4, 1-``max_boxes`` rows, corners in [-10, 10], widths > 0;
    every field of row ``i`` encodes ``i`` (see :func:`row_ids`)."""
    n = draw(st.integers(1, 4))
    B = draw(st.integers(1, max_boxes))
    seed = draw(st.integers(0, 2**16))
    rng = np.random.default_rng(seed)
    lo = rng.uniform(-10, 10, (B, n))
    hi = lo + rng.uniform(1e-3, 5, (B, n)) * rng.choice([1e-6, 1.0, 1e3], (B, n))
    ids = np.arange(B)
    return Boxes(lo=lo, hi=hi, depth=ids.astype(np.int16), proved=(ids[:, None] >> np.arange(2)) & 1 == 1,
                 routes=(ids[:, None] % 4 + np.zeros(2, int)).astype(np.int8), v_lo=ids + 0.5, grad_sq_lo=ids + 0.25,
                 vdot_hi=-(ids + 0.75))


def row_ids(boxes):
    """The row id each field of ``boxes`` carries (as built by :func:`box_sets`), one array per field."""
    return {
        "depth": boxes.depth.astype(int),
        "proved": (boxes.proved.astype(int) * (1 << np.arange(2))).sum(axis=1),
        "routes": boxes.routes[:, 1].astype(int),
        "v_lo": boxes.v_lo - 0.5,
        "grad_sq_lo": boxes.grad_sq_lo - 0.25,
        "vdot_hi": -boxes.vdot_hi - 0.75,
    }


def assert_rows_are(boxes, parent, ids):
    """``boxes`` holds the rows ``ids`` of ``parent`` in every field (corners included)."""
    ids = np.asarray(ids, dtype=int)
    np.testing.assert_array_equal(boxes.lo, parent.lo[ids])
    np.testing.assert_array_equal(boxes.hi, parent.hi[ids])
    got = row_ids(boxes)
    for name, v in got.items():
        want = ids if name not in ("proved", "routes") else row_ids(parent)[name][ids]
        np.testing.assert_array_equal(v, want, err_msg=name)


@given(boxes=box_sets(), seed=st.integers(0, 2**16), widest=st.booleans())
def test_bisect_preserves_the_union_and_volume_of_each_box(boxes, seed, widest):
    rng = np.random.default_rng(seed)
    B, n = boxes.lo.shape
    axes = boxes.widest_axes() if widest else rng.integers(0, n, B)
    halves = boxes.bisect(axes)
    assert len(halves) == 2 * B
    lower, upper = halves.take(slice(0, B)), halves.take(slice(B, None))
    rows = np.arange(B)
    for part in (lower, upper):  # both halves inherit the parent's row, one level deeper
        np.testing.assert_array_equal(part.depth, boxes.depth + 1)
        for name in ("proved", "routes", "v_lo", "grad_sq_lo", "vdot_hi"):
            np.testing.assert_array_equal(getattr(part, name), getattr(boxes, name))
    # the halves share the cut and lie in the parent: lower = [lo, hi with mid], upper = [lo with mid, hi]
    np.testing.assert_array_equal(lower.lo, boxes.lo)
    np.testing.assert_array_equal(upper.hi, boxes.hi)
    np.testing.assert_array_equal(lower.hi[rows, axes], upper.lo[rows, axes])
    off = np.ones((B, n), dtype=bool)
    off[rows, axes] = False
    np.testing.assert_array_equal(lower.hi[off], boxes.hi[off])
    np.testing.assert_array_equal(upper.lo[off], boxes.lo[off])
    mid = lower.hi[rows, axes]
    assert np.all((boxes.lo[rows, axes] <= mid) & (mid <= boxes.hi[rows, axes]))
    # union: every point of the parent lies in a half; volume: the halves' volumes add up to it
    P = rng.uniform(boxes.lo[:, None, :], boxes.hi[:, None, :], (B, 50, n))
    in_lower = np.all((P >= lower.lo[:, None]) & (P <= lower.hi[:, None]), axis=2)
    in_upper = np.all((P >= upper.lo[:, None]) & (P <= upper.hi[:, None]), axis=2)
    assert np.all(in_lower | in_upper)
    np.testing.assert_allclose(lower.volumes() + upper.volumes(), boxes.volumes(), rtol=1e-12)


@given(boxes=box_sets(max_boxes=1), count=st.integers(1, 300), relative=st.booleans())
def test_initial_grid_tiles_the_domain(boxes, count, relative):
    lo, hi = boxes.lo[0], boxes.hi[0]
    grid = Boxes.grid(lo, hi, count, 2, scale=(hi - lo) if relative else None)
    k = len(grid)
    assert k <= count < 2 * k and k & (k - 1) == 0  # the largest power of two <= count
    assert np.all(grid.depth == int(np.log2(k))) and not grid.proved.any() and np.isnan(grid.v_lo).all()
    assert np.all((grid.lo >= lo) & (grid.hi <= hi))
    np.testing.assert_allclose(grid.volumes().sum(), np.prod(hi - lo), rtol=1e-12)


@given(boxes=box_sets(max_boxes=12), seed=st.integers(0, 2**16))
def test_take_concat_and_the_queue_keep_rows_aligned(boxes, seed):
    rng = np.random.default_rng(seed)
    B = len(boxes)
    mask = rng.random(B) < 0.5
    assert_rows_are(boxes.take(mask), boxes, np.flatnonzero(mask))
    idx = rng.integers(0, B, rng.integers(0, 2 * B))
    assert_rows_are(boxes.take(idx), boxes, idx)
    assert_rows_are(Boxes.concat([boxes.take(mask), boxes.take(~mask)]), boxes,
                    np.concatenate([np.flatnonzero(mask), np.flatnonzero(~mask)]))
    # the queue: first in, first out, whatever the chunks and batch sizes
    cuts = np.sort(rng.integers(0, B + 1, 3))
    queue = BoxQueue()
    for a, b in zip([0, *cuts], [*cuts, B]):
        queue.push(boxes.take(slice(a, b)))
    assert queue.size == B
    popped = []
    while queue.size:
        m = int(rng.integers(1, B + 1))
        got = queue.pop(m)
        assert len(got) == min(m, len(got) + queue.size)
        popped.append(got)
    assert_rows_are(Boxes.concat(popped), boxes, np.arange(B))
    # the leaves: status and reasons stay with their boxes
    leaves = Leaves()
    leaves.add(boxes.take(mask), 2, "depth")
    leaves.add(boxes.take(np.zeros(B, dtype=bool)), 0)
    leaves.add(boxes.take(~mask), 1)
    got, status, reasons = leaves.collect()
    order = np.concatenate([np.flatnonzero(mask), np.flatnonzero(~mask)])
    assert_rows_are(got, boxes, order)
    np.testing.assert_array_equal(status, np.where(mask[order], 2, 1))
    assert reasons == ["depth" if m else "" for m in mask[order]]


# ------------------------------------------------------------------ r_min: one rule for every entry point
NOT_A_RADIUS = [True, np.bool_(True), float("inf"), float("nan"), 10**400, "0.1", 0, -0.5, np.int64(0), [0.1]]


def linear_model():
    return StableDynamics(make("qf", 2), hidden=(4,))


@pytest.mark.parametrize("r_min", NOT_A_RADIUS, ids=lambda v: repr(v)[:20])
def test_an_r_min_that_is_not_a_positive_finite_number_is_refused_by_every_entry_point(r_min):
    """Old: ``r_min=True`` was the radius 1.0 for certify and audit; ``10**400`` an
    OverflowError in audit; the message of a huge integer printed all its digits."""
    from lyapcert.verify import audit, largest_sublevel

    model = linear_model()
    calls = [lambda: certify(model.energy, model, BOX, r_min=r_min, max_boxes=50),
             lambda: audit(model.energy, model, domain=BOX, r_min=r_min, budget=16, top_k=0, random_starts=0),
             lambda: largest_sublevel(model.energy, model, BOX, r_min=r_min, max_boxes=50)]
    for call in calls:
        with pytest.raises(InvalidInputError, match=r"r_min must be a finite number > 0") as err:
            call()
        assert "\n" not in str(err.value) and len(str(err.value)) < 200


@given(excess=st.floats(1.0, 1e6), width=st.floats(1e-3, 1e3))
def test_an_r_min_beyond_the_box_radius_is_refused_by_every_entry_point(excess, width):
    """Old: certify ran its search on nothing and crashed ("cannot reshape tensor of 0
    elements", or CasADi's degenerate map) instead of saying why."""
    from lyapcert.verify import Box, audit, largest_sublevel

    model = linear_model()
    box = Box(lo=[-width, -width / 2], hi=[width / 3, width])
    radius = math.hypot(width, width)
    r = radius * excess
    for call in (lambda: certify(model.energy, model, box, r_min=r, max_boxes=50),
                 lambda: audit(model.energy, model, domain=box, r_min=r, budget=16, top_k=0, random_starts=0),
                 lambda: largest_sublevel(model.energy, model, box, r_min=r, max_boxes=50)):
        with pytest.raises(InvalidInputError, match=r"is not less than the box's radius .* covers the whole box"):
            call()


def test_an_r_min_just_inside_the_box_radius_certifies_the_corners_without_crashing():
    """Old: r_min = 0.99999 R left no sample outside the ball for the binding check, and certify
    crashed after its search (``cannot reshape tensor of 0 elements``)."""
    model = linear_model()
    rep = certify(model.energy, model, BOX, r_min=0.99999 * math.sqrt(2), max_boxes=2000)
    assert rep.verdict == VERDICT_CERTIFIED
    assert any(note.startswith("binding: the model as called and its CasADi twin were compared at") for note in rep.notes)
