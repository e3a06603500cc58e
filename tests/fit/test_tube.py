"""The corrective tube (lyapcert.fit.tube): offsets across the motion, targets that pull back."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from lyapcert.errors import InvalidInputError
from lyapcert.fit import TrainSettings, fit_converged
from lyapcert.fit.tube import tube_samples
from lyapcert.dynamics import StableDynamics
from lyapcert.energies import make
from lyapcert.data import load_lasa


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(2, 4), st.integers(1, 3),
       st.floats(1e-3, 0.5), st.floats(0.0, 5.0))
def test_offsets_are_across_the_motion_and_targets_pull_back(seed, dim, copies, sigma, rate):
    rng = np.random.default_rng(seed)
    x = torch.as_tensor(rng.normal(size=(30, dim)))
    v = torch.as_tensor(rng.normal(size=(30, dim)))
    v[0] = 0.0  # a sample at rest: its offset is isotropic
    xa, va = tube_samples(x, v, sigma, rate, copies, seed=seed)
    assert xa.shape == (30 * (1 + copies), dim) and torch.equal(xa[:30], x) and torch.equal(va[:30], v)
    for c in range(1, copies + 1):
        delta = xa[30 * c:30 * (c + 1)] - x
        assert torch.allclose(va[30 * c:30 * (c + 1)], v - rate * delta, atol=1e-12)
        along = (delta[1:] * v[1:]).sum(1) / v[1:].norm(dim=1)
        assert along.abs().max() < 1e-10 * (1 + delta.abs().max())
        assert delta[0].norm() > 0
    again, _ = tube_samples(x, v, sigma, rate, copies, seed=seed)
    assert torch.equal(again, xa)  # drawn once, from the seed


def test_no_copies_is_eq2_exactly_and_bad_settings_are_refused():
    x = torch.randn(5, 2, dtype=torch.float64)
    v = torch.randn(5, 2, dtype=torch.float64)
    xa, va = tube_samples(x, v, 0.1, 1.0, 0)
    assert xa is x and va is v
    with pytest.raises(InvalidInputError, match="sigma >= 0"):
        tube_samples(x, v, -0.1, 1.0, 1)
    with pytest.raises(InvalidInputError, match="tube_sigma"):
        TrainSettings(tube_sigma=float("nan")).check()


def test_the_fit_records_the_data_loss_beside_the_tube_objective():
    demos = load_lasa("Snake", downsample=25)
    X, V = demos.stacked(scaled=True)
    torch.manual_seed(0)
    model = StableDynamics(make("qf", 2), hidden=(16, 16))
    res = fit_converged(model, X, V, TrainSettings(epochs=30, polish_iterations=3, tube_copies=2), progress=False)
    rec = res.convergence
    assert rec["samples"] == 3 * len(X)
    f = model(torch.as_tensor(X)).detach()
    assert rec["data_loss"] == pytest.approx(float(torch.mean((f - torch.as_tensor(V)) ** 2)), rel=1e-12)
    assert rec["data_loss"] != pytest.approx(res.best_loss, rel=1e-6)  # the objective includes the tube
