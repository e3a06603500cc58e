"""certify's budgets: time is the rule, memory the guard, a box count only when asked for; the
report says which budget stopped the search."""

from __future__ import annotations

import time
import types

import casadi as ca
import numpy as np
import pytest

from lyapcert.errors import InvalidInputError
from lyapcert.verify import certify
from lyapcert.verify.boxproof.options import DEFAULTS
from lyapcert.verify.boxproof.search import BranchAndBound, SearchSpec
from lyapcert.verify.core.boxes import Boxes, held_bytes


def spec(**changes) -> SearchSpec:
    """A search spec with certify's declared default budgets (what budget_spent reads)."""
    base = dict(
        problem=types.SimpleNamespace(n=8),
        bounders=None,
        decrease="eq9",
        guard=None,
        rho_quadratic=False,
        r_min=0.1,
        split_scale=None,
        max_boxes=DEFAULTS["max_boxes"],
        max_depth=DEFAULTS["max_depth"],
        time_limit=DEFAULTS["time_limit"],
        samples_per_box=3,
        batch=DEFAULTS["batch"],
        seed=0,
        memory_limit=DEFAULTS["memory_limit"],
    )
    base.update(changes)
    return SearchSpec(**base)


def search_holding(s: SearchSpec, evaluated: int, leaves: int) -> BranchAndBound:
    bb = BranchAndBound(s, {})
    bb.evaluated = evaluated
    bb.queue.push(Boxes.grid(np.zeros(8), np.ones(8), 1024, 2))
    if leaves:
        bb.leaves.add(Boxes.grid(np.zeros(8), np.ones(8), leaves, 2), 0)
    return bb


def test_a_run_with_time_left_is_not_stopped_by_a_box_count():
    """Ten million boxes evaluated (50x the old default count), 2000 held: time and memory are
    left, so the search goes on (the old default stopped it at 200 000)."""
    bb = search_holding(spec(), evaluated=10**7, leaves=1024)
    assert bb.budget_spent(time.perf_counter()) is None
    assert bb.next_batch_size() == DEFAULTS["batch"]
    assert bb.budget_spent(time.perf_counter() - DEFAULTS["time_limit"]) == "time"


def test_memory_stops_the_search_before_the_boxes_held_pass_the_limit():
    """The boxes held plus the next batch's halves, at held_bytes each, against memory_limit MB."""
    per_row = held_bytes(1, 8, 2)
    fits = (4 * 2**20 // per_row) - 1024 - 2 * 1024  # queue 1024 + the next batch's 2048 halves
    leaves = 2 ** int(np.log2(fits))
    assert search_holding(spec(memory_limit=4), 0, leaves).budget_spent(time.perf_counter()) is None
    assert search_holding(spec(memory_limit=4), 0, 2 * leaves).budget_spent(time.perf_counter()) == "memory"
    assert search_holding(spec(max_boxes=5), 5, 0).budget_spent(time.perf_counter()) == "boxes"


def undecidable():
    """V = x0^2 on [-1, 1]^2: 0 along x0 = 0 outside the ball, never proved, never refuted by a
    float sample (the boxes along the line are bisected until a budget stops the search)."""
    x = ca.SX.sym("x", 2)
    return ca.Function("V", [x], [x[0] * x[0]]), ([-1.0, -1.0], [1.0, 1.0])


@pytest.mark.parametrize(
    ("budget", "reason", "words"),
    [
        ({"memory_limit": 1}, "memory", "the memory budget ran out"),
        ({"max_boxes": 3000}, "boxes", "the box count budget ran out"),
    ],
)
def test_the_report_names_the_budget_that_stopped_the_search(budget, reason, words):
    V, box = undecidable()
    rep = certify(V, domain=box, time_limit=60, samples_per_box=0, **budget)
    assert rep.verdict.startswith("undecided")
    assert any(n.startswith(words) for n in rep.notes), rep.notes
    assert any(b.reason == reason for b in rep.open_boxes)
    if reason == "memory":
        assert held_bytes(rep.boxes["leaves"], 2, 1) <= 2**20
        assert rep.boxes["evaluated"] > 1000  # the guard let it run while memory allowed


def test_budgets_are_declared_options():
    assert DEFAULTS["max_boxes"] is None and DEFAULTS["memory_limit"] > 0
    V, box = undecidable()
    with pytest.raises(InvalidInputError, match="memory_limit"):
        certify(V, domain=box, memory_limit=0)
