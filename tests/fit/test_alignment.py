"""Energy-first fitting (lyapcert.fit.alignment): the alignment step improves E1, step two keeps V frozen."""

from __future__ import annotations

import pytest
import torch

from lyapcert.data import load_lasa
from lyapcert.energies import make
from lyapcert.fit.pipeline import fit_model
from lyapcert.fit.alignment import alignment_objective, fit_energy_alignment


@pytest.mark.parametrize("optimizer", ["lbfgs", "adam"])
def test_energy_first_improves_alignment(optimizer):
    demos = load_lasa("Angle", downsample=10)
    X, Xdot = demos.stacked()
    V = make("neum", 2)
    x, v = torch.as_tensor(X), torch.as_tensor(Xdot)
    before = float(alignment_objective(V, x, v, beta=10.0, create_graph=False))
    res = fit_energy_alignment(V, X, Xdot, iterations=150, optimizer=optimizer, progress=False)
    after = float(alignment_objective(V, x, v, beta=10.0, create_graph=False))
    assert res.e2 == pytest.approx(1 + after) and after < before - 0.1


def test_energy_first_step_two_keeps_V_frozen():
    demos = load_lasa("Angle", downsample=10)
    X, Xdot = demos.stacked()
    run = fit_model(demos, "qf", fit="energy-first", energy_iterations=50, epochs=20,
                    field_options={"hidden": [32, 32]}, progress=False)
    trained_P = run.model.energy.P.detach().clone()
    assert run.info["fit"] == "energy-first" and run.info["energy_fit_e2"] < 1.0
    from lyapcert.fit.pipeline import build_model
    from lyapcert.fit.joint import fit_joint

    model = build_model(2, "qf", field_options={"hidden": [32, 32]})
    P0 = model.energy.P.detach().clone()
    fit_joint(model, X, Xdot, epochs=5, progress=False, train_energy=False)
    assert torch.equal(model.energy.P, P0)
    assert not torch.equal(trained_P, P0)
