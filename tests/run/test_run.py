"""lyapcert.Run: a run directory saved and loaded by one owner, and refused, naming the file,
when its files disagree (issue #26)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import lyapcert
from lyapcert.data import from_arrays, save_npz
from lyapcert.dynamics import StableDynamics
from lyapcert.energies import make
from lyapcert.errors import InvalidInputError, ModelFileError, StaleReportError
from lyapcert.fingerprint import model_sha256
from lyapcert.fit import fit_model
from lyapcert.run import Run, RunFileError, RunInfo
from lyapcert.run.folder import read_summary


@pytest.fixture(scope="module")
def fitted():
    demos = from_arrays([np.linspace([1.0, 1.0], [0.0, 0.0], 20), np.linspace([-1.0, 0.5], [0.0, 0.0], 20)], dt=0.05)
    return fit_model(demos, "qf", field_options={"hidden": [6]}, epochs=2, trainer="adam", seed=0, progress=False)


@pytest.fixture
def saved(tmp_path, fitted):
    fitted.save(tmp_path / "run", figure=False)
    return tmp_path / "run"


def test_a_saved_run_loads_whole(saved, fitted):
    run = lyapcert.Run.load(saved)
    assert run.folder == saved and run.model_file == saved / "model.pt"
    assert model_sha256(run.model) == model_sha256(fitted.model)
    assert run.info.as_dict() == json.loads(json.dumps(fitted.info))  # the metadata as saved
    assert run.info.scale == fitted.demos.scale and np.array_equal(run.info.target_array, fitted.demos.target)
    assert run.info.energy == "qf" and run.info.options["seed"] == 0 and run.info.recorded
    assert run.summary["v_rmse"] == fitted.v_rmse and run.summary["model_sha256"] == model_sha256(fitted.model)
    demos = run.demonstrations()
    assert demos is not None and all(np.array_equal(a, b) for a, b in zip(demos.positions, fitted.demos.positions))
    lo, hi, rule = run.default_domain(margin=0.0)
    want_lo, want_hi = fitted.demos.bounding_box(scaled=True, margin=0.0)
    np.testing.assert_allclose(lo, want_lo) and np.testing.assert_allclose(hi, want_hi)
    assert "run's demonstrations" in rule
    assert run.reports() == {"audit": None, "certify": None, "global": None}


def test_save_then_load_is_the_same_run(saved, tmp_path):
    run = Run.load(saved)
    paths = run.save(tmp_path / "copy", summary=run.summary)
    assert sorted(paths) == ["demonstrations", "model", "summary"]
    again = Run.load(tmp_path / "copy")
    assert again.info == run.info and again.summary == run.summary
    assert model_sha256(again.model) == model_sha256(run.model)
    assert (tmp_path / "copy" / "demonstrations.npz").read_bytes() == (saved / "demonstrations.npz").read_bytes()
    with pytest.raises(InvalidInputError, match="already holds a run"):  # the run directory's refusal is kept
        run.save(tmp_path / "copy")


def test_a_summary_of_another_model_is_refused_naming_it(saved):
    summary = json.loads((saved / "summary.json").read_text())
    (saved / "summary.json").write_text(json.dumps(dict(summary, model_sha256="0" * 64)))
    with pytest.raises(RunFileError, match=r"summary.json is about the model 000000000000, but the run's model.pt"):
        Run.load(saved)
    (saved / "summary.json").write_text("[1, 2")
    with pytest.raises(RunFileError, match=r"summary.json is not a JSON file"):
        Run.load(saved)


def test_a_summary_is_read_for_a_model_without_a_hash(tmp_path):
    # model_sha256 is None for a model lyapcert cannot hash; the refusal sliced it (TypeError) instead of naming it
    path = tmp_path / "summary.json"
    path.write_text(json.dumps({"model_sha256": "a" * 64}))
    with pytest.raises(RunFileError, match=r"about the model aaaaaaaaaaaa, but the run's model.pt is None"):
        read_summary(path, None)
    path.write_text(json.dumps({"v_rmse": 1.0}))
    assert read_summary(path, None) == {"v_rmse": 1.0}


def test_demonstrations_of_another_dimension_are_refused_naming_them(saved):
    demos3 = from_arrays([np.linspace([1.0, 1.0, 1.0], [0.0, 0.0, 0.0], 10)], dt=0.1)
    save_npz(demos3, saved / "demonstrations.npz")
    with pytest.raises(RunFileError, match=r"demonstrations.npz holds 3-D demonstrations, but the run's model is 2-D"):
        Run.load(saved)
    (saved / "demonstrations.npz").write_bytes(b"not a zip")
    with pytest.raises(RunFileError, match=r"demonstrations.npz: not the run's demonstrations"):
        Run.load(saved)


def saved_with(tmp_path, extra):
    model = StableDynamics(make("qf", 2), hidden=(4,))
    model.save(tmp_path / "m" / "model.pt", extra=extra)
    return tmp_path / "m"


@pytest.mark.parametrize("extra, fragment", [
    ({"scale": -1.0}, "'scale' must be one finite number > 0"),
    ({"scale": "2"}, "'scale' must be one finite number > 0"),
    ({"target": [0.0, 0.0, 0.0]}, "'target' must be 2 finite numbers"),
    ({"data_box": {"lo": [0.0], "hi": [1.0]}}, "'data_box' must be"),
    ({"data_box": {"lo": [1.0, 1.0], "hi": [0.0, 0.0]}}, "'data_box' must be"),
    ({"dim": 3}, "about a 3-D model but the model is 2-D"),
    ({"units": 5}, "'units' must be a string"),
])
def test_metadata_of_the_wrong_kind_is_refused_naming_the_model_file(tmp_path, extra, fragment):
    folder = saved_with(tmp_path, extra)
    with pytest.raises(RunFileError) as info:
        Run.load(folder)
    assert str(info.value).startswith(f"{folder / 'model.pt'}: ") and fragment in str(info.value)
    assert isinstance(info.value, ModelFileError) and isinstance(info.value, InvalidInputError)


def test_every_reader_refuses_a_bad_frame_alike(tmp_path):
    """audit's box, the figures' demonstrations and the export's metadata: one rule (the export
    read a scale of "2" as 2.0 and the audit refused it)."""
    from lyapcert.cli.audit import domain_for_run
    from lyapcert.export.metadata import data_scaling

    for bad in ({"scale": "2"}, {"scale": True}, {"target": [0.0]}):
        with pytest.raises(RunFileError):
            data_scaling(bad, 2)
        with pytest.raises(RunFileError):
            domain_for_run(dict(bad, data_box={"lo": [0, 0], "hi": [1, 1]}), 2)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(dim=st.integers(2, 5), scale=st.floats(1e-6, 1e6), data=st.data())
def test_info_round_trips_any_valid_frame(dim, scale, data):
    target = data.draw(st.lists(st.floats(-1e6, 1e6), min_size=dim, max_size=dim))
    lo = data.draw(st.lists(st.floats(-10, 0), min_size=dim, max_size=dim))
    info = RunInfo.from_dict({"scale": scale, "target": target, "data_box": {"lo": lo, "hi": [0.0] * dim}}, dim)
    assert info.scale == scale and list(info.target) == target and info.data_box == (tuple(lo), (0.0,) * dim)
    assert RunInfo.from_dict(info.as_dict(), dim) == info


@settings(max_examples=60, deadline=None)
@given(dim=st.integers(2, 4), n=st.integers(0, 6), scale=st.floats(allow_nan=True, allow_infinity=True))
def test_info_refuses_any_target_of_another_length(dim, n, scale):
    if n == dim and np.isfinite(scale) and scale > 0:
        assert RunInfo.from_dict({"target": [0.0] * n, "scale": scale}, dim).dim == dim
        return
    with pytest.raises(RunFileError, match="RUN: the run's"):
        RunInfo.from_dict({"target": [0.0] * n, "scale": scale}, dim, "RUN")


def test_reports_are_bound_to_the_model(saved):
    from lyapcert.verify import audit

    run = Run.load(saved)
    report = audit(run.model.energy, run.model, domain=run.default_domain()[:2], budget=200, top_k=0, random_starts=0)
    report.save(saved, figure=False)
    assert Run.load(saved).report("audit").verdict == report.verdict
    other = StableDynamics(make("qf", 2), hidden=(6,))
    with torch.no_grad():
        for p in other.parameters():
            p.add_(0.5)
    audit(other.energy, other, domain=run.default_domain()[:2], budget=200, top_k=0, random_starts=0).save(
        saved, figure=False)
    with pytest.raises(StaleReportError):
        Run.load(saved).report("audit")
    with pytest.raises(InvalidInputError, match="unknown report 'sublevels'"):
        run.report("sublevels")
