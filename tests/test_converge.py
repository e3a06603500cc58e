"""The converging trainer (lyapcert.fit.converge): best iterate, restarts, records, the dead-gradient fix."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from lyapcert.data import load_lasa
from lyapcert.dynamics import StableDynamics
from lyapcert.energies import make
from lyapcert.errors import InvalidInputError
from lyapcert.fit import TrainSettings, fit_converged, fit_model


def eq2_loss(model, X, V):
    with torch.no_grad():
        f = model(torch.as_tensor(X))
    return float(torch.mean((f - torch.as_tensor(V)) ** 2))


def small_problem(seed=0):
    demos = load_lasa("Snake", downsample=25)
    X, V = demos.stacked(scaled=True)
    torch.manual_seed(seed)
    return StableDynamics(make("qf", 2), hidden=(16, 16)), X, V


def test_the_best_iterate_is_returned_not_the_last():
    model, X, V = small_problem()
    # a rate far too high for this problem: Adam oscillates, so the last epoch is not the best
    s = TrainSettings(epochs=120, lr=0.3, nominal_weight=0.0, plateau_window=0, polish_iterations=0, tube_copies=0)
    res = fit_converged(model, X, V, s, progress=False)
    assert res.final_loss > min(res.loss_history) * 1.01  # the run did end above its best
    assert res.best_loss == pytest.approx(min(res.loss_history), rel=1e-12)
    assert eq2_loss(model, X, V) == pytest.approx(res.best_loss, rel=1e-9)


def test_restarts_continue_the_start_with_the_lowest_loss():
    model, X, V = small_problem()
    s = TrainSettings(epochs=20, restarts=3, restart_epochs=15, nominal_weight=0.0, polish_iterations=0)
    res = fit_converged(model, X, V, s, progress=False, seed=4)
    rec = res.convergence["restarts"]
    assert len(rec["losses"]) == 3 and len(set(rec["losses"])) == 3  # three different starts
    assert rec["chosen"] == int(np.argmin(rec["losses"]))


def test_convergence_is_recorded_in_summary_json(tmp_path):
    demos = load_lasa("Leaf_1", downsample=25)
    run = fit_model(demos, "qf", epochs=40, progress=False, train_settings=TrainSettings(polish_iterations=5),
                    field_options={"hidden": [8]})
    run.save(tmp_path, figure=False)
    summary = json.loads((tmp_path / "summary.json").read_text())
    conv = summary["convergence"]
    assert summary["trainer"] == "converged"
    assert conv["adam"]["epochs"] <= 40 and conv["polish"]["iterations"] <= 5 and conv["polish"]["evaluations"] >= 1
    assert summary["best_loss"] == conv["best_loss"] <= min(json.loads((tmp_path / "loss.json").read_text())) + 1e-15
    assert "stopped_on_plateau_at" in conv["adam"] and conv["best_at"]


def test_the_plateau_stop_ends_adam_early():
    model, X, V = small_problem()
    s = TrainSettings(epochs=3000, nominal_weight=0.0, plateau_window=50, plateau_rtol=0.05, polish_iterations=0)
    res = fit_converged(model, X, V, s, progress=False)
    stop = res.convergence["adam"]["stopped_on_plateau_at"]
    assert stop is not None and stop < 2999


def uphill_model():
    """QF (V ~ |x|^2) with o ~ +3x: uphill everywhere, so Eq. 5's projection is active at every
    sample and the radial part of o gets no gradient from Eq. 2's loss."""
    torch.manual_seed(0)
    model = StableDynamics(make("qf", 2), hidden=(2,))
    with torch.no_grad():
        l1, l2 = model.net.layers
        l1.weight.copy_(0.1 * torch.eye(2, dtype=torch.float64))
        l1.bias.zero_()
        l2.weight.copy_(30.0 * torch.eye(2, dtype=torch.float64))
        l2.bias.zero_()
    return model


def test_the_nominal_term_revives_the_dead_gradient_of_the_projection():
    rng = np.random.default_rng(0)
    X = rng.uniform(-1, 1, size=(400, 2))
    V = -X  # the demonstrations go straight down to the target
    s = TrainSettings(epochs=300, nominal_fraction=0.6, plateau_window=0, polish_iterations=0)
    stuck, fixed = uphill_model(), uphill_model()
    t = stuck.terms(torch.as_tensor(X))
    assert torch.all((t["o"] * t["gradV"]).sum(-1) + t["rho"] > 0)  # projection active everywhere
    fit_converged(stuck, X, V, TrainSettings(**{**s.__dict__, "nominal_weight": 0.0}), progress=False)
    fit_converged(fixed, X, V, s, progress=False)
    assert eq2_loss(fixed, X, V) < 0.05 * eq2_loss(stuck, X, V)
    # the field is still Eq. 5: Vdot <= -rho wherever the guard is inactive, after training
    t = fixed.terms(torch.as_tensor(rng.uniform(-2, 2, size=(1000, 2))))
    assert torch.all(t["Vdot"] <= -t["rho"] * (1 - 1e-9) + 1e-15)


def test_bad_settings_are_refused():
    for kw in ({"epochs": 0}, {"lr_final": 1.0}, {"restarts": 0}, {"nominal_fraction": 2.0}):
        with pytest.raises(InvalidInputError):
            TrainSettings(**kw).check()
