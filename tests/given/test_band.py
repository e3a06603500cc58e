"""The shaping band of fit_certificate (lyapcert.given.fit.shaping_band): where the region's
boundary binds and where the box's does, with the face samples' simulated cost-to-go."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from lyapcert.given.fit import DEFAULTS, shaping_band
from lyapcert.given.problem import given_problem
from lyapcert.given.samples import training_samples
from lyapcert.given.training import TrainingData


@settings(deadline=None, max_examples=50)
@given(
    st.floats(1.0, 40.0), st.floats(0.1, 0.9), st.floats(1e-4, 60.0),
    st.lists(st.floats(1e-5, 100.0), min_size=1, max_size=30), st.booleans(),
)  # fmt: skip
def test_the_band_lies_in_the_box_when_every_face_converges(j_clip, ratio, margin, faces, one_escapes):
    """Every face sample finite: ``j_outer = min(j_clip, min J_faces)``, ``j_inner`` keeps its
    ratio, and the margin leaves room in the band; one face sample escaping: the defaults."""
    opt = {**DEFAULTS, "j_clip": j_clip, "j_inner": ratio * j_clip, "margin": margin}
    J_faces = np.array(faces + ([np.inf] if one_escapes else []))
    band = shaping_band(opt, J_faces)
    if one_escapes:
        assert not band["box_bound"]
        assert (band["j_inner"], band["j_outer"]) == (ratio * j_clip, j_clip)
    else:
        assert band["box_bound"]
        assert band["j_outer"] == min(j_clip, min(faces))
        assert band["j_inner"] == pytest.approx(ratio * band["j_outer"], rel=1e-12)
    lo, hi = np.log1p(band["j_inner"]), np.log1p(band["j_outer"])
    assert band["margin"] <= margin and band["margin"] <= (hi - lo) / 8 + 1e-15
    # the inner points' bound and the outer points' bound stay in order: level - m < level + m
    assert lo < band["level"] - band["margin"] < band["level"] + band["margin"] < hi


def test_the_band_of_a_box_inside_the_region():
    """poly_1's region holds its box: the face samples all converge, the band moves below the
    least sampled J on the faces, and the outer mask follows it (no inner point above it)."""
    prob = given_problem("poly_1")
    opt = {**DEFAULTS, "samples": 300, "boundary_samples": 0, "near_samples": 0, "face_samples": 200}
    X, F, J, J_faces = training_samples(prob, opt, np.random.default_rng(0))
    assert len(J_faces) == 200 and np.all(np.isfinite(J_faces))
    band = shaping_band(opt, J_faces)
    assert band["box_bound"] and band["j_outer"] == float(np.min(J_faces)) < opt["j_clip"]
    d = TrainingData.of(X, F, J, opt["j_clip"], band["j_inner"], j_outer=band["j_outer"])
    assert bool(d.outer[torch.tensor(J >= band["j_outer"])].all())
    assert not bool((d.inner & d.outer).any())
    vdp = given_problem("van_der_pol_mu_1")
    *_, J_vdp = training_samples(vdp, opt, np.random.default_rng(0))
    assert not shaping_band(opt, J_vdp)["box_bound"]  # its faces lie outside the region
