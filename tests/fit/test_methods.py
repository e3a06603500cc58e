"""Energy-first (alignment) and convex (SDP) fitting, and the fit-method checks."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
import torch

from lyapcert.cli import main
from lyapcert.fit.convex import fit_convex
from lyapcert.data import from_arrays, load_lasa
from lyapcert.energies import family, make, names
from lyapcert.errors import InvalidInputError, MissingCapabilityError, UnknownNameError
from lyapcert.fit.pipeline import check_fit_method, fit_model
from lyapcert.fit.alignment import alignment_objective, fit_energy_alignment


def linear_demos(A: np.ndarray, starts: np.ndarray, T: float = 6.0, steps: int = 150):
    t = np.linspace(0, T, steps)
    paths = [np.stack([scipy.linalg.expm(A * ti) @ s for ti in t]) for s in starts]
    vels = [p @ A.T for p in paths]
    return from_arrays(paths, vels, times=t, target=np.zeros(A.shape[0]), target_tol=None)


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


def test_convex_qf_recovers_a_lyapunov_certificate_of_a_linear_system():
    A = np.array([[-1.0, 3.0], [-0.3, -1.0]])
    starts = np.array([[1.0, 0.0], [0.0, 1.0], [-0.7, 0.7], [0.5, -0.9]])
    demos = linear_demos(A, starts)
    X, Xdot = demos.stacked()
    V = make("qf", 2)
    res = fit_convex(V, X, Xdot, gamma=1e-3)
    assert res.status == "optimal" and res.total_slack < 1e-6
    assert res.min_eigenvalue > V.eps
    g = V.grad(torch.as_tensor(X))
    assert torch.all((g * torch.as_tensor(Xdot)).sum(-1) < 0)  # decrease on every sample
    # The identity fails on this rotation-dominated system (it is what the SDP had to fix).
    assert np.any(np.sum(X * Xdot, axis=1) > 0)


def test_convex_fit_reports_slack_when_no_quadratic_fits():
    X, Xdot = load_lasa("Snake").stacked()
    res = fit_convex(make("qf", 2), X, Xdot)
    assert res.total_slack > 1.0 and 0.0 < res.violated_share < 1.0


def test_convex_fit_requires_a_gram_form_family():
    with pytest.raises(MissingCapabilityError, match="not in Gram form.*fit methods"):
        fit_convex(make("ref", 2), np.ones((4, 2)), np.ones((4, 2)))
    with pytest.raises(InvalidInputError, match="eigenvalues"):
        make("qf", 2).set_gram_matrix(np.diag([1.0, 1e-5]))


def test_unsupported_fit_method_lists_the_supported_ones(tmp_path, capsys):
    with pytest.raises(MissingCapabilityError, match=r"supports \['joint', 'energy-first'\]"):
        check_fit_method("ref", "convex")
    with pytest.raises(UnknownNameError, match=r"unknown fit method 'sdp'; expected one of \['joint', 'energy-first', 'convex'\]"):
        check_fit_method("qf", "sdp")
    assert main(["fit", "--energy", "ref", "--fit", "convex", "--out", str(tmp_path)]) == 2
    assert "supports ['joint', 'energy-first']" in capsys.readouterr().err


@pytest.mark.parametrize("name", [n for n in names() if n != "ref_paper"])
def test_every_family_learns_with_every_method_it_supports(name):
    demos = load_lasa("Line", downsample=25)
    X, Xdot = demos.stacked()
    for method in family(name).fit_methods:
        run = fit_model(demos, name, fit=method, energy_iterations=30, epochs=25,
                        field_options={"hidden": [16, 16]}, progress=False)
        history = run.fit.loss_history
        assert np.isfinite(history).all() and history[-1] < history[0], (name, method)
        assert np.isfinite(run.v_rmse) and len(run.rollouts.paths) == demos.n_demos
