"""Reports and exports bound to the model by the hash of its weights, not by file times (issue #25,
false verdict 7): a certificate of model A copied back over a run of model B, with a newer
mtime, is not "certified" in B's export; every report records the hash of what it verified."""

from __future__ import annotations

import json
import os
import shutil
import time

import casadi as ca
import numpy as np
import pytest
import torch

from lyapcert.cli import main
from lyapcert.data import from_arrays, save_npz
from lyapcert.dynamics import StableDynamics, load_model
from lyapcert.energies import make
from lyapcert.errors import ModelFileError, StaleReportError
from lyapcert.export import export_run
from lyapcert.fingerprint import model_sha256
from lyapcert.verify import audit, certify, certify_global
from lyapcert.verify.falsify.report import AuditReport
from lyapcert.verify.boxproof.report import CertificateReport
from lyapcert.verify.core.report_base import binding

FIT = ["--energy", "qf", "--hidden", "8", "--trainer", "adam", "--epochs", "3", "--no-figure", "--quiet"]
AUDIT = ["--budget", "200", "--top-k", "1", "--random-starts", "1", "--max-iter", "3", "--no-figure", "--certify",
         "--certify-time", "20"]
REPORTS = ("audit.json", "certificate.json")


def test_a_certificate_copied_back_over_another_model_is_not_its_verdict(tmp_path, capsys):
    run, saved = tmp_path / "run", tmp_path / "reports_of_A"
    demos = from_arrays([np.linspace([1.0, 1.0], [0.0, 0.0], 20), np.linspace([-1.0, 0.5], [0.0, 0.0], 20)], dt=0.05)
    data = ["--data", str(save_npz(demos, tmp_path / "demos.npz"))]
    assert main(["fit", *FIT, *data, "--seed", "0", "--out", str(run)]) in (0, 1)
    main(["audit", str(run), *AUDIT])
    model_a, _ = load_model(run)
    cert_a = json.loads((run / "certificate.json").read_text())
    assert cert_a["certified"] and cert_a["model_sha256"] == model_sha256(model_a)  # A is certified, and says for whom
    saved.mkdir()
    for name in REPORTS:
        shutil.copy2(run / name, saved / name)
    assert main(["fit", *FIT, *data, "--seed", "1", "--out", str(run), "--force"]) in (0, 1)  # model B over A
    assert not any((run / name).exists() for name in REPORTS)  # --force removed A's reports
    time.sleep(0.01)
    for name in REPORTS:  # what git checkout / cp -r / unzip can produce: A's reports, newer than B's model.pt
        shutil.copy(saved / name, run / name)
        os.utime(run / name, (time.time() + 60, time.time() + 60))
    model_b, _ = load_model(run)
    assert model_sha256(model_b) != model_sha256(model_a)
    meta = export_run(run, "casadi", check=False).metadata
    cert = meta["verdicts"]["certify"]
    assert cert["binding"] == "stale" and cert["stale"] is True and cert["certified"] is False and cert["verdict"] is None
    assert cert["report_model_sha256"] == model_sha256(model_a) and meta["model_sha256"] == model_sha256(model_b)
    assert meta["verdicts"]["audit"]["stale"] and meta["verdicts"]["audit"]["counterexamples_found"] is None
    exported = json.loads((run / "export" / "lyapcert_field.casadi.json").read_text())
    assert exported["verdicts"]["certify"]["certified"] is False and "certified on" not in json.dumps(
        {k: v for k, v in exported["verdicts"]["certify"].items() if k != "report_verdict"})
    capsys.readouterr()
    assert main(["export", str(run), "--format", "casadi", "--no-check"]) == 0
    out = capsys.readouterr().out
    assert "certify: stale report (about model " + model_sha256(model_a)[:12] in out
    with pytest.raises(StaleReportError, match=f"{model_sha256(model_a)[:12]}.*{model_sha256(model_b)[:12]}.*lyapcert audit"):
        CertificateReport.load(run / "certificate.json", model=model_b)
    assert CertificateReport.load(saved / "certificate.json", model=model_a).certified  # A's own report still reads


def tiny(family: str = "qf", dim: int = 2, seed: int = 0) -> StableDynamics:
    torch.manual_seed(seed)
    return StableDynamics(make(family, dim), hidden=(6,))


def test_every_report_records_the_hash_of_what_it_verified():
    model, box = tiny(), ([-1, -1], [1, 1])
    sha = model_sha256(model)
    reports = [audit(model.energy, model, domain=box, budget=100, top_k=0, random_starts=1, max_iter=2),
               certify(model.energy, model, domain=box, max_boxes=200, time_limit=5),
               certify_global(model, time_limit=2, max_cells=200, falsifier_samples=100, binding_samples=16)]
    for report in reports:
        assert report.model_sha256 == sha and report.binding_to(model) == "bound"
        assert f"model:  sha256 {sha[:12]}" in report.to_text()
        again = type(report).from_json(json.loads(json.dumps(report.to_json())))
        assert again.model_sha256 == sha
    other = tiny(seed=1)
    assert reports[1].binding_to(other) == "stale"
    with pytest.raises(StaleReportError, match="not the model at hand"):
        reports[1].check_bound(other)
    # the energy alone: bound to the energy's hash
    alone = certify(model.energy, None, domain=box, max_boxes=200, time_limit=5)
    assert alone.model_sha256 == model_sha256(model.energy)


def test_a_plain_casadi_function_is_unbound_and_never_a_models_verdict(tmp_path):
    x = ca.SX.sym("x", 2, 1)
    V = ca.Function("V", [x], [ca.dot(x, x)])
    report = certify(V, None, domain=([-1, -1], [1, 1]), max_boxes=200, time_limit=5)
    assert report.model_sha256 is None and report.model_hash_of == "unbound" and "model:  unbound" in report.to_text()
    path = report.save(tmp_path, figure=False)["json"]
    with pytest.raises(StaleReportError, match="not bound to any model"):
        CertificateReport.load(path, model=tiny())
    # a report written before the hash existed reads back unbound
    d = json.loads(path.read_text())
    d.pop("model_sha256"), d.pop("model_hash_of")
    assert CertificateReport.from_json(d).binding_to(tiny()) == "unbound"


def test_a_pair_of_energy_and_other_field_is_bound_to_both():
    a, b = tiny(seed=0), tiny(seed=1)
    pair = binding(a.energy, b)["model_sha256"]
    assert pair not in (None, model_sha256(a), model_sha256(b)) and pair == binding(a.energy, b)["model_sha256"]
    assert binding(b.energy, b)["model_sha256"] == model_sha256(b)


def test_an_onnx_file_is_bound_to_its_bytes(tmp_path):
    pytest.importorskip("onnx")
    pytest.importorskip("onnxruntime")
    import hashlib

    from lyapcert.verify import from_onnx

    class Quad(torch.nn.Module):
        def forward(self, x):
            return (x * x).sum(dim=1, keepdim=True)

    path = tmp_path / "v.onnx"
    torch.onnx.export(Quad(), (torch.zeros(1, 2),), str(path), input_names=["x"], output_names=["V"], dynamo=False)
    V = from_onnx(path, dim=2)
    report = certify(V, None, domain=([-1, -1], [1, 1]), max_boxes=200, time_limit=5)
    assert report.model_sha256 == hashlib.sha256(path.read_bytes()).hexdigest()
    assert report.model_hash_of == "the ONNX file's bytes"


def test_a_truncated_or_empty_report_is_one_line_naming_the_file(tmp_path):
    model = tiny()
    model.save(tmp_path / "model.pt")
    report = audit(model.energy, model, domain=([-1, -1], [1, 1]), budget=100, top_k=0, random_starts=1, max_iter=2)
    path = report.save(tmp_path, figure=False)["json"]
    full = path.read_bytes()
    for damaged, what in ((b"", "is empty"), (full[: len(full) // 2], "is not complete JSON")):
        path.write_bytes(damaged)
        with pytest.raises(ModelFileError, match=f"{path}.*{what}") as info:
            AuditReport.load(path)
        assert "\n" not in str(info.value)
        with pytest.raises(ModelFileError, match=what):
            export_run(tmp_path, "casadi", check=False)


def _with_model(folder, model):
    model.save(folder / "model.pt")
    return folder


def test_the_binding_of_reports_in_an_export_follows_the_weights_not_the_time(tmp_path):
    model = tiny()
    run = _with_model(tmp_path / "run", model)
    report = certify(model.energy, model, domain=([-1, -1], [1, 1]), max_boxes=400, time_limit=5)
    report.save(run, figure=False)
    os.utime(run / "certificate.json", (1, 1))  # older than model.pt: still this model's
    v = export_run(run, "casadi", check=False).metadata["verdicts"]["certify"]
    assert v["binding"] == "bound" and v["certified"] == report.certified and v["verdict"] == report.verdict
    with torch.no_grad():
        next(model.net.parameters()).view(-1)[0] += np.finfo(float).eps  # one weight, one ulp-ish
    model.save(run / "model.pt")
    os.utime(run / "model.pt", (1, 1))  # the changed model older than the report: stale all the same
    v = export_run(run, "casadi", check=False).metadata["verdicts"]["certify"]
    assert v["binding"] == "stale" and v["certified"] is False
