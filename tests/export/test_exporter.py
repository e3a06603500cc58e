"""The exports (issue #16): C through the system compiler and ctypes, ONNX through ONNX Runtime,
CasADi through Function.load, each equal to the torch model in the data's units; their
metadata; the closed loop; the command line and its errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from lyapcert.cli import main
from lyapcert.dynamics import StableDynamics
from lyapcert.energies import make
from lyapcert.errors import InvalidInputError, MissingDependencyError, ModelFileError, UnknownNameError
from lyapcert.export import (
    CExport, casadi_evaluator, check_points, compile_shared, export_model, export_run, find_compiler,
    onnx_evaluator, reference_terms, relative_errors, weights_sha256,
)
from lyapcert.export.c_code import reorder_dense_kernel
from lyapcert.fingerprint import model_sha256

needs_cc = pytest.mark.skipif(find_compiler() is None, reason="no C compiler (cc, gcc, clang or $CC) on this machine")
FLAGS = ("-O1",)  # the tests' builds: quick to compile, ISO arithmetic


def onnx_ready() -> bool:
    import importlib.util

    return all(importlib.util.find_spec(m) is not None for m in ("onnx", "onnxruntime"))


needs_onnx = pytest.mark.skipif(not onnx_ready(), reason='onnx and onnxruntime are not installed (pip install "lyapcert[export]")')


def tiny_model(family: str = "ref", dim: int = 2, seed: int = 0, hidden=(16, 16)) -> StableDynamics:
    torch.manual_seed(seed)
    return StableDynamics(make(family, dim), hidden=hidden)


def run_info(dim: int) -> dict:
    """What lyapcert fit saves about the data: an off-centre target, a scale, the data box."""
    lo, hi = -np.linspace(0.9, 0.5, dim), np.linspace(0.2, 0.6, dim)
    return {"data": "synthetic", "target": np.linspace(-20.0, 35.0, dim).tolist(), "scale": 42.5,
            "data_box": {"lo": lo.tolist(), "hi": hi.tolist()}}


def build_c(model, info, tmp: Path, name: str = "lyapcert_field") -> CExport:
    result = export_model(model, "c", tmp, info=info, name=name, check=False)
    return CExport(compile_shared([result.paths["source"]], tmp / f"lib{name}.so", FLAGS), name)


# ----------------------------------------------------------------------------- C

@needs_cc
@pytest.mark.parametrize("family,dim", [("ref", 2), ("ref", 3), ("icnn", 2)])
def test_c_export_equals_the_torch_model_to_1e_12(family, dim, tmp_path):
    model, info = tiny_model(family, dim), run_info(dim)
    lib = build_c(model, info, tmp_path)
    target, scale = np.array(info["target"]), info["scale"]
    points = check_points(info, dim, target, scale, n=300, seed=1)
    errors = relative_errors(lib(points), reference_terms(model, points, target, scale))
    assert max(errors.values()) <= 1e-12, errors


@needs_cc
def test_c_export_at_the_target_and_outside_its_range(tmp_path):
    model, info = tiny_model(), run_info(2)
    lib = build_c(model, info, tmp_path)
    status, out = lib.eval_one(np.array(info["target"]))
    assert status == 0 and out["V"][0] == 0 and not out["gradV"].any() and out["Vdot"][0] == 0
    # f(target) = N(0) - N(0) with the second N(0) the torch constant of the CasADi twin: rounding only
    assert np.abs(out["f"]).max() <= 1e-14 * info["scale"]
    limit = lib.metadata["valid_input"]["max_abs_offset"]
    assert limit == model.energy.far_threshold * info["scale"]
    for bad in ([np.nan, 0.0], [np.inf, 0.0], [info["target"][0] + 1.01 * limit, info["target"][1]]):
        sentinel = {k: np.full(n, 7.0) for k, n in (("f", 2), ("V", 1), ("gradV", 2), ("Vdot", 1))}
        status, out = lib.eval_one(np.array(bad), sentinel)
        assert status == 1 and all((v == 7.0).all() for v in out.values())  # nothing written


@needs_cc
def test_the_reordered_dense_kernel_is_bit_identical_to_casadis(tmp_path):
    model, info = tiny_model(hidden=(24, 24)), run_info(2)
    result = export_model(model, "c", tmp_path, info=info, name="fast", check=False)
    assert result.metadata["dense_kernel"].startswith("lyapcert reordered")
    source = result.paths["source"].read_text()
    assert "LYAPCERT_RESTRICT" in source and reorder_dense_kernel(source)[1] is False  # applied once
    import casadi as ca
    from lyapcert.export import data_units_function

    plain_dir = tmp_path / "plain"
    plain_dir.mkdir()
    generator = ca.CodeGenerator("plain.c", {"with_header": True})
    generator.add(data_units_function(model, info["target"], info["scale"], "plain"))
    generator.generate(str(plain_dir) + "/")
    assert reorder_dense_kernel((plain_dir / "plain.c").read_text())[1]  # CasADi's template, as expected
    wrapper = source[source.index("/* ------------------------------------------------------------------ lyapcert"):]
    (plain_dir / "plain.c").write_text((plain_dir / "plain.c").read_text() + wrapper.replace("fast", "plain"))
    fast = CExport(compile_shared([result.paths["source"]], tmp_path / "libfast.so", FLAGS), "fast")
    plain = CExport(compile_shared([plain_dir / "plain.c"], tmp_path / "libplain.so", FLAGS), "plain")
    points = check_points(info, 2, np.array(info["target"]), info["scale"], n=100)
    a, b = fast(points), plain(points)
    assert all(np.array_equal(a[k], b[k]) for k in a)


@needs_cc
def test_the_c_files_carry_the_metadata(tmp_path):
    model, info = tiny_model(), run_info(2)
    result = export_model(model, "c", tmp_path, info=info, name="snake_field", check=False)
    meta = json.loads(result.paths["metadata"].read_text())
    assert meta["energy"]["family"] == "ref" and meta["dim"] == 2 and meta["target"] == info["target"]
    assert meta["scale"] == info["scale"] and meta["weights_sha256"] == weights_sha256(model)
    assert meta["verdicts"] == {"audit": None, "certify": None, "global": None}
    for path in (result.paths["source"], result.paths["header"]):
        head = path.read_text()[:3000]
        assert head.startswith("/*\n * lyapcert export 'snake_field'") and meta["weights_sha256"] in head
        assert "target: [-20.0, 35.0]" in head and "scale: 42.5" in head and "audit: not run" in head
    header = result.paths["header"].read_text()
    assert "#define snake_field_DIM 2" in header and "int snake_field_eval(" in header
    lib = CExport(compile_shared([result.paths["source"]], tmp_path / "lib.so", FLAGS), "snake_field")
    assert lib.metadata == {k: v for k, v in meta.items() if k != "check"}  # the same JSON, compiled in
    assert meta["check"] == {"passed": None, "note": "not checked (check=False)"}  # the file says it was not checked


def test_the_weights_hash_is_canonical():
    a, b = tiny_model(seed=0), tiny_model(seed=0)
    assert weights_sha256(a) == weights_sha256(b) and len(weights_sha256(a)) == 64
    with torch.no_grad():
        b.net.layers[0].bias[0] += 1e-15
    assert weights_sha256(a) != weights_sha256(b)


C_CALLER = r"""
#include <stdio.h>
#include "lyapcert_field.h"

int main(void) {
  double x[lyapcert_field_DIM] = {-30.0, 10.0};  /* a state, in the data's units */
  double f[lyapcert_field_DIM], V, gradV[lyapcert_field_DIM], Vdot;
  if (lyapcert_field_eval(x, f, &V, gradV, &Vdot) != 0) return 1;  /* NaN or out of range */
  printf("f = (%.17g, %.17g)  V = %.17g  Vdot = %.17g\n", f[0], f[1], V, Vdot);
  return 0;
}
"""

C_CLOSED_LOOP = r"""
#include <stddef.h>
#include "lyapcert_field.h"

/* RK4 at step dt from x0, `steps` steps; path gets steps + 1 states. Returns 0, or the step
   at which the field refused a state. Only the field is needed: V, gradV, Vdot are NULL. */
int simulate(const double *x0, double dt, int steps, double *path) {
  enum { N = lyapcert_field_DIM };
  static const double c[4] = {0.0, 0.5, 0.5, 1.0};
  double x[N], y[N], k[4][N];
  int s, i, j;
  for (i = 0; i < N; ++i) path[i] = x[i] = x0[i];
  for (s = 1; s <= steps; ++s) {
    for (j = 0; j < 4; ++j) {
      for (i = 0; i < N; ++i) y[i] = j ? x[i] + c[j] * dt * k[j - 1][i] : x[i];
      if (lyapcert_field_eval(y, k[j], NULL, NULL, NULL)) return s;
    }
    for (i = 0; i < N; ++i) path[s * N + i] = x[i] += dt / 6.0 * (k[0][i] + 2 * k[1][i] + 2 * k[2][i] + k[3][i]);
  }
  return 0;
}
"""


@needs_cc
def test_a_c_caller_compiles_and_prints_the_model_to_17_digits(tmp_path):
    model, info = tiny_model(), run_info(2)
    export_model(model, "c", tmp_path, info=info, check=False)
    (tmp_path / "caller.c").write_text(C_CALLER)
    exe = compile_shared([tmp_path / "caller.c", tmp_path / "lyapcert_field.c"], tmp_path / "caller", FLAGS, shared=False)
    printed = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.split()
    ref = reference_terms(model, np.array([[-30.0, 10.0]]), np.array(info["target"]), info["scale"])
    f = np.array([float(printed[2].strip("(,")), float(printed[3].strip(")"))])
    assert np.allclose(f, ref["f"][0], rtol=1e-12, atol=0)
    assert np.isclose(float(printed[6]), ref["V"][0], rtol=1e-12) and np.isclose(float(printed[9]), ref["Vdot"][0], rtol=1e-12)


@needs_cc
def test_the_c_caller_printed_in_the_docs_compiles_and_runs(tmp_path):
    import re
    from pathlib import Path

    page = (Path(__file__).parents[2] / "docs" / "verification" / "export.md").read_text()
    caller = page.split("A C caller")[1].split("```c\n")[1].split("```")[0]
    model, info = tiny_model(), run_info(2)
    export_model(model, "c", tmp_path, info=info, check=False)
    (tmp_path / "caller.c").write_text(caller)
    exe = compile_shared([tmp_path / "caller.c", tmp_path / "lyapcert_field.c"], tmp_path / "caller", FLAGS, shared=False)
    printed = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout
    numbers = [float(v) for v in re.findall(r"[-+]?\d+\.?\d*(?:e[-+]?\d+)?", printed)]
    ref = reference_terms(model, np.array([[-30.0, 10.0]]), np.array(info["target"]), info["scale"])
    want = [*ref["f"][0], ref["V"][0], ref["Vdot"][0]]
    assert np.allclose(numbers, want, rtol=1e-5), (printed, want)  # %g prints 6 digits


@needs_cc
def test_closed_loop_in_c_matches_the_python_rollouts_on_lasa(tmp_path):
    import ctypes

    from lyapcert.data import load_lasa
    from lyapcert.fit.pipeline import RolloutSettings, data_info
    from lyapcert.rollout import rollout

    demos = load_lasa("Angle", downsample=5)
    model, info = tiny_model(seed=3), data_info(demos)
    settings = RolloutSettings(horizon_factor=0.25).resolve(demos)  # a quarter of the longest demo: ~55 RK4 steps
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # batches of 7 states: threads only cost (and far more on a busy machine)
    try:
        python = rollout(model, demos.starts(scaled=True), **settings).map(demos.from_scaled)
    finally:
        torch.set_num_threads(threads)
    export_model(model, "c", tmp_path, info=info, check=False)
    (tmp_path / "loop.c").write_text(C_CLOSED_LOOP)
    lib = ctypes.CDLL(str(compile_shared([tmp_path / "loop.c", tmp_path / "lyapcert_field.c"], tmp_path / "libloop.so", FLAGS)))
    double_p = ctypes.POINTER(ctypes.c_double)
    lib.simulate.argtypes = [double_p, ctypes.c_double, ctypes.c_int, double_p]
    worst = 0.0
    for start, path in zip(demos.starts(scaled=False), python.paths):
        out = np.zeros_like(path)
        assert lib.simulate(np.ascontiguousarray(start).ctypes.data_as(double_p), settings["dt"], len(path) - 1,
                            out.ctypes.data_as(double_p)) == 0
        worst = max(worst, float(np.abs(out - path).max()))
    assert len(python.paths) == demos.n_demos and worst <= 1e-9 * demos.scale, worst


# ----------------------------------------------------------------------------- ONNX and CasADi

@needs_onnx
@pytest.mark.parametrize("family,dim", [("ref", 2), ("ref", 3), ("sos", 2)])
def test_onnx_export_equals_the_torch_model_through_onnxruntime(family, dim, tmp_path):
    model, info = tiny_model(family, dim), run_info(dim)
    result = export_model(model, "onnx", tmp_path, info=info, check=False)
    target, scale = np.array(info["target"]), info["scale"]
    points = check_points(info, dim, target, scale, n=300, seed=2)
    got = onnx_evaluator(result.paths["model"])(points)
    assert got["f"].dtype == np.float64 and got["f"].shape == (300, dim) and got["V"].shape == (300,)
    errors = relative_errors(got, reference_terms(model, points, target, scale))
    assert max(errors.values()) <= 1e-9, errors  # float64 graph; observed ~1e-13


@needs_onnx
def test_onnx_metadata_props(tmp_path):
    import onnx

    model, info = tiny_model(), run_info(2)
    result = export_model(model, "onnx", tmp_path, info=info, name="angle", check=False)
    props = {p.key: p.value for p in onnx.load(str(result.paths["model"])).metadata_props}
    assert props["energy"] == "ref" and props["dim"] == "2" and json.loads(props["target"]) == info["target"]
    assert float(props["scale"]) == info["scale"] and props["weights_sha256"] == weights_sha256(model)
    assert props["audit"] == "not run" and json.loads(props["lyapcert"])["name"] == "angle"


@needs_onnx
def test_onnx_export_of_a_model_with_autograd_gradients_and_without_onnxruntime(tmp_path, monkeypatch):
    torch.manual_seed(0)
    model = StableDynamics(make("qf", 2), hidden=(8,), grad_method="autograd")  # traced with its closed form
    result = export_model(model, "onnx", tmp_path, info=run_info(2), check_points=100)
    assert result.check["passed"], result.check
    monkeypatch.setitem(sys.modules, "onnxruntime", None)
    with pytest.raises(MissingDependencyError, match="onnxruntime.*--no-check"):
        export_model(model, "onnx", tmp_path / "b", info=run_info(2))
    assert export_model(model, "onnx", tmp_path / "b", info=run_info(2), check=False).check is None


def test_casadi_export_round_trips(tmp_path):
    model, info = tiny_model(), run_info(2)
    result = export_model(model, "casadi", tmp_path, info=info, check=False)
    assert result.paths["function"].suffix == ".casadi" and result.paths["metadata"].name == "lyapcert_field.casadi.json"
    target, scale = np.array(info["target"]), info["scale"]
    points = check_points(info, 2, target, scale, n=200)
    errors = relative_errors(casadi_evaluator(result.paths["function"])(points), reference_terms(model, points, target, scale))
    assert max(errors.values()) <= 1e-12, errors


def test_onnx_without_its_packages_is_one_clear_error(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "onnx", None)  # import onnx raises ImportError
    with pytest.raises(MissingDependencyError, match=r'onnx.*pip install "lyapcert\[export\]"') as err:
        export_model(tiny_model(), "onnx", tmp_path, check=False)
    assert isinstance(err.value, ImportError) and not any(tmp_path.iterdir())


def test_bad_format_and_name_are_refused(tmp_path):
    with pytest.raises(UnknownNameError, match="c, onnx, casadi"):
        export_model(tiny_model(), "tflite", tmp_path)
    with pytest.raises(InvalidInputError, match="C identifier"):
        export_model(tiny_model(), "c", tmp_path, name="my-field")


# ----------------------------------------------------------------------------- runs and verdicts

def save_run(tmp_path: Path, dim: int = 2) -> Path:
    run = tmp_path / "run"
    tiny_model(dim=dim).save(run / "model.pt", extra=run_info(dim))
    return run


def test_verdicts_of_the_run_go_into_the_export(tmp_path):
    from lyapcert.verify import audit

    run = save_run(tmp_path)
    model = tiny_model()
    report = audit(model.energy, model, domain=([-1, -1], [1, 1]), budget=400, top_k=1, random_starts=1, max_iter=5)
    report.save(run, figure=False)
    cert = {"format": "lyapcert-certificate/1", "dim": 2, "certified": True, "verdict": "certified on D minus B(r_min)",
            "lo": [-1, -1], "hi": [1, 1], "r_min": 0.02, "n_counterexamples": 0, "model_sha256": model_sha256(model)}
    (run / "certificate.json").write_text(json.dumps(cert))
    result = export_run(run, "casadi", check=False)
    v = result.metadata["verdicts"]
    assert v["audit"]["verdict"] == report.verdict and v["audit"]["counterexamples_found"] == report.found
    assert v["certify"]["certified"] and v["certify"]["box_data_units"]["lo"] == [-20.0 - 42.5, 35.0 - 42.5]
    assert v["global"] is None and v["audit"]["binding"] == v["certify"]["binding"] == "bound"
    # a report without a hash (written before lyapcert recorded one) is no verdict on the model
    (run / "certificate.json").write_text(json.dumps({k: x for k, x in cert.items() if k != "model_sha256"}))
    v = export_run(run, "casadi", check=False).metadata["verdicts"]["certify"]
    assert v["binding"] == "unbound" and not v["certified"] and v["verdict"] is None
    assert result.paths["function"].parent == run / "export"
    (run / "global_certificate.json").write_text(json.dumps({"format": "lyapcert-global-certificate/1", "dim": 3}))
    with pytest.raises(ModelFileError, match="3-D model, but the run's model is 2-D"):
        export_run(run, "casadi", check=False)


# ----------------------------------------------------------------------------- command line

@needs_cc
def test_cli_export_c_checks_against_the_model(tmp_path, capsys):
    run = save_run(tmp_path)
    assert main(["export", str(run), "--format", "c", "--out", str(tmp_path / "out"), "--cflags=-O1"]) == 0
    out = capsys.readouterr().out
    assert "check passed" in out and "weights sha256: " in out and "audit: not run" in out
    assert {p.name for p in (tmp_path / "out").iterdir()} == {"lyapcert_field.c", "lyapcert_field.h", "lyapcert_field_metadata.json"}


@pytest.mark.parametrize("argv", [
    ["export", "nowhere"],                          # ModelFileError: no model
    ["export", "RUN", "--format", "tflite"],        # UnknownNameError
    ["export", "RUN", "--name", "1field"],          # InvalidInputError
    ["export", "RUN", "--format", "onnx"],          # MissingDependencyError (onnx hidden below)
])
def test_cli_export_errors_are_one_line_and_exit_2(argv, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setitem(sys.modules, "onnx", None)
    tiny_model(hidden=(4,)).save(tmp_path / "RUN" / "model.pt", extra=run_info(2))
    assert main([*argv, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("lyapcert export: error: ") and err.count("\n") == 1, err
    assert not (tmp_path / "out").exists()


# ----------------------------------------------------------------------------- the check's rule (issue #25)

def test_vdot_is_measured_against_its_summands_not_its_value():
    from lyapcert.export.check import TOLERANCES, error_scales

    # the field nearly along a level set: Vdot = g . f = 1e-6 from summands of size 100
    ref = {"f": np.array([[100.0, 100.0]]), "V": np.array([1.0]), "gradV": np.array([[1.0, -1.0 + 1e-8]]),
           "Vdot": np.array([1e-6])}
    S = error_scales(ref)["Vdot"][0]
    assert S == pytest.approx(400.0)
    tol = TOLERANCES["c"]

    def with_vdot_error(err):
        return {**ref, "Vdot": ref["Vdot"] + err}

    # an error at the accuracy of f and gradV (tol of the summands) passes, though it is 0.4 relative to Vdot
    assert relative_errors(with_vdot_error(0.9 * tol * S), ref)["Vdot"] <= tol
    # an error beyond what f and gradV explain fails
    assert relative_errors(with_vdot_error(10 * tol * S), ref)["Vdot"] > tol
    assert relative_errors({**ref, "Vdot": np.array([np.nan])}, ref)["Vdot"] == np.inf


def test_an_export_wrong_by_more_than_the_bound_fails_its_check_and_writes_nothing(tmp_path, monkeypatch):
    import lyapcert.export.exporter as exporter
    from lyapcert.export.check import error_scales

    model, info = tiny_model(), run_info(2)
    real = exporter.casadi_evaluator

    def planted(path):  # the artefact's Vdot off by 1e-9 of its summands' size
        evaluate = real(path)

        def wrong(points):
            out = evaluate(points)
            return {**out, "Vdot": out["Vdot"] + 1e-9 * error_scales(out)["Vdot"]}

        return wrong

    monkeypatch.setattr(exporter, "casadi_evaluator", planted)
    result = export_model(model, "casadi", tmp_path / "out", info=info)
    assert not result.check["passed"] and result.check["max_relative_error"]["Vdot"] > 1e-10
    assert result.paths == {} and "nothing was written" in result.note and not (tmp_path / "out").exists()
    monkeypatch.undo()
    result = export_model(model, "casadi", tmp_path / "out", info=info)  # the true export passes and is installed
    assert result.check["passed"] and json.loads(result.paths["metadata"].read_text())["check"]["passed"] is True
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["lyapcert_field.casadi", "lyapcert_field.casadi.json"]


@needs_cc
def test_a_failed_build_leaves_no_files_that_look_like_an_export(tmp_path, capsys):
    run = save_run(tmp_path)
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "mine.txt").write_text("kept")
    assert main(["export", str(run), "--format", "c", "--out", str(tmp_path / "out"), "--cflags=-Onope"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("lyapcert export: error: ") and "-Onope" in err and err.count("\n") == 1
    assert [p.name for p in (tmp_path / "out").iterdir()] == ["mine.txt"]  # no .c, no .h, no temporary folder
    assert main(["export", str(run), "--format", "c", "--cflags=-Onope"]) == 2
    assert not (run / "export").exists()


def short_fit(shape: str, epochs: int, seed: int, hidden: list[int]):
    from lyapcert import load_lasa
    from lyapcert.fit import fit_model

    return fit_model(load_lasa(shape), "ref", field_options={"hidden": hidden}, epochs=epochs, seed=seed, progress=False)


@needs_cc
@pytest.mark.slow
@pytest.mark.parametrize("shape,epochs,seed", [("Snake", 20, 0), ("Leaf_1", 30, 1), ("Leaf_1", 30, 2), ("Leaf_1", 30, 3)])
def test_the_c_export_of_ordinary_short_fits_passes_its_check(shape, epochs, seed, tmp_path):
    """The issue's four fits (reported failing the old check, Vdot ~1e-12 relative to a Vdot near zero; at this
    commit's trainer they pass both rules, so the planted near-zero Vdot above is what fails on the old rule)."""
    fitted = short_fit(shape, epochs, seed, [16, 16])
    run = tmp_path / "run"
    fitted.save(run, figure=False)
    result = export_run(run, "c", cflags=FLAGS)
    assert result.check["passed"], result.check
