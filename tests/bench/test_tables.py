"""The paper's tables measured from sweep rows (:mod:`lyapcert.bench.tables`), on synthetic rows."""

from __future__ import annotations

import math

from hypothesis import given, settings, strategies as st

from lyapcert.bench.cells import COLUMNS
from lyapcert.bench.paper import PAPER_TABLE_ONE
from lyapcert.bench.tables import RESOLVED_TICK, measure_table_one, table_one_markdown
from lyapcert.cli import main


def row(energy, shape, seed=0, **kw):
    r = {c: None for c in COLUMNS}
    r.update(energy=energy, shape=shape, seed=seed, fit="joint", epochs=10, status="ok", error="",
             all_converged=True, sea_mean=1.0, e1=0.5, radial_witnesses=0, radial_resolved_share=math.nan,
             audit_verdict="no counterexample found", audit_critical_point=0, audit_positivity=0)
    r.update(kw)
    return r


def test_columns_follow_the_rows():
    rows = [
        row("qf", "Snake"), row("qf", "Multi_Models_1"), row("qf", "spiral_out", radial_witnesses=10, radial_resolved_share=0.0),
        row("sos", "Snake", audit_critical_point=2), row("sos", "Multi_Models_1", all_converged=False),
        row("ref", "Snake"), row("ref", "Multi_Models_1"), row("ref", "spiral_out", radial_witnesses=10, radial_resolved_share=1.0),
        row("ref", "loop_out", radial_witnesses=10, radial_resolved_share=0.0),  # self-crossing: not counted
        row("ref", "hook", radial_witnesses=4, radial_resolved_share=0.9, e1=0.3),
        row("neum", "Snake", status="error", error="boom"),
    ]
    t = measure_table_one(rows)
    assert t["qf"]["Unique minimum"]["tick"] == "✓"
    assert t["sos"]["Unique minimum"]["tick"] == "—" and t["sos"]["Unique minimum"]["bad"] == 1
    assert t["sos"]["Multiple motions"]["tick"] == "—"
    assert "not converged: Multi_Models_1 s0 (joint fit)" in t["sos"]["Multiple motions"]["evidence"]
    assert "not converged" not in t["qf"]["Multiple motions"]["evidence"]
    assert t["qf"]["Non-radially-increasing trajectories"]["tick"] == "—"
    ref_nr = t["ref"]["Non-radially-increasing trajectories"]
    assert ref_nr["tick"] == "✓" and math.isclose(ref_nr["share"], 0.95) and math.isclose(ref_nr["e1"], 0.4)
    assert t["sos"]["Non-radially-increasing trajectories"]["tick"] == "n/a"  # no curated cell: no verdict
    assert t["neum"]["Single-step learning"]["tick"] == "—"  # the only joint cell failed
    # the tick follows the fit method that resolves most
    more = rows + [row("qf", "hook", fit="energy-first", radial_witnesses=3, radial_resolved_share=0.5)]
    q = measure_table_one(more)["qf"]["Non-radially-increasing trajectories"]
    assert q["tick"] == "partly" and q["fit"] == "energy-first" and "joint: resolved share 0.00" in q["evidence"]
    md = table_one_markdown(rows)
    assert "| QF | ✓ / ✓ | ✓ / ✓ | ✓ / — | — / — |" in md
    assert "QF, Single-step learning: measured ✓, paper —" in md


@settings(max_examples=40, deadline=None)
@given(st.floats(0, 1), st.floats(0, 1))
def test_resolved_share_tick_threshold(a, b):
    rows = [row("ref", "spiral_out", radial_witnesses=5, radial_resolved_share=a),
            row("ref", "hook", radial_witnesses=5, radial_resolved_share=b)]
    got = measure_table_one(rows)["ref"]["Non-radially-increasing trajectories"]
    mean = (a + b) / 2
    assert math.isclose(got["share"], mean, rel_tol=1e-12, abs_tol=1e-12)
    assert got["tick"] == ("✓" if mean >= RESOLVED_TICK else "partly" if mean > 0 else "—")


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.floats(0, 1), st.floats(1e-4, 1.0)), min_size=1, max_size=5, unique_by=lambda t: t[1]),
       st.sampled_from(["joint", "energy-first"]))
def test_seeds_are_restarts_chosen_by_the_training_objective(seeds, fit):
    key = "e2" if fit == "energy-first" else "train_loss"
    rows = [row("ref", "hook", seed=k, fit=fit, radial_witnesses=5, radial_resolved_share=share, **{key: obj})
            for k, (share, obj) in enumerate(seeds)]
    got = measure_table_one(rows)["ref"]["Non-radially-increasing trajectories"]
    chosen = min(seeds, key=lambda t: t[1])[0]
    assert math.isclose(got["share"], chosen, rel_tol=1e-12, abs_tol=1e-12)


def test_paper_table_has_every_family():
    from lyapcert.energies import names

    assert set(PAPER_TABLE_ONE) <= set(names())
    assert PAPER_TABLE_ONE["ref"] == (True, True, True, True)


def test_main_rejects_a_directory_without_cells(tmp_path, capsys):
    assert main(["tables", "table-one", str(tmp_path)]) == 2
    assert "no cells/ directory" in capsys.readouterr().err


def test_paper_comparisons_follow_the_rows():
    from lyapcert.bench.paper import PAPER_TABLE_TWO
    from lyapcert.bench.tables import sea_ordering, table_three_comparison, table_two_comparison

    rows = []
    for k, shape in enumerate(PAPER_TABLE_TWO):
        for e, sea in (("ref", 10.0 + k), ("neum", 20.0 + k), ("wsaqf", 5.0 if shape == "Snake" else 30.0)):
            rows += [row(e, shape, seed=s, sea_mean=sea + s, v_rmse=1.0 + s) for s in (0, 1)]
    md = table_two_comparison(rows)
    assert "| Snake | 15.50 (0.71) / 125.61 (51.82) |" in md
    assert md.splitlines()[-1].endswith("| WSAQF / NEUM |")  # Snake: wsaqf lowest here, neum in the paper
    assert "| BendedLine |" in md and md.count("| REF / ") == 5
    order = sea_ordering(rows, ["ref", "neum", "wsaqf"])
    assert [e for e, _, _ in order] == ["ref", "neum", "wsaqf"] and [w for *_, w in order] == [5, 0, 1]
    t3 = table_three_comparison(rows)
    assert "| REF | 13.00 [10.50-15.50] | 71.3 [13.9-507.5] | 13.00 | 1.50 [1.50-1.50] |" in t3


def test_tables_command_prints_the_tables_of_the_directories(tmp_path, capsys):
    from lyapcert.bench.store import load_result_dirs, write_cell
    from lyapcert.bench.tables import paper_tables_markdown

    dirs = [str(tmp_path / "a"), str(tmp_path / "b")]
    for d, energies in zip(dirs, (("ref", "neum"), ("wsaqf", "qf"))):
        for k, e in enumerate(energies):
            for shape in ("Snake", "Multi_Models_1"):
                write_cell(d, {"row": row(e, shape, sea_mean=10.0 + k, v_rmse=2.0 + k), "details": {}})
    rows = load_result_dirs(dirs)
    assert len(rows) == 8
    assert main(["tables", "paper", *dirs]) == 0
    assert capsys.readouterr().out == paper_tables_markdown(rows) + "\n"
    assert main(["tables", "table-one", *dirs]) == 0
    text = capsys.readouterr().out
    assert text == table_one_markdown(rows, sources=dirs) + "\n" and f"`{dirs[0]}`, `{dirs[1]}`" in text


def test_table_three_inconsistency_arithmetic():
    import pytest

    from lyapcert.bench.paper import feasible_mean, table_three_inconsistencies

    lo, hi = feasible_mean(1.27, 10.81, 26)
    assert lo == pytest.approx((10.81 + 25 * 1.27) / 26) and hi == pytest.approx((1.27 + 25 * 10.81) / 26)
    lines = table_three_inconsistencies()
    assert any(line.startswith("REF V_rmse: printed mean 1.44") for line in lines)
    assert not any("SEA" in line for line in lines)  # the SEA means are feasible


def test_expressiveness_table_marks_self_crossing_sets_and_shows_the_chosen_restart():
    from lyapcert.bench.expressiveness import expressiveness_markdown

    rows = [row("ref", "loop_out", radial_witnesses=7, radial_resolved_share=0.25, e1=0.2),
            row("ref", "hook", seed=0, fit="energy-first", radial_witnesses=9, radial_resolved_share=0.5, e1=0.3, e2=0.2),
            row("ref", "hook", seed=1, fit="energy-first", radial_witnesses=9, radial_resolved_share=0.75, e1=0.1, e2=0.1),
            row("qf", "Snake")]
    md = expressiveness_markdown(rows)
    assert "| loop_out (crosses itself) | 7 | REF | 0.25 (0.20) |" in md
    assert "| hook | 9 | REF |  | 0.75 (0.10) [2] |" in md
    assert "Snake" not in md


def test_paper_best_is_the_papers_own_whatever_families_were_swept():
    """A sweep of REF alone: the paper's best SEA on Snake is still NEUM's, not REF's by default."""
    from lyapcert.bench.tables import table_two_comparison

    md = table_two_comparison([row("ref", "Snake", sea_mean=100.0, v_rmse=2.0)], ["ref"])
    assert [line for line in md.splitlines() if line.startswith("| Snake |")][0].endswith("| REF / NEUM |")


def test_no_finite_sea_is_said_not_printed_as_nan():
    t = measure_table_one([row("qf", "Multi_Models_1", sea_mean=math.nan, all_converged=False)])
    assert "no SEA" in t["qf"]["Multiple motions"]["evidence"] and "nan" not in t["qf"]["Multiple motions"]["evidence"]
    from lyapcert.bench.tables import paper_tables_markdown

    md = paper_tables_markdown([row("ref", "lifted_lasa", sea_mean=math.nan), row("neum", "lifted_lasa", sea_mean=math.nan)])
    assert "no shape on which every family has an SEA" in md and "nan (0)" not in md
