"""``lyapcert bench`` / :mod:`lyapcert.bench`: CI-sized sweeps (inline, process pool, Dask)."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from lyapcert.bench.cells import CERT_VERDICTS, COLUMNS, SweepSettings
from lyapcert.bench.shapes import resolve_shapes
from lyapcert.bench.store import summarise
from lyapcert.bench.record import SweepOptionsError
from lyapcert.bench.sweep import run_sweep
from lyapcert.errors import UnknownNameError
from lyapcert.bench.tables import summary_markdown
from lyapcert.cli import build_parser, main
from lyapcert.cli.bench import settings_from_args

ENERGIES = ["qf", "ref"]
SHAPES = ["Line"]
METRICS = ("sea_mean", "v_rmse", "dtw_mean", "final_distance_max", "e1", "e2")


def tiny(**kw) -> SweepSettings:
    return SweepSettings.small(epochs=10, audit_budget=200, threads=1, **kw)


@pytest.fixture(scope="module")
def inline_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench_inline")
    rows = run_sweep(ENERGIES, SHAPES, 1, out, settings=tiny(), progress=False, command="lyapcert bench --small (test)")
    return out, rows


def _same(a: dict, b: dict) -> None:
    for key in ("energy", "shape", "seed", "fit", "epochs", "status", "all_converged", "n_converged",
                "audit_verdict", *[c for c in COLUMNS if c.startswith("audit_") and c != "audit_s"]):
        assert a[key] == b[key], key
    for key in METRICS:
        assert np.isclose(a[key], b[key], rtol=1e-6, equal_nan=True), f"{a['energy']} {key}: {a[key]!r} != {b[key]!r}"


def test_groups():
    assert len(resolve_shapes("all26")) == 26
    assert resolve_shapes("multi") == [f"Multi_Models_{k}" for k in range(1, 5)]
    assert len(resolve_shapes("hardest6,Snake")) == 6  # duplicates dropped
    assert "loop_out" in resolve_shapes("curated")
    assert resolve_shapes("Line, Sine") == ["Line", "Sine"]


def test_inline_files_and_columns(inline_run):
    out, rows = inline_run
    assert len(rows) == 2 and {r["energy"] for r in rows} == set(ENERGIES)
    for e in ENERGIES:
        assert (out / "cells" / f"{e}__Line__0.json").is_file()
    assert not list((out / "cells").glob("*.tmp"))
    for r in rows:
        assert r["status"] == "ok", r["error"]
        for key in (*METRICS, "train_s", "eval_s", "audit_s"):
            assert math.isfinite(r[key]), key
        assert isinstance(r["all_converged"], bool)
        assert r["audit_verdict"]
        assert all(isinstance(r[f"audit_{c}"], int) for c in ("positivity", "decrease"))
        assert math.isnan(r["radial_resolved_share"]) and r["radial_witnesses"] == 0  # Line has no contradictions
        assert r["v_rmse_coord"] == pytest.approx(r["v_rmse"] / math.sqrt(r["dim"]))  # both definitions
        assert 0 < r["v_rmse_rel"] and r["sea_median"] >= 0
        assert math.isfinite(r["train_loss"]) and r["adam_epochs"] == r["epochs"] == 10  # the converged trainer's record
        assert 0 < r["polish_iterations"] <= 10
    with open(out / "cells.csv") as fh:
        reader = csv.DictReader(fh)
        assert tuple(reader.fieldnames) == COLUMNS
        csv_rows = list(reader)
    assert len(csv_rows) == 2
    for r in csv_rows:
        assert all(math.isfinite(float(r[k])) for k in METRICS)
    js = json.loads((out / "cells.json").read_text())
    assert len(js) == 2 and all(set(COLUMNS) == set(r) for r in js)
    assert all(js[i]["v_rmse"] == pytest.approx(rows[i]["v_rmse"]) for i in range(2))
    cell = json.loads((out / "cells" / "qf__Line__0.json").read_text())
    assert len(cell["details"]["sea"]) == rows[0]["n_demos"]
    conv = cell["details"]["convergence"]
    assert conv["best_loss"] == pytest.approx(rows[0]["train_loss"]) and conv["polish"]["evaluations"] >= 1


def test_rerun_skips_done_cells(inline_run, monkeypatch):
    out, rows = inline_run
    files = sorted((out / "cells").glob("*.json"))
    mtimes = [p.stat().st_mtime_ns for p in files]
    calls = []

    def counting_fit(*a, **k):
        calls.append(1)
        raise AssertionError("must not retrain a finished cell")

    monkeypatch.setattr("lyapcert.bench.cells.fit_model", counting_fit)
    again = run_sweep(ENERGIES, SHAPES, 1, out, settings=tiny(), progress=False)
    assert calls == []
    assert [p.stat().st_mtime_ns for p in files] == mtimes
    for a, b in zip(rows, again):
        _same(a, b)
    runs = json.loads((out / "sweep.json").read_text())["runs"]
    assert [r["cells_run"] for r in runs[-2:]] == [2, 0] and [r["cells_already_done"] for r in runs[-2:]] == [0, 2]
    assert runs[-2]["wall_s"] > runs[-1]["wall_s"] >= 0 and runs[-2]["executor"] == "inline"
    assert runs[-2]["command"] == runs[-1]["command"] == "lyapcert bench --small (test)"


def test_failing_cells_recorded_and_sweep_continues(tmp_path, monkeypatch):
    def broken_fit(*a, **k):
        raise RuntimeError("boom")

    monkeypatch.setattr("lyapcert.bench.cells.fit_model", broken_fit)
    # names that do not exist are refused before any cell runs, and nothing is written
    for energies, shapes, what in ((["qf", "nosuchenergy"], ["Line"], "unknown energy"), (["qf"], ["Line", "NoSuchShape"], "NoSuchShape")):
        with pytest.raises(UnknownNameError, match=what):
            run_sweep(energies, shapes, 1, tmp_path / "refused", progress=False, settings=tiny(fit="convex"))
    assert not (tmp_path / "refused").exists()
    rows = run_sweep(["qf", "wsaqf"], ["Line"], 1, tmp_path, progress=False, settings=tiny(fit="convex"))
    by = {(r["energy"], r["shape"]): r for r in rows}
    assert len(rows) == 2
    assert by[("qf", "Line")]["status"] == "error" and "boom" in by[("qf", "Line")]["error"]
    assert by[("wsaqf", "Line")]["status"] == "skipped" and "convex" in by[("wsaqf", "Line")]["error"]
    assert len(list((tmp_path / "cells").glob("*.json"))) == 2
    details = json.loads((tmp_path / "cells" / "qf__Line__0.json").read_text())["details"]
    assert "RuntimeError: boom" in details["traceback"]
    # a rerun keeps the failures; retry_errors reruns only them
    monkeypatch.setattr("lyapcert.bench.cells.fit_model", lambda *a, **k: (_ for _ in ()).throw(RuntimeError("again")))
    rows2 = run_sweep(["qf"], ["Line"], 1, tmp_path, progress=False, settings=tiny(fit="convex"))
    assert "boom" in rows2[0]["error"]
    rows3 = run_sweep(["qf"], ["Line"], 1, tmp_path, progress=False, settings=tiny(fit="convex"), retry_errors=True)
    assert "again" in rows3[0]["error"]
    assert "Cells not run" in (tmp_path / "summary.md").read_text()


def test_summary_layout(inline_run):
    out, rows = inline_run
    text = summarise(out)
    assert text == (out / "summary.md").read_text()
    assert "lyapcert bench --small (test)" in text
    lines = text.splitlines()
    i2 = lines.index("## Table II: SEA and V_rmse per shape, mean (std) over seeds")
    header = lines[i2 + 2]
    assert header == "| Shape | qf SEA | qf V_rmse | ref SEA | ref V_rmse |"
    assert lines[i2 + 4].startswith("| Line | ")
    assert len(lines[i2 + 4].split("|")) == len(header.split("|"))
    i3 = lines.index("## Table III: per energy, mean [min-max] over shapes")
    assert lines[i3 + 2].startswith("| Energy | SEA | V_rmse |")
    assert lines[i3 + 4].startswith("| qf | ") and "[" in lines[i3 + 4] and lines[i3 + 5].startswith("| ref | ")


def test_summary_mean_std_over_seeds():
    rows = []
    for seed, (sea, v) in enumerate([(1.0, 2.0), (3.0, 4.0)]):
        r = {c: None for c in COLUMNS}
        r.update(energy="qf", shape="Line", seed=seed, fit="joint", epochs=1, status="ok", error="",
                 sea_mean=sea, v_rmse=v, all_converged=True)
        rows.append(r)
    text = summary_markdown(rows, "cmd")
    assert "| Line | 2.00 (1.41) | 3.00 (1.41) |" in text
    assert "| qf | 2.00 [2.00-2.00] | 3.00 [3.00-3.00] | 1 | 2/2 |" in text


def test_process_pool_two_workers(inline_run, tmp_path):
    _, ref_rows = inline_run
    rows = run_sweep(ENERGIES, SHAPES, 1, tmp_path, workers=2, settings=tiny(), progress=False)
    assert {r["status"] for r in rows} == {"ok"}
    pids = {json.loads(p.read_text())["details"]["pid"] for p in (tmp_path / "cells").glob("*.json")}
    assert pids and all(pid != __import__("os").getpid() for pid in pids)
    for a, b in zip(ref_rows, rows):
        _same(a, b)


def test_dask_executor_same_rows(inline_run, tmp_path):
    distributed = pytest.importorskip("distributed")
    _, ref_rows = inline_run
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
        with distributed.Client(cluster) as client:
            rows = run_sweep(ENERGIES, SHAPES, 1, tmp_path, executor=client.get_executor(), settings=tiny(), progress=False)
    assert len(rows) == 2
    for a, b in zip(ref_rows, rows):
        _same(a, b)


def test_cli_small(tmp_path, capsys):
    code = main(["bench", "--energies", "qf", "--shapes", "NoSuchShape", "--seeds", "1", "--small", "--quiet",
                 "--out", str(tmp_path)])
    assert code == 2 and "unknown shape(s) ['NoSuchShape']" in capsys.readouterr().err  # refused before any cell
    assert not (tmp_path / "cells.csv").exists() and not (tmp_path / "cells").exists()
    args = build_parser().parse_args(["bench", "--small", "--epochs", "7", "--seeds", "0,4", "--hidden", "8,8"])
    s = settings_from_args(args)
    assert (s.epochs, s.hidden, s.downsample, args.seeds) == (7, [8, 8], 20, [0, 4])


def test_certify_columns_and_summary(tmp_path):
    """``--certify``: each cell records whether its model was proved (and how much of the box),
    and Table III counts certified / refuted / undecided models per energy."""
    rows = run_sweep(["ref", "qf"], SHAPES, 1, tmp_path, settings=tiny(certify=True, certify_time_limit=10.0),
                     progress=False, command="test")
    for r in rows:
        assert r["status"] == "ok", r["error"]
        assert r["cert_verdict"] in CERT_VERDICTS
        assert 0.0 <= r["cert_proved"] <= 1.0 and r["cert_boxes"] > 0 and math.isfinite(r["cert_s"])
        if r["cert_verdict"] == "certified":
            assert r["cert_proved"] > 0.99  # all but the ball around the target
    ref = next(r for r in rows if r["energy"] == "ref")
    assert ref["cert_verdict"] == "certified"  # REF with a projected field is a certificate by construction
    detail = json.loads((tmp_path / "cells" / "ref__Line__0.json").read_text())["details"]
    assert "verdict: certified" in detail["certificate"]
    text = summarise(tmp_path)
    assert "certified / refuted / undecided" in text
    with open(tmp_path / "cells.csv") as fh:
        assert {"cert_verdict", "cert_proved", "cert_boxes", "cert_s"} <= set(next(csv.reader(fh)))


def test_certify_rerun_over_uncertified_cells_is_refused(inline_run):
    """Finished cells are not rerun, so --certify over a sweep run without it would leave them
    uncertified under a certified sweep's label: refused before any work, naming the setting."""
    out, rows = inline_run
    before = (out / "sweep.json").read_bytes()
    with pytest.raises(SweepOptionsError, match="certify false there, true now.*--new-sweep"):
        run_sweep(ENERGIES, SHAPES, 1, out, settings=tiny(certify=True), progress=False)
    assert (out / "sweep.json").read_bytes() == before


def test_compare_flags_a_shift_beyond_seed_noise_and_not_noise():
    from lyapcert.bench.compare import compare_markdown, welch_t

    rng = np.random.default_rng(0)
    a = [{"status": "ok", "energy": "ref", "shape": s, "v_rmse": 3 + 0.01 * rng.normal(), "sea_mean": 100.0}
         for s in ("Snake", "Leaf_1") for _ in range(3)]
    b = [dict(r, v_rmse=r["v_rmse"] + (1.0 if r["shape"] == "Snake" else 0.0)) for r in a]
    assert abs(welch_t(np.array([1.0, 2.0, 3.0]), np.array([1.0, 2.0, 3.0]))) == 0
    assert welch_t(np.array([3.0, 3.01, 2.99]), np.array([4.0, 4.01, 3.99])) > 50
    md = compare_markdown(a, b, "A", "B", metrics=("v_rmse",))
    assert "|t| >= 2 in 1" in md and "| ref | Leaf_1 |" in md


def test_stacked_sets_run_in_a_sweep(tmp_path):
    """``--shapes stacked4`` (issue 27): a stacked LASA set is a shape of the sweep, its cell
    fitted in its own dimension (was refused by the name check before any cell)."""
    rows = run_sweep(["qf"], ["stacked4"], 1, tmp_path, settings=tiny(), progress=False, command="test")
    assert len(rows) == 1 and rows[0]["shape"] == "stacked4" and rows[0]["status"] == "ok", rows[0]
    assert rows[0]["dim"] == 4 and rows[0]["n_demos"] == 7
    cell = json.loads(next((tmp_path / "cells").glob("*.json")).read_text())
    assert cell["row"]["dim"] == 4


@pytest.mark.parametrize("shape, named", [("stacked:Snake+NoSuch", "NoSuch"), ("stacked9", "stacked9")])
def test_unknown_stacked_sets_refused_before_any_cell(tmp_path, shape, named):
    with pytest.raises(UnknownNameError, match=named):
        run_sweep(["qf"], [shape], 1, tmp_path, settings=tiny(), progress=False)
    assert not (tmp_path / "cells").exists()
