"""Issue #25: a sweep directory cannot be corrupted by resuming it.

* every cell file a sweep resumes is checked (it parses, has the key columns with their types,
  is the cell its name says, was run with the sweep's settings): an invalid one among the
  run's cells is recomputed with a note naming it and why, one outside them is refused, and
  no table is ever made from an invalid cell;
* a run with other settings than the sweep in ``--out`` is refused before any work (one line,
  both values, the fixes), ``--new-sweep`` moves the old sweep aside;
* ``sweep.json`` records a run as started before its work and as finished, interrupted or
  failed after it; a damaged or older ``sweep.json`` is refused or read, never overwritten unseen;
* ``lyapcert tables`` on an empty, junk or damaged ``cells/`` is one line and exit 2.

The cell is replaced by :func:`fake_cell` (the sweep's bookkeeping is under test, not training).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from lyapcert.bench.cells import COLUMNS, empty_row
from lyapcert.bench.store import InvalidCellsError, load_rows, read_cell, write_cell
from lyapcert.cli import main

SMALL = ["--small", "--quiet", "--shapes", "Line"]
CALLS: list[tuple[str, str, int]] = []


def fake_cell(spec: dict) -> dict:
    """A finished cell without training, with metrics that identify it."""
    CALLS.append((spec["energy"], spec["shape"], spec["seed"]))
    row = empty_row(spec)
    row.update(v_rmse=1.0 + spec["seed"], sea_mean=10.0 + spec["seed"], all_converged=True, n_demos=7, dim=2)
    return {"row": row, "details": {}}


@pytest.fixture
def fake(monkeypatch):
    CALLS.clear()
    monkeypatch.setattr("lyapcert.bench.sweep.run_cell", fake_cell)
    return CALLS


def bench(out: Path, *extra: str, energies: str = "qf,ref", seeds: str = "2") -> int:
    return main(["bench", "--energies", energies, "--seeds", seeds, *SMALL, "--out", str(out), *extra])


def one_line(err: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, f"expected one line on stderr, got {err!r}"
    return lines[0]


def runs(out: Path) -> list[dict]:
    return json.loads((out / "sweep.json").read_text())["runs"]


# ----------------------------------------------------------------------------- damaged cell files


def test_truncated_and_empty_cells_are_recomputed_and_named(tmp_path, fake, capsys):
    out = tmp_path / "out"
    assert bench(out) == 0 and len(fake) == 4
    cells = out / "cells"
    text = (cells / "qf__Line__1.json").read_text()
    (cells / "qf__Line__1.json").write_text(text[: len(text) // 2])  # truncated
    (cells / "ref__Line__0.json").write_text("")  # empty
    capsys.readouterr()
    fake.clear()
    assert bench(out) == 0
    err = capsys.readouterr().err
    assert "recomputing 2 invalid cell file(s)" in err, err
    assert "qf__Line__1.json (not JSON" in err and "ref__Line__0.json (empty)" in err, err
    assert sorted(fake) == [("qf", "Line", 1), ("ref", "Line", 0)]  # only those two are rerun
    assert runs(out)[-1]["cells_already_done"] == 2 and runs(out)[-1]["cells_run"] == 2
    rows = load_rows(out)
    assert len(rows) == 4 and all(r["v_rmse"] == 1.0 + r["seed"] for r in rows)
    assert len(json.loads((out / "cells.json").read_text())) == 4


def test_a_valid_cell_of_another_cell_under_this_name_is_recomputed(tmp_path, fake, capsys):
    out = tmp_path / "out"
    assert bench(out, seeds="1") == 0
    cells = out / "cells"
    (cells / "ref__Line__0.json").write_text((cells / "qf__Line__0.json").read_text())  # qf's cell, ref's name
    with pytest.raises(InvalidCellsError, match=r"ref__Line__0.json \(holds the cell qf / Line / seed 0"):
        load_rows(out)
    fake.clear()
    capsys.readouterr()
    assert bench(out, seeds="1") == 0
    assert fake == [("ref", "Line", 0)] and "holds the cell qf / Line / seed 0" in capsys.readouterr().err
    assert read_cell(cells / "ref__Line__0.json")["row"]["energy"] == "ref"


def test_an_invalid_file_outside_the_run_is_refused_before_any_work(tmp_path, fake, capsys):
    out = tmp_path / "out"
    assert bench(out, seeds="1") == 0
    (out / "cells" / "notes.json").write_text('{"todo": 1}')
    before = (out / "sweep.json").read_bytes()
    fake.clear()
    capsys.readouterr()
    assert bench(out, seeds="1") == 2
    line = one_line(capsys.readouterr().err)
    assert "notes.json (no 'row' object)" in line and "nothing was run" in line, line
    assert fake == [] and (out / "sweep.json").read_bytes() == before


VALID_ROW = {**{c: None for c in COLUMNS}, "energy": "qf", "shape": "Line", "seed": 0, "fit": "joint", "status": "ok"}


@pytest.mark.parametrize("change, why", [
    ({"seed": "0"}, "'seed' is \"0\""),
    ({"status": "done"}, "status 'done'"),
    ({"v_rmse": "fast"}, "'v_rmse' is \"fast\""),
    ({"all_converged": 1}, "'all_converged' is 1"),
    ({"energy": None}, "lacks energy"),
])
def test_cells_with_wrong_keys_or_types_are_invalid(tmp_path, change, why):
    path = tmp_path / "cells" / "qf__Line__0.json"
    path.parent.mkdir()
    path.write_text(json.dumps({"row": {**VALID_ROW, **change}}))
    with pytest.raises(InvalidCellsError, match="1 invalid cell file") as info:
        load_rows(tmp_path)
    assert why in str(info.value)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(cut=st.integers(min_value=0, max_value=10_000))
def test_every_prefix_of_a_cell_file_is_refused(tmp_path_factory, cut):
    """A file cut anywhere (a copy interrupted, a disk full outside lyapcert) is never read as a cell."""
    out = tmp_path_factory.mktemp("prefix")
    spec = {"energy": "qf", "shape": "Line", "seed": 0, "settings": {"fit": "joint", "epochs": 5}}
    path = write_cell(out, fake_cell(spec), settings=spec["settings"])
    text = path.read_text()
    assert read_cell(path)["row"]["v_rmse"] == 1.0
    path.write_text(text[: cut % len(text.rstrip())])
    with pytest.raises(InvalidCellsError):
        load_rows(out)


def test_nan_and_infinite_metrics_round_trip_and_are_valid(tmp_path):
    spec = {"energy": "qf", "shape": "Line", "seed": 0, "settings": {"fit": "joint", "epochs": 5}}
    result = fake_cell(spec)
    result["row"].update(v_rmse=math.inf, sea_mean=math.nan)
    write_cell(tmp_path, result)
    (row,) = load_rows(tmp_path)
    assert row["v_rmse"] == math.inf and math.isnan(row["sea_mean"])


# ----------------------------------------------------------------------------- other settings


def test_other_options_are_refused_before_any_work_and_new_sweep_starts_over(tmp_path, fake, capsys):
    out = tmp_path / "out"
    assert bench(out, "--epochs", "30") == 0
    before = {p.name: p.read_bytes() for p in [out / "sweep.json", out / "summary.md", *(out / "cells").iterdir()]}
    fake.clear()
    capsys.readouterr()
    assert bench(out, "--epochs", "40", "--hidden", "8,8") == 2
    line = one_line(capsys.readouterr().err)
    assert "epochs 30 there, 40 now" in line and "hidden [32, 32] there, [8, 8] now" in line, line
    assert "new --out" in line and "--new-sweep" in line, line
    assert fake == [] and {p.name: p.read_bytes() for p in [out / "sweep.json", out / "summary.md",
                                                           *(out / "cells").iterdir()]} == before
    # the same options resume; --new-sweep moves the old sweep aside and starts again
    assert bench(out, "--epochs", "30") == 0 and fake == []
    assert bench(out, "--epochs", "40", "--new-sweep") == 0 and len(fake) == 4
    (old,) = (out / "superseded").iterdir()
    assert sorted(p.name for p in (old / "cells").iterdir()) == sorted(n for n in before if "__" in n)
    record = json.loads((out / "sweep.json").read_text())
    assert record["settings"]["epochs"] == 40 and len(record["runs"]) == 1
    assert "epochs 40" in (out / "summary.md").read_text()
    assert json.loads((old / "sweep.json").read_text())["settings"]["epochs"] == 30


def test_cells_of_other_settings_are_refused_without_a_sweep_json(tmp_path, fake, capsys):
    """sweep.json lost (or never copied): the cells' own settings still guard the sweep."""
    out = tmp_path / "out"
    assert bench(out, "--epochs", "30", seeds="1") == 0
    (out / "sweep.json").unlink()
    capsys.readouterr()
    assert bench(out, "--epochs", "40", seeds="1") == 2
    line = one_line(capsys.readouterr().err)
    assert "epochs 30 there, 40 now" in line and "qf__Line__0.json" in line, line


def test_cells_written_before_cells_recorded_settings_are_checked_by_their_row(tmp_path, fake, capsys):
    out = tmp_path / "out"
    (out / "cells").mkdir(parents=True)
    row = {**VALID_ROW, "fit": "energy-first", "epochs": 30}
    (out / "cells" / "qf__Line__0.json").write_text(json.dumps({"row": row, "details": {}}))
    assert bench(out, "--epochs", "30", energies="qf", seeds="1") == 2
    assert "fit energy-first there, joint now" in one_line(capsys.readouterr().err)
    assert bench(out, "--epochs", "30", "--fit", "energy-first", energies="qf", seeds="1") == 0 and fake == []


def test_an_older_sweep_json_is_read_and_its_unrecorded_settings_named(tmp_path, fake, capsys):
    out = tmp_path / "out"
    assert bench(out, seeds="1") == 0
    record = json.loads((out / "sweep.json").read_text())
    settings_v1 = {k: v for k, v in record["settings"].items() if k not in ("trainer", "restarts")}
    (out / "sweep.json").write_text(json.dumps({"command": "old", "settings": settings_v1}))  # format 1: no runs
    capsys.readouterr()
    assert bench(out, seeds="1") == 2
    line = one_line(capsys.readouterr().err)
    assert 'trainer (not recorded) there, converged now' in line and "restarts (not recorded) there, 1 now" in line, line
    (out / "sweep.json").write_text(json.dumps({"command": "old", "settings": record["settings"]}))
    assert bench(out, seeds="1") == 0 and fake == [("qf", "Line", 0), ("ref", "Line", 0)]
    assert [r["status"] for r in runs(out)] == ["finished"]


@pytest.mark.parametrize("text, why", [("{", "is not JSON"), ("[1, 2]", "holds a JSON list"), ('{"runs": 3}', "'runs' of type int")])
def test_a_damaged_sweep_json_is_refused_not_overwritten(tmp_path, fake, capsys, text, why):
    out = tmp_path / "out"
    assert bench(out, seeds="1") == 0
    (out / "sweep.json").write_text(text)
    fake.clear()
    capsys.readouterr()
    assert bench(out, seeds="1") == 2
    line = one_line(capsys.readouterr().err)
    assert why in line and "--new-sweep" in line, line
    assert (out / "sweep.json").read_text() == text and fake == []
    assert bench(out, "--new-sweep", seeds="1") == 0 and len(fake) == 2


# ----------------------------------------------------------------------------- runs in sweep.json


def test_a_run_is_recorded_as_started_before_its_work_and_finished_after(tmp_path, monkeypatch, capsys):
    out, seen = tmp_path / "out", []

    def peeking_cell(spec):
        seen.append(runs(out)[-1])
        return fake_cell(spec)

    monkeypatch.setattr("lyapcert.bench.sweep.run_cell", peeking_cell)
    assert bench(out, energies="qf", seeds="1") == 0
    during = seen[0]
    assert during["status"] == "started" and "wall_s" not in during and during["command"].startswith("lyapcert bench")
    assert during["settings"]["epochs"] == 30 and during["energies"] == ["qf"] and during["started"]
    (after,) = runs(out)
    assert after["id"] == during["id"] and after["status"] == "finished" and after["interrupted"] is False
    assert after["wall_s"] >= 0 and after["cells_run"] == 1 and after["ended"] >= after["started"]


def test_ctrl_c_while_the_tables_are_written_records_the_run_interrupted(tmp_path, fake, monkeypatch, capsys):
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    out = tmp_path / "out"
    monkeypatch.setattr("lyapcert.bench.sweep.write_tables", interrupted)
    assert bench(out, energies="qf", seeds="1") == 130
    assert runs(out)[-1]["status"] == "interrupted"


def test_a_failed_write_records_the_run_failed(tmp_path, fake, monkeypatch, capsys):
    import errno

    from lyapcert.errors import FileWriteError

    def full_disk(*args, **kwargs):
        raise FileWriteError(f"cannot write summary.md: {errno.errorcode[errno.ENOSPC]}")

    out = tmp_path / "out"
    monkeypatch.setattr("lyapcert.bench.sweep.summarise", full_disk)
    assert bench(out, energies="qf", seeds="1") == 2
    assert "cannot write summary.md" in one_line(capsys.readouterr().err)
    (run,) = runs(out)
    assert run["status"] == "failed" and "ENOSPC" in run["error"]


# ----------------------------------------------------------------------------- lyapcert tables


@pytest.mark.parametrize("table", ["paper", "table-one", "expressiveness"])
def test_tables_on_an_empty_or_junk_cells_dir_is_one_line(tmp_path, capsys, table):
    (tmp_path / "cells").mkdir()
    assert main(["tables", table, str(tmp_path)]) == 2
    line = one_line(capsys.readouterr().err)
    assert f"{tmp_path / 'cells'} holds no cell file (nothing)" in line, line
    (tmp_path / "cells" / "README.txt").write_text("x")
    assert main(["tables", table, str(tmp_path)]) == 2
    assert "only 1 other file(s): README.txt" in one_line(capsys.readouterr().err)
    (tmp_path / "cells" / "qf__Line__0.json").write_text('{"row": ')
    assert main(["tables", table, str(tmp_path)]) == 2
    line = one_line(capsys.readouterr().err)
    assert "1 invalid cell file(s): qf__Line__0.json (not JSON" in line and "no table" in line, line


def test_tables_paper_without_a_paper_family_is_one_line(tmp_path, capsys):
    spec = {"energy": "qf", "shape": "Snake", "seed": 0, "settings": {"fit": "joint", "epochs": 5}}
    write_cell(tmp_path, fake_cell(spec))
    assert main(["tables", "paper", str(tmp_path)]) == 2
    line = one_line(capsys.readouterr().err)
    assert "no cell of the paper's families (ref, neum, wsaqf)" in line and "found qf" in line, line


def test_temporary_files_of_interrupted_writes_are_skipped(tmp_path):
    spec = {"energy": "qf", "shape": "Line", "seed": 0, "settings": {"fit": "joint", "epochs": 5}}
    write_cell(tmp_path, fake_cell(spec))
    (tmp_path / "cells" / ".qf__Line__1.json.123.abcd1234.tmp").write_text('{"row": {"ener')
    assert len(load_rows(tmp_path)) == 1


def test_sigterm_stops_the_sweep_like_ctrl_c_and_records_it(tmp_path, monkeypatch, capsys):
    import os
    import signal

    def terminated_cell(spec):
        os.kill(os.getpid(), signal.SIGTERM)  # `kill PID` while a cell runs
        return fake_cell(spec)

    out = tmp_path / "out"
    monkeypatch.setattr("lyapcert.bench.sweep.run_cell", terminated_cell)
    assert bench(out, energies="qf", seeds="1") == 130
    assert one_line(capsys.readouterr().err).startswith("lyapcert bench: interrupted; 0 of 1 cells done")
    assert runs(out)[-1]["status"] == "interrupted" and signal.getsignal(signal.SIGTERM) == signal.SIG_DFL


def test_a_cells_path_that_is_a_file_is_one_line(tmp_path, fake, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "cells").write_text("not a folder")
    assert bench(out, energies="qf", seeds="1") == 2
    assert "is a file, expected the folder of the sweep's cell files" in one_line(capsys.readouterr().err)
    assert fake == []
