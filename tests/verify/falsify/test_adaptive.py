"""The audit in n-D: adaptive rounds that find a planted violation the first stage and the local
searches miss (8-D, 12-D), the coverage in the report, the verdict line, the local time budget."""

from __future__ import annotations

import json
import math

import casadi as ca
import numpy as np
import pytest

from lyapcert.verify import VERDICT_NONE, AuditReport, audit


def rippled_hump(n, omega, width, seed=5):
    """V = |x|^2 and f = (-1 + 0.8 g + 0.25 r) x, with g a broad Gaussian hump around a point c
    and r = mean_i cos(omega (x_i - c_i)) a ripple: Vdot / |x|^2 = 2 (-1 + 0.8 g + 0.25 r), whose
    ripple traps a local search in the local maximum of its start's cell. It is positive
    only where 0.8 g + 0.25 r > 1, in the few ripple cells at c (0.8 + 0.25 = 1.05 at c; the
    next cells' maxima lie 2 pi / omega away, where g has fallen): a region of ~1e-7 of the box."""
    c = np.random.default_rng(seed).uniform(-0.6, 0.6, n)
    x = ca.SX.sym("x", n)
    d = x - ca.DM(c)
    g = ca.exp(-ca.dot(d, d) / width**2)
    r = sum(ca.cos(omega * d[i]) for i in range(n)) / n
    V = ca.Function("V", [x], [ca.dot(x, x)])
    f = ca.Function("f", [x], [(-1 + 0.8 * g + 0.25 * r) * x])

    def vdot_over_r2(P):
        D = P - c
        return 2 * (-1 + 0.8 * np.exp(-(D**2).sum(1) / width**2) + 0.25 * np.cos(omega * D).mean(1))

    return V, f, c, vdot_over_r2


SEARCH = dict(top_k=10, random_starts=5, conditions=["decrease"], coverage_probes=500, seed=0)


@pytest.mark.parametrize("n, omega, width", [(8, 40.0, 0.5), (12, 25.0, 1.0)])
def test_a_small_violation_on_a_rippled_hump_is_found_by_the_adaptive_rounds_only(n, omega, width):
    """Old rule (adaptive_rounds=0): 40 000 Sobol points and IPOPT from the 10 worst of them
    plus 5 random starts find no counterexample. With 20 000 Sobol points and 8 adaptive rounds
    of 2 500 points (the same 40 000 evaluations) and the same local searches, the rounds close
    in on the hump and the violation is found, every counterexample where Vdot > 0."""
    V, f, c, vdot = rippled_hump(n, omega, width)
    box = (-np.ones(n), np.ones(n))
    old = audit(V, f, domain=box, budget=40_000, adaptive_rounds=0, **SEARCH)
    assert old.grid["sampling"] == "sobol" and old.adaptive["points"] == 0
    assert old.results["decrease"].n_counterexamples == 0 and old.verdict == VERDICT_NONE
    assert old.results["decrease"].starts == 15 and old.results["decrease"].solver_successes > 0
    new = audit(V, f, domain=box, budget=20_000, adaptive_rounds=8, adaptive_points=2_500, **SEARCH)
    dec = new.results["decrease"]
    assert new.adaptive["points"] == dec.adaptive_points == 8 * 2_500
    assert dec.starts == 15  # the 10 spread-out worst points, not crowded out by the rounds' clusters
    assert new.coverage["samples"] == old.coverage["samples"] == 40_000  # the same evaluations
    assert dec.n_counterexamples >= 1 and new.found
    P = np.array([k.point for k in dec.counterexamples])
    assert np.all(vdot(P) > 0) and np.all(np.linalg.norm(P - c, axis=1) < 0.3)
    assert old.results["decrease"].margin < dec.margin
    best = new.adaptive["best_score"]["decrease"]  # the best score found rises round by round
    assert len(best) == 9 and all(b >= a for a, b in zip(best, best[1:]))


def needle_2d():
    x = ca.SX.sym("x", 2)
    d = x - ca.DM([0.55, 0.35])
    return ca.Function("V", [x], [ca.dot(x, x)]), ca.Function("f", [x], [-x + 1.04 * ca.exp(-ca.dot(d, d) / 0.01) * x])


def test_the_coverage_of_a_known_grid_and_the_verdict_line_say_what_was_searched(tmp_path):
    """21 x 21 grid of [-1, 1]^2 (scaled spacing 1/20), no adaptive rounds: covering radius
    sqrt(2) / 40 exactly; each axis's projection hits 21 of 100 bins."""
    V, f = needle_2d()
    rep = audit(V, f, domain=([-1.0, -1.0], [1.0, 1.0]), budget=441, adaptive_rounds=0, local=False, seed=0)
    cov = rep.coverage
    assert cov["grid_dispersion"] == pytest.approx(math.sqrt(2) / 40, rel=1e-15)
    assert cov["grid_dispersion"] * (1 - 1e-4) <= cov["dispersion"] <= cov["grid_dispersion"] * (1 + 1e-12)
    assert cov["axis_bins_min"] == 0.21 and cov["samples"] == 441 and cov["adaptive"] == 0
    assert rep.searched.startswith("441 points in 2-D; covering radius >= 0.035 of the unit-scaled box (estimate)")
    assert "no local search" in rep.searched
    text = rep.to_text()
    assert f"verdict: {VERDICT_NONE}; searched: 441 points in 2-D" in text
    assert "covering radius >= 0.0354 (a lower estimate" in text and "adaptive: off" in text
    assert "verified" not in text.lower() and "verified" not in json.dumps(rep.to_json()).lower()
    back = AuditReport.from_json(rep.to_json())
    assert back.coverage == rep.coverage and back.searched == rep.searched and back.adaptive == rep.adaptive
    found = audit(V, f, domain=([-1.0, -1.0], [1.0, 1.0]), budget=441, local=False, seed=0)
    assert found.found and found.verdict_line.startswith("counterexamples found (decrease ")
    assert "searched: 793 points in 2-D (352 adaptive)" in found.verdict_line  # 441 + 8 rounds x 44


def test_the_local_time_limit_stops_starting_solves_and_counts_what_it_left():
    """A limit already spent runs no start and counts every one; a generous one changes nothing."""
    V, f = needle_2d()
    box = ([-1.0, -1.0], [1.0, 1.0])
    opts = dict(budget=441, top_k=3, random_starts=2, sphere_samples=50, far_directions=50, seed=0)
    free = audit(V, f, domain=box, **opts)
    spent = audit(V, f, domain=box, local_time_limit=1e-9, **opts)
    starts = sum(r.starts for r in spent.results.values())
    assert starts > 0 and spent.local["starts_not_run"] == starts and spent.local["solves"] <= 3  # vmax only
    assert all(r.extra.get("starts_not_run", 0) == r.starts for r in spent.results.values())
    assert f"{starts} starts not run (local_time_limit)" in spent.searched
    generous = audit(V, f, domain=box, local_time_limit=1000.0, **opts)
    assert generous.local["starts_not_run"] == 0 and generous.local["time_limit"] == 1000.0
    assert generous.settings["ipopt_options"]["ipopt.max_wall_time"] == 1000.0
    for name, r in free.results.items():  # starts run in pieces of 4 give the same iterates
        assert generous.results[name].margin == pytest.approx(r.margin, rel=1e-9, abs=1e-12), name
