"""The shaping band of fit_certificate (lyapcert.given.fit.shaping_band) and the face samples'
simulated cost-to-go it reports."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lyapcert.given.fit import DEFAULTS, shaping_band
from lyapcert.given.problem import given_problem
from lyapcert.given.samples import training_samples
from lyapcert.given.targets import Target


@settings(deadline=None, max_examples=50)
@given(
    st.floats(1.0, 40.0), st.floats(0.1, 0.9), st.floats(1e-4, 60.0), st.sampled_from(["log", "zubov"]),
    st.floats(0.05, 2.0), st.lists(st.floats(1e-5, 100.0) | st.just(np.inf), min_size=1, max_size=30),
)  # fmt: skip
def test_the_margin_leaves_room_in_the_band(j_clip, ratio, margin, kind, alpha, faces):
    """Inner and outer bounds stay in order in the target's units, whatever margin is asked for
    (the Zubov target's band is narrow: a margin of 0.03 there would cross it)."""
    opt = {**DEFAULTS, "j_clip": j_clip, "j_inner": ratio * j_clip, "margin": margin}
    t = Target(kind, alpha)
    band = shaping_band(opt, np.array(faces), t)
    assert (band["j_inner"], band["j_outer"]) == (ratio * j_clip, j_clip)
    lo, hi = float(t.value(band["j_inner"])), float(t.value(band["j_outer"]))
    assert band["margin"] <= margin and band["margin"] <= (hi - lo) / 8 * (1 + 1e-12)
    assert lo < band["level"] - band["margin"] < band["level"] + band["margin"] < hi
    assert band["faces_in_region"] == pytest.approx(np.mean(np.isfinite(faces)))


def test_the_face_samples_are_simulated():
    """poly_1's region holds its box (every face sample converges); Van der Pol's faces all lie
    outside its limit cycle (none does). The face samples stay outside in the training data."""
    opt = {**DEFAULTS, "samples": 300, "boundary_samples": 0, "near_samples": 0, "face_samples": 200}
    _, _, J, J_faces = training_samples(given_problem("poly_1"), opt, np.random.default_rng(0))
    assert len(J_faces) == 200 and shaping_band(opt, J_faces)["faces_in_region"] == 1.0
    assert np.all(J[-200:] == 2 * opt["j_clip"])
    *_, J_vdp = training_samples(given_problem("van_der_pol_mu_1"), opt, np.random.default_rng(0))
    assert shaping_band(opt, J_vdp)["faces_in_region"] == 0.0
