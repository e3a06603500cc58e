"""Pooling sweep directories (:func:`lyapcert.bench.store.load_result_dirs`): each experiment
counted once. The same cell in two directories (e.g. results/hardest6 and results/all26 share
the seed-0 cells of six shapes) was counted twice in every mean, count and spread."""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import pytest
from hypothesis import given, settings, strategies as st

from lyapcert.bench.cells import COLUMNS, SweepSettings
from lyapcert.bench.expressiveness import expressiveness_markdown
from lyapcert.bench.paper import PAPER_TABLE_TWO
from lyapcert.bench.store import DuplicateCellError, load_result_dirs, load_rows, write_cell
from lyapcert.bench.tables import measure_table_one, paper_tables_markdown, summary_markdown
from lyapcert.cli import main
from lyapcert.errors import InvalidInputError

SHAPES = list(PAPER_TABLE_TWO)[:3]


def row(energy, shape, seed=0, **kw):
    r = {c: None for c in COLUMNS}
    r.update(energy=energy, shape=shape, seed=seed, fit="joint", epochs=10, status="ok", error="", all_converged=True,
             sea_mean=10.0 + seed + len(shape), v_rmse=1.0 + 0.1 * seed, e1=0.5, train_loss=0.1, radial_witnesses=3,
             radial_resolved_share=0.5, audit_verdict="no counterexample found", audit_critical_point=0, audit_positivity=0,
             train_s=1.0, total_s=2.0)
    r.update(kw)
    return r


def certified(r, verdict="certified", glob="proved"):
    return {**r, "cert_verdict": verdict, "cert_proved": 1.0, "cert_boxes": 40, "cert_s": 0.5, "global_verdict": glob,
            "global_s": 0.2, "train_s": 9.0, "total_s": 11.0}


def write(d, rows, settings=None):
    for r in rows:
        write_cell(d, {"row": r, "details": {}}, settings)
    return str(d)


def grid(seeds=(0, 1)):
    return [row(e, sh, s, sea_mean=20.0 * k + 3.0 * s + j) for k, e in enumerate(("ref", "neum", "wsaqf"))
            for j, sh in enumerate(SHAPES) for s in seeds]


def test_a_directory_pooled_with_itself_gives_its_own_tables(tmp_path, capsys):
    d = write(tmp_path / "a", grid())
    alone = load_rows(d)
    pooled = load_result_dirs([d, d], note=lambda line: None)
    assert pooled == alone  # the old code returned every row twice
    for table in ("paper", "table-one", "expressiveness"):
        assert main(["tables", table, d]) == 0
        once = capsys.readouterr()
        assert main(["tables", table, d, d]) == 0
        twice = capsys.readouterr()
        strip = [line for line in twice.out.splitlines() if not line.startswith("From the cells in")]
        assert strip == [line for line in once.out.splitlines() if not line.startswith("From the cells in")]
        assert twice.err.count("\n") == 1  # one line
        assert f"merged {len(alone)} duplicate cell(s)" in twice.err and f"in both {d} and {d}" in twice.err
        assert once.err == ""


def test_a_cell_shared_by_a_certified_sweep_merges_with_its_verification_columns(tmp_path):
    shared = row("ref", SHAPES[0], 0)
    a = write(tmp_path / "a", [shared, row("ref", SHAPES[1], 0)])  # no certify
    b = write(tmp_path / "b", [certified(shared), certified(row("ref", SHAPES[0], 1))])  # certify global
    notes = []
    for order in ([a, b], [b, a]):
        rows = load_result_dirs(order, note=notes.append)
        assert len(rows) == 3
        (r,) = [r for r in rows if r["shape"] == SHAPES[0] and r["seed"] == 0]
        assert r["cert_verdict"] == "certified" and r["global_verdict"] == "proved" and r["cert_boxes"] == 40
        assert "certified / refuted / undecided" in summary_markdown(rows)
        assert "| ref | " in summary_markdown(rows) and "| 2 / 0 / 0 |" in summary_markdown(rows)  # two certified, once each
    assert notes[0].startswith("merged 1 duplicate cell(s)") and f"in both {a} and {b}" in notes[0]
    assert "verification columns of 1 taken from the later directory" in notes[0]
    assert "taken from the later" not in notes[1]  # b first: it had them


def test_disagreeing_verification_columns_keep_the_first_and_say_so(tmp_path):
    a = write(tmp_path / "a", [certified(row("sos", SHAPES[0]), verdict="undecided", glob="open")])
    b = write(tmp_path / "b", [certified(row("sos", SHAPES[0]), verdict="certified", glob="open")])
    notes = []
    (r,) = load_result_dirs([a, b], note=notes.append)
    assert r["cert_verdict"] == "undecided"
    assert len(notes) == 2 and "disagree, kept those of the first directory given" in notes[1]
    assert "cert_verdict 'undecided' in " + a in notes[1] and "'certified' in " + b in notes[1]


def test_the_same_cell_with_other_metrics_is_refused(tmp_path, capsys):
    a = write(tmp_path / "a", [row("ref", SHAPES[0], v_rmse=2.0)])
    b = write(tmp_path / "b", [row("ref", SHAPES[0], v_rmse=2.5, train_s=99.0)])
    with pytest.raises(DuplicateCellError) as err:
        load_result_dirs([a, b])
    msg = str(err.value)
    assert "\n" not in msg and "v_rmse 2.0 in the first, 2.5 in the second" in msg
    assert str(Path(a) / "cells" / "ref__BendedLine__0.json") in msg and str(Path(b) / "cells" / "ref__BendedLine__0.json") in msg
    assert main(["tables", "paper", a, b]) == 2
    out = capsys.readouterr()
    assert out.out == "" and out.err.count("\n") == 1 and "--allow-duplicate-cells first" in out.err
    assert main(["tables", "paper", a, b, "--allow-duplicate-cells", "first"]) == 0
    out = capsys.readouterr()
    assert "| 2.00 / " not in out.out and "1.41 / " in out.out  # the first (v_rmse 2.0 / sqrt 2 per coordinate), once
    assert "other metrics in a later directory, kept the first given" in out.err


def test_other_training_settings_are_another_experiment(tmp_path):
    a = write(tmp_path / "a", [row("ref", SHAPES[0])], SweepSettings(hidden=[200, 200]).as_dict())
    b = write(tmp_path / "b", [row("ref", SHAPES[0], sea_mean=99.0)], SweepSettings(hidden=[32, 32]).as_dict())
    c = write(tmp_path / "c", [certified(row("ref", SHAPES[0]))], SweepSettings(hidden=[200, 200], certify=True,
                                                                                 certify_global=True, threads=4).as_dict())
    notes = []
    rows = load_result_dirs([a, b, c], note=notes.append)
    assert len(rows) == 2 and rows[0]["cert_verdict"] == "certified"  # c's copy is a's experiment, certified
    assert any("pooled as distinct cells" in n and "hidden [200, 200] in " + a in n for n in notes)


def test_tables_refuse_rows_that_hold_one_experiment_twice():
    rows = grid()
    for table in (paper_tables_markdown, measure_table_one, summary_markdown, expressiveness_markdown):
        table(rows)  # once: fine
        with pytest.raises(InvalidInputError, match="twice with identical results"):
            table(rows + rows[:1])


cells = st.lists(st.tuples(st.sampled_from(["ref", "neum", "wsaqf"]), st.sampled_from(SHAPES), st.integers(0, 2),
                           st.floats(1.0, 500.0), st.sampled_from(["a", "b", "both"]), st.booleans()),
                 min_size=1, max_size=12, unique_by=lambda t: t[:3])


@settings(max_examples=25, deadline=None)
@given(cells)
def test_pooling_two_directories_gives_the_tables_of_their_union(spec):
    """Cells split between two directories, the shared ones in both (the second copy certified
    or not, with other timings): the pooled tables are those of one directory of the union."""
    with tempfile.TemporaryDirectory() as tmp:
        union, in_a, in_b = [], [], []
        for energy, shape, seed, sea, where, cert in spec:
            r = row(energy, shape, seed, sea_mean=sea)
            union.append(certified(r) if cert and where != "a" else r)
            if where != "b":
                in_a.append(r)
            if where != "a":
                in_b.append(certified(r) if cert else {**r, "train_s": 7.0})
        a, b, u = (write(Path(tmp) / n, rs) for n, rs in (("a", in_a), ("b", in_b), ("u", union)))
        dirs = [d for d, rs in ((a, in_a), (b, in_b)) if rs]
        notes = []
        pooled, whole = load_result_dirs(dirs, note=notes.append), load_rows(u)
        key = lambda r: (r["energy"], r["shape"], r["seed"])  # noqa: E731
        assert sorted(map(key, pooled)) == sorted(map(key, whole))
        assert paper_tables_markdown(pooled) == paper_tables_markdown(whole)
        assert measure_table_one(pooled) == measure_table_one(whole)
        shared = sum(where == "both" for *_, where, _ in spec)
        assert (notes[0].startswith(f"merged {shared} duplicate") if shared else notes == [])
        for r in pooled:
            want = next(w for w in whole if key(w) == key(r))
            assert r["cert_verdict"] == want["cert_verdict"] and math.isclose(r["sea_mean"], want["sea_mean"])


def test_tables_two_and_three_refuse_cells_of_other_trainings_as_seeds(tmp_path, capsys):
    """A joint sweep pooled with an energy-first one (results/hardest6 with
    results/lasa_radial_energy_first) averaged both fits as seeds: NEUM DoubleBendedLine read
    6420204.93 (12839299.41), 'mean (std) over seeds'."""
    joint = write(tmp_path / "joint", grid())
    first = write(tmp_path / "ef", [row("neum", SHAPES[1], 0, fit="energy-first", epochs=20, sea_mean=1e7)])
    rows = load_result_dirs([joint, first], note=lambda line: None)
    assert len(rows) == len(grid()) + 1  # both kept: other experiments
    for table in (paper_tables_markdown, summary_markdown):
        with pytest.raises(InvalidInputError, match="neum / DoubleBendedLine are not the seeds of one training"):
            table(rows)
    measure_table_one(rows)  # Table I counts models, per fit: fine
    assert main(["tables", "paper", joint, first]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "joint fit, 10 epochs, energy-first fit, 20 epochs" in err
    a = write(tmp_path / "a", [row("ref", SHAPES[0])], SweepSettings(hidden=[200, 200]).as_dict())
    b = write(tmp_path / "b", [row("ref", SHAPES[0], sea_mean=99.0)], SweepSettings(hidden=[32, 32]).as_dict())
    with pytest.raises(InvalidInputError, match=r"seed 0 twice"):
        paper_tables_markdown(load_result_dirs([a, b], note=lambda line: None))
