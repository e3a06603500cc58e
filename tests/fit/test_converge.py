"""The converging trainer (lyapcert.fit.converge): best iterate, restarts, records, the dead-gradient fix."""

from __future__ import annotations

import json
import math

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


@pytest.mark.parametrize("adam_dtype, rel", [("float64", 1e-12), ("float32", 1e-5)])
def test_the_best_iterate_is_returned_not_the_last(adam_dtype, rel):
    model, X, V = small_problem()
    # a rate far too high for this problem: Adam oscillates, so the last epoch is not the best
    s = TrainSettings(epochs=120, lr=0.3, nominal_weight=0.0, plateau_window=0, polish_iterations=0, tube_copies=0,
                      adam_dtype=adam_dtype)
    res = fit_converged(model, X, V, s, progress=False)
    assert res.final_loss > min(res.loss_history) * 1.01  # the run did end above its best
    # a float32 Adam stage's losses are float32 values; best_loss is the returned model's, in float64
    assert res.best_loss == pytest.approx(min(res.loss_history), rel=rel)
    assert eq2_loss(model, X, V) == pytest.approx(res.best_loss, rel=1e-12)
    assert model.dtype == torch.float64 and all(p.dtype == torch.float64 for p in model.parameters())


def test_a_float32_adam_stage_is_polished_in_float64_from_its_best_iterate():
    model, X, V = small_problem()
    s = TrainSettings(epochs=60, plateau_window=0, polish_iterations=20, tube_copies=0)
    res = fit_converged(model, X, V, s, progress=False)
    rec = res.convergence
    assert rec["adam_dtype"] == "float32" and rec["adam"]["best_at"].startswith("adam epoch")
    # the polish can only improve on the cast Adam iterate, and it did improve (float64 steps)
    assert res.best_loss < rec["adam"]["best_loss"] * (1 - 1e-3)
    assert eq2_loss(model, X, V) == pytest.approx(res.best_loss, rel=1e-12)
    assert rec["best_at"].startswith("polish")


def test_a_model_with_no_float32_copy_is_trained_in_its_own_dtype():
    class Tweaked(StableDynamics):
        pass

    torch.manual_seed(0)
    model = Tweaked(make("qf", 2), hidden=(8,))
    X, V = small_problem()[1:]
    res = fit_converged(model, X, V, TrainSettings(epochs=5, polish_iterations=0, tube_copies=0), progress=False)
    assert res.convergence["adam_dtype"].startswith("float64 (a Tweaked around")
    assert res.best_loss == pytest.approx(min(res.loss_history), rel=1e-12)  # every value was float64


@pytest.mark.parametrize("name", ["ref", "neum", "wsaqf", "qf", "sos", "icnn"])
def test_with_dtype_copies_family_options_and_weights(name):
    torch.manual_seed(1)
    model = StableDynamics(make(name, 3), hidden=(8, 8))
    twin = model.with_dtype(torch.float32)
    x = torch.randn(50, 3, dtype=torch.float64)
    assert twin.dtype == torch.float32 and twin.energy.config == model.energy.config and twin.config == model.config
    with torch.no_grad():
        f64, f32 = model(x), twin(x.float()).double()
    assert torch.allclose(f32, f64, rtol=1e-4, atol=1e-4 * float(f64.abs().max()))
    with torch.no_grad():
        for p in twin.parameters():
            p.add_(1.0)
    assert torch.equal(model(x).detach(), f64)  # the copy does not share weights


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
    for kw in ({"epochs": 0}, {"lr_final": 1.0}, {"restarts": 0}, {"nominal_fraction": 2.0}, {"adam_dtype": "float16"}):
        with pytest.raises(InvalidInputError):
            TrainSettings(**kw).check()


def test_progress_covers_the_polish_and_ends_full(capsys):
    model, X, V = small_problem()
    s = TrainSettings(epochs=20, plateau_window=0, polish_iterations=30, tube_copies=0)
    fit_converged(model, X, V, s, progress=True)
    lines = capsys.readouterr().err.splitlines()
    assert any("adam, loss" in line for line in lines) and any("L-BFGS, loss" in line for line in lines), lines
    assert lines[-1].startswith("fit 50/50 (100%)"), lines
    assert all("\r" not in line for line in lines)


@pytest.mark.parametrize("name", ["ref", "neum", "wsaqf", "qf", "sos", "icnn"])
def test_the_float32_stage_survives_samples_at_and_next_to_the_target(name):
    """Demonstrations end at the target, and a scaled sample can sit at |x| ~ 1e-16 (LASA
    spiral_out does): float32's Adam stage must not overflow there (1e-100^2 is 0 in float32)."""
    rng = np.random.default_rng(0)
    X = np.vstack([rng.uniform(-1, 1, size=(60, 2)), [[0.0, 0.0], [2.2e-16, 0.0], [1e-20, -3e-21], [1e-9, 1e-9]]])
    torch.manual_seed(0)
    model = StableDynamics(make(name, 2), hidden=(16,))
    res = fit_converged(model, X, -X, TrainSettings(epochs=30, polish_iterations=5, plateau_window=0), progress=False)
    assert res.convergence["adam_dtype"] == "float32" and math.isfinite(res.best_loss)


def test_a_float32_stage_that_diverges_is_redone_in_float64():
    rng = np.random.default_rng(0)
    X = np.vstack([rng.uniform(-1, 1, size=(40, 2)), [[1e25, 0.0]]])  # |x|^2 = 1e50 overflows float32
    torch.manual_seed(0)
    model = StableDynamics(make("qf", 2), hidden=(8,))
    res = fit_converged(model, X, -X, TrainSettings(epochs=5, polish_iterations=0, plateau_window=0, tube_copies=0),
                        progress=False)
    assert res.convergence["adam_dtype"].startswith("float64 (the float32 stage diverged: training loss became")
    assert res.convergence["adam"]["epochs"] == 5 and math.isfinite(res.best_loss)
