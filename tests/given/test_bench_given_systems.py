"""benchmarks/bench_given_systems.py at its smallest: one system, the quadratic row, the peers'
rows labelled as theirs, strict JSON, --resume keeping a finished row."""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import math
from pathlib import Path

import pytest

PATH = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_given_systems.py"


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("bench_given_systems", PATH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_one_quadratic_row_with_its_check_and_the_peers(bench, tmp_path):
    out = bench.main(
        ["--quick", "--systems", "van_der_pol_mu_1", "--certificates", "quadratic", "--out", str(tmp_path)]
    )
    data = json.loads((out / "table.json").read_text())
    (row,) = data["rows"]
    assert row["certified"] and row["check"]["ok"] and row["check"]["escaped_checked"] > 0
    assert row["area"]["lower"] <= row["area"]["estimate"] <= row["area"]["upper"]
    assert row["fraction"]["estimate"] == pytest.approx(row["area"]["estimate"] / 13.7222)
    md = (out / "table.md").read_text()
    assert "| quadratic | " in md and "LyZNet (theirs)" in md and "NVIDIA H100" in md and "load average" in md
    assert (out / "rows" / "van_der_pol_mu_1__quadratic.json").exists()


def test_resume_keeps_a_row_of_the_same_budget_only(bench, tmp_path):
    budget = bench.budget_key(bench.BUDGETS["quick"])
    rows = tmp_path / "rows"
    rows.mkdir()
    planted = {"system": "two_machine", "certificate": "quadratic", "budget": budget, "certified": False,
               "reason": "PLANTED"}  # fmt: skip
    (rows / "two_machine__quadratic.json").write_text(json.dumps(planted))
    args = ["--quick", "--systems", "two_machine", "--certificates", "quadratic", "--out", str(tmp_path), "--resume"]
    bench.main(args)
    assert "PLANTED" in (tmp_path / "table.md").read_text()
    (rows / "two_machine__quadratic.json").write_text(json.dumps({**planted, "budget": "another"}))
    bench.main(args)
    assert "PLANTED" not in (tmp_path / "table.md").read_text()


def test_rows_and_json_of_uncertified_and_nonfinite_values(bench):
    line = bench.row_line({"certificate": "ref", "certified": False, "reason": "not certified: a | b", "fit_s": 1.0})
    assert line.startswith("| ref | not certified |") and "a / b" in line
    assert bench.json_safe({"a": [math.nan, math.inf, -math.inf, 1.5]}) == {"a": [None, "inf", "-inf", 1.5]}
    with pytest.raises(SystemExit):
        bench.parse(["--certificates", "quadratic", "nope"])


class StopFit(Exception):
    """Raised by the stand-in of ``fit_certificate`` once it has recorded its options."""


def fits_seen(bench, monkeypatch):
    """The options of each call of ``lyapcert.fit_certificate`` the bench makes (the call then
    stops with :class:`StopFit`)."""
    seen = []

    def fake_fit(name, **opts):
        seen.append(opts)
        raise StopFit

    monkeypatch.setattr(bench.lyapcert, "fit_certificate", fake_fit)
    return seen


def test_the_systems_options_reach_the_networks_fit_only(bench, monkeypatch):
    """``GivenSystem.fit_options`` go to ``fit_certificate`` for the network's row, never for a
    family's, and the network's row names them in the table."""
    seen = fits_seen(bench, monkeypatch)
    system = bench.systems.get("van_der_pol_mu_1")
    assert system.fit_options  # the registry holds measured options for this system
    for cert in ("network", "qf"):
        with pytest.raises(StopFit):
            bench.fit_row(system, cert, bench.BUDGETS["quick"])
    net, qf = seen
    quick = bench.BUDGETS["quick"]
    assert {k for k in system.fit_options if k not in quick["network"]} - {"proof"}  # some reach the fit as set
    for k, v in system.fit_options.items():
        expected = {**v, **quick["proof"]} if k == "proof" else quick["network"].get(k, v)
        assert net[k] == expected, k
    small = bench.BUDGETS["quick"]["network"]["hidden"]
    mu3 = bench.systems.get("van_der_pol_mu_3")
    assert mu3.fit_options["hidden"] != small  # the budget's size wins over the system's
    with pytest.raises(StopFit):
        bench.fit_row(mu3, "network", bench.BUDGETS["quick"])
    assert seen[-1]["hidden"] == small
    assert qf == {"energy": "qf", "proof": quick["proof"], "threads": 1, **quick["family"]}  # none of the system's
    row = {"certificate": "network", "certified": True, "fit_options": {"direction_weight": 10.0}, "c": 1.0,
           "area": {"estimate": 1.0, "lower": 0.9, "upper": 1.1}, "fit_s": 1.0, "proof_s": 1.0, "check": {"text": "ok"}}  # fmt: skip
    assert bench.row_line(row).startswith("| network (direction_weight = 10.0) |")


def test_a_systems_proof_options_join_the_budgets_without_overriding_it(bench, monkeypatch):
    """A ``proof`` entry of ``GivenSystem.fit_options`` is added to the budget's proof options
    (not passed twice, not dropped); where both set an option, the budget's value is used, and
    the system's options are left as they were."""
    seen = fits_seen(bench, monkeypatch)
    assert "proof" in bench.systems.get("two_machine").fit_options
    mine = {"proof": {"volume_boxes": 7, "time_limit": 1e9}, "steps": 3}
    custom = dataclasses.replace(bench.systems.get("two_machine"), fit_options=mine)
    for budget in ("full", "quick"):
        with pytest.raises(StopFit):
            bench.fit_row(custom, "network", bench.BUDGETS[budget])
    full, quick = seen
    assert full["proof"] == {"volume_boxes": 7, "time_limit": bench.BUDGETS["full"]["proof"]["time_limit"]}
    assert quick["proof"] == bench.BUDGETS["quick"]["proof"]
    assert full["steps"] == 3 and quick["steps"] == bench.BUDGETS["quick"]["network"]["steps"]
    assert mine == {"proof": {"volume_boxes": 7, "time_limit": 1e9}, "steps": 3}
