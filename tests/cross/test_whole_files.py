"""Files that are whole or absent, and runs that are one unit (issue #25): a full disk keeps the
previous file and leaves no temporary one; a folder that cannot be written is refused before the
audit or the export runs; ``lyapcert fit`` over a run is refused unless ``--force``, which removes
the old run's reports; Ctrl-C while a run is saved leaves the old run, not half of the new one."""

from __future__ import annotations

import errno
import json
from pathlib import Path

import numpy as np
import pytest
import torch

import lyapcert.atomic
import lyapcert.cli.audit
import lyapcert.cli.fit
import lyapcert.data.files
import lyapcert.dynamics
import lyapcert.export.exporter
import lyapcert.run.folder
import lyapcert.verify.boxproof.report
from lyapcert.cli import main
from lyapcert.data import from_arrays
from lyapcert.dynamics import StableDynamics, load_model
from lyapcert.energies import make
from lyapcert.errors import FileWriteError
from lyapcert.fingerprint import model_sha256
from lyapcert.fit import fit_model
from lyapcert.verify import audit

FIT = ["--energy", "qf", "--hidden", "6", "--trainer", "adam", "--epochs", "2", "--no-figure", "--quiet"]


def tiny_data(folder: Path) -> list[str]:
    """``--data FILE`` of two short 2-D demonstrations (a fit of a few seconds)."""
    demos = from_arrays([np.linspace([1.0, 1.0], [0.0, 0.0], 20), np.linspace([-1.0, 0.5], [0.0, 0.0], 20)], dt=0.05)
    return ["--data", str(lyapcert.data.files.save_npz(demos, folder / "demos.npz"))]


def tiny(seed: int = 0) -> StableDynamics:
    torch.manual_seed(seed)
    return StableDynamics(make("qf", 2), hidden=(6,))


def leftovers(folder: Path) -> list[str]:
    """Temporary files or folders of lyapcert.atomic left anywhere under ``folder``."""
    return [str(p) for p in folder.rglob("*") if lyapcert.atomic.is_temporary(p)]


def disk_full_after(n_bytes: int):
    """A ``torch.save`` that writes ``n_bytes`` of the real file, then fails as a full disk does."""
    real = torch.save

    def save(obj, path, *args, **kwargs):
        real(obj, path, *args, **kwargs)
        data = Path(path).read_bytes()[:n_bytes]
        Path(path).write_bytes(data)
        raise OSError(errno.ENOSPC, "No space left on device")

    return save


def test_a_full_disk_keeps_the_previous_model_and_leaves_no_temporary_file(tmp_path, monkeypatch):
    old, new = tiny(0), tiny(1)
    path = old.save(tmp_path / "model.pt")
    monkeypatch.setattr(lyapcert.dynamics.torch, "save", disk_full_after(100))
    with pytest.raises(FileWriteError) as info:
        new.save(path)
    msg = str(info.value)
    assert str(path) in msg and "no space left on the device" in msg and "previous file was kept" in msg and "\n" not in msg
    monkeypatch.undo()
    assert model_sha256(load_model(path)[0]) == model_sha256(old)  # the old model, whole
    assert leftovers(tmp_path) == []


def test_a_full_disk_while_a_report_is_written_keeps_the_previous_report(tmp_path, monkeypatch):
    model = tiny()
    report = audit(model.energy, model, domain=([-1, -1], [1, 1]), budget=100, top_k=0, random_starts=1, max_iter=2)
    path = report.save(tmp_path, figure=False)["json"]
    before = path.read_bytes()

    def full(*args):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(lyapcert.atomic, "_fsync", full)  # the write reached the disk's limit before it was synced
    report.notes.append("a second version")
    with pytest.raises(FileWriteError, match="no space left"):
        report.save(tmp_path, figure=False)
    assert path.read_bytes() == before and leftovers(tmp_path) == []


def small_run(tmp_path: Path, seed: int = 0):
    demos = from_arrays([np.linspace([1.0, 1.0], [0.0, 0.0], 20), np.linspace([-1.0, 0.5], [0.0, 0.0], 20)], dt=0.05)
    return fit_model(demos, "qf", field_options={"hidden": [6]}, epochs=2, trainer="adam", seed=seed, progress=False)


def test_ctrl_c_while_a_run_is_saved_leaves_the_old_run(tmp_path, monkeypatch):
    out = tmp_path / "run"
    small_run(tmp_path, 0).save(out, figure=False)
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(lyapcert.run.folder, "save_npz", interrupted)  # after model.pt, summary.json, loss.json
    with pytest.raises(KeyboardInterrupt):
        small_run(tmp_path, 1).save(out, figure=False, overwrite=True)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before and leftovers(tmp_path) == []
    with pytest.raises(KeyboardInterrupt):  # a new folder: none at all, not half a run
        small_run(tmp_path, 1).save(tmp_path / "fresh", figure=False)
    assert not (tmp_path / "fresh").exists() and leftovers(tmp_path) == []


def test_a_saved_run_records_its_model_hash(tmp_path):
    run = small_run(tmp_path)
    paths = run.save(tmp_path / "run", figure=False)
    assert json.loads(paths["summary"].read_text())["model_sha256"] == model_sha256(run.model)
    assert set(paths) >= {"model", "summary", "loss", "demonstrations"} and all(p.parent == tmp_path / "run" for p in paths.values())


def test_fit_over_a_run_is_refused_before_training_unless_force(tmp_path, monkeypatch, capsys):
    out, data = tmp_path / "run", tiny_data(tmp_path)
    assert main(["fit", *FIT, *data, "--out", str(out)]) in (0, 1)
    planted = {"audit.json": "{}", "certificate.json": "{}", "certificate.leaves.npz": "x", "audit.png": "x"}
    for name, text in planted.items():
        (out / name).write_text(text)
    (out / "export").mkdir()
    (out / "export" / "lyapcert_field.c").write_text("/* old */")
    (out / "notes.txt").write_text("mine")
    model_before = (out / "model.pt").read_bytes()
    trained = []
    monkeypatch.setattr(lyapcert.cli.fit, "fit_model", lambda *a, **k: trained.append(1) or pytest.fail("trained"))
    capsys.readouterr()
    assert main(["fit", *FIT, *data, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("lyapcert fit: error: ") and err.count("\n") == 1 and "--force" in err and "already holds a run" in err
    assert trained == [] and (out / "model.pt").read_bytes() == model_before
    monkeypatch.undo()
    assert main(["fit", *FIT, *data, "--seed", "3", "--out", str(out), "--force"]) in (0, 1)
    names = {p.name for p in out.iterdir()}
    assert not names & {*planted, "export"}, names  # the old model's reports and exports are gone
    assert {"model.pt", "summary.json", "notes.txt"} <= names and (out / "notes.txt").read_text() == "mine"
    assert (out / "model.pt").read_bytes() != model_before and leftovers(tmp_path) == []


def test_an_unwritable_run_folder_is_refused_before_the_audit_runs(tmp_path, monkeypatch, capsys):
    run = tmp_path / "run"
    tiny().save(run / "model.pt", extra={"data_box": {"lo": [-1, -1], "hi": [1, 1]}})
    (tmp_path / "a_file").write_text("")
    monkeypatch.setattr(lyapcert.cli.audit, "audit", lambda *a, **k: pytest.fail("the audit ran"))
    assert main(["audit", str(run), "--out", str(tmp_path / "a_file" / "out")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("lyapcert audit: error: --out ") and "is an existing file" in err and err.count("\n") == 1
    real_open = open

    def read_only(path, mode="r", *args, **kwargs):  # the run folder refuses new files (as a read-only mount)
        if "w" in mode and Path(path).parent == run:
            raise PermissionError(errno.EACCES, "Permission denied", str(path))
        return real_open(path, mode, *args, **kwargs)

    monkeypatch.setattr(lyapcert.atomic, "open", read_only, raising=False)
    assert main(["audit", str(run)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"lyapcert audit: error: cannot write into {run}: permission denied") and err.count("\n") == 1
    monkeypatch.setattr(lyapcert.export.exporter, "_write_and_check", lambda *a, **k: pytest.fail("the export ran"))
    assert main(["export", str(run), "--out", str(run), "--no-check"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"lyapcert export: error: cannot write into {run}: permission denied") and err.count("\n") == 1


def test_save_npz_and_figures_write_atomically(tmp_path, monkeypatch):
    run = small_run(tmp_path)
    path = lyapcert.data.files.save_npz(run.demos, tmp_path / "d.npz")
    before = path.read_bytes()
    real_savez = np.savez

    def half(fh, **arrays):
        real_savez(fh, **arrays)
        fh.truncate(50)
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(lyapcert.data.files.np, "savez", half)
    with pytest.raises(FileWriteError, match="no space left"):
        lyapcert.data.files.save_npz(run.demos, path)
    assert path.read_bytes() == before and leftovers(tmp_path) == []


def test_a_large_certificate_keeps_its_leaves_in_a_sidecar_bound_by_its_hash(tmp_path):
    from lyapcert.errors import InvalidInputError, ModelFileError
    from lyapcert.verify import certify
    from lyapcert.verify.boxproof.report import INLINE_LEAVES, CertificateReport

    model = tiny()
    report = certify(model.energy, model, domain=([-1, -1], [1, 1]), max_boxes=300, time_limit=5)
    rng, n = np.random.default_rng(0), INLINE_LEAVES * 3
    lo = rng.uniform(-1, 0, (n, 2))
    report.leaves = {"lo": lo, "hi": lo + 0.5, "status": rng.integers(0, 4, n).astype(np.int8),
                     "depth": rng.integers(0, 30, n).astype(np.int16), "proved": rng.random((n, len(report.conditions))) < 0.5}
    paths = report.save(tmp_path, figure=False)
    inline = len(json.dumps(report.to_json(leaves=True)))
    assert paths["leaves"].name == "certificate.leaves.npz" and paths["json"].stat().st_size < inline / 20
    back = CertificateReport.load(paths["json"])
    assert all(np.array_equal(back.leaves[k], report.leaves[k]) for k in report.leaves)
    with pytest.raises(InvalidInputError, match="CertificateReport.load"):
        CertificateReport.from_json(paths["json"].read_text())  # the JSON alone does not hold the leaves
    other = dict(report.leaves, status=np.zeros(n, dtype=np.int8))
    paths["leaves"].write_bytes(lyapcert.verify.boxproof.report.leaves_npz(other))  # another certificate's leaves
    with pytest.raises(ModelFileError, match="not the sidecar its certificate was written with"):
        CertificateReport.load(paths["json"])
    report.leaves = {k: v[:10] for k, v in report.leaves.items()}  # small again: inline, the old sidecar removed
    paths = report.save(tmp_path, figure=False)
    assert "leaves" not in paths and not (tmp_path / "certificate.leaves.npz").exists()
    assert len(CertificateReport.load(paths["json"]).leaves["status"]) == 10
