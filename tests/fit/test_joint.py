"""Joint training: reproducible, errors on divergence, and a short run gives converging rollouts."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lyapcert.data import from_arrays, load_lasa
from lyapcert.fit.pipeline import RolloutSettings, build_model, fit_model
from lyapcert.analysis.metrics import velocity_rmse
from lyapcert.errors import DimensionError, InvalidInputError, TrainingDivergedError
from lyapcert.fit.joint import fit_joint

SMALL_FIELD = {"hidden": [64, 64]}


def test_training_is_reproducible_and_reduces_the_loss():
    demos = load_lasa("Sine", downsample=20)
    X, Xdot = demos.stacked()
    runs = []
    for _ in range(2):
        model = build_model(2, "ref", field_options=SMALL_FIELD, seed=3)
        runs.append(fit_joint(model, X, Xdot, epochs=60, progress=False).loss_history)
    assert runs[0] == runs[1]
    assert runs[0][-1] < 0.8 * runs[0][0]
    other = fit_joint(build_model(2, "ref", field_options=SMALL_FIELD, seed=4), X, Xdot, epochs=60, progress=False)
    assert other.loss_history != runs[0]


def test_non_finite_loss_is_an_error_not_a_nan_model():
    demos = load_lasa("Sine", downsample=20)
    X, Xdot = demos.stacked()
    model = build_model(2, "qf", field_options=SMALL_FIELD, seed=0)
    with pytest.raises(TrainingDivergedError, match="epoch 0"):
        fit_joint(model, X, Xdot * 1e160, epochs=5, progress=False)  # squares overflow to inf
    for p in model.parameters():
        assert torch.isfinite(p).all()


def test_shape_mismatch_is_reported():
    model = build_model(2, "qf", field_options=SMALL_FIELD)
    with pytest.raises(DimensionError, match=r"\(N, 2\)"):
        fit_joint(model, np.zeros((10, 2)), np.zeros((9, 2)), epochs=1, progress=False)


def test_non_finite_samples_are_reported():
    model = build_model(2, "qf", field_options=SMALL_FIELD)
    x = np.zeros((10, 2))
    x[3, 1] = np.nan
    with pytest.raises(InvalidInputError, match=r"positions contain 1 non-finite entry"):
        fit_joint(model, x, np.zeros((10, 2)), epochs=1, progress=False)
    v = np.zeros((10, 2))
    v[0] = [np.inf, -np.inf]
    with pytest.raises(InvalidInputError, match=r"velocities contain 2 non-finite entries"):
        fit_joint(model, np.zeros((10, 2)), v, epochs=1, progress=False)


def test_field_in_data_units_reproduces_v_rmse():
    demos = load_lasa("Sine", downsample=20)
    run = fit_model(demos, "qf", field_options=SMALL_FIELD, epochs=5, progress=False)
    X, Xdot = demos.stacked(scaled=False)
    assert velocity_rmse(Xdot, run.field_data_units(X)) == pytest.approx(run.v_rmse, rel=1e-12)


@pytest.mark.parametrize("energy", ["ref", "qf"])
def test_short_training_on_lasa_gives_converging_rollouts(energy):
    demos = load_lasa("Angle", downsample=10)
    run = fit_model(demos, energy, field_options={"hidden": [100, 100]}, epochs=150, progress=False)
    assert run.rollouts.all_converged, run.rollouts.final_distance
    assert run.v_rmse < 0.6 * np.sqrt(np.mean(np.sum(demos.stacked(scaled=False)[1] ** 2, axis=1)))


def test_three_dimensional_user_data_trains(tmp_path):
    t = np.linspace(0, 1, 60)
    paths = []
    for k in range(3):
        start = np.array([1.0 + 0.1 * k, 0.5, 0.8 - 0.1 * k])
        s = (1 - t)[:, None]
        arc = np.stack([np.zeros_like(t), 0.3 * np.sin(np.pi * t), np.zeros_like(t)], axis=1)
        paths.append(s * start + arc * s)
    demos = from_arrays(paths, dt=t[1] - t[0], name="robot3d")
    run = fit_model(demos, "ref", field_options=SMALL_FIELD, epochs=60, progress=False,
                    rollout_settings=RolloutSettings(horizon_factor=10.0))
    assert run.rollouts.all_converged
    paths_written = run.save(tmp_path / "r3", figure=True)
    assert paths_written["figure"].stat().st_size > 1000
