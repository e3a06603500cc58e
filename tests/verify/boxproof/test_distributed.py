"""certify(client=...) and lyapcert audit --certify --dask: the batches of boxes on a real Dask
scheduler and worker processes on loopback, with the leaves, counterexamples and verdict of the
single-process run; per-box samples that do not depend on the batch; a worker killed mid-run."""

from __future__ import annotations

import json
import logging
import os
import sys

import casadi as ca
import cloudpickle
import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.linalg import solve_continuous_lyapunov

from lyapcert.cli import audit as audit_cli
from lyapcert.cli.audit import main_audit
from lyapcert.dynamics import StableDynamics
from lyapcert.energies import make
from lyapcert.errors import InvalidInputError
from lyapcert.run import Run
from lyapcert.verify import certify
from lyapcert.verify.boxproof import distributed as dist
from lyapcert.verify.boxproof.search import box_uniforms
from lyapcert.verify.core.boxes import Boxes

distributed = pytest.importorskip("distributed")


@pytest.fixture(scope="module")
def client():
    """Two worker processes of one thread each, on loopback (one cluster for the module: it takes
    seconds to start)."""
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None, silence_logs=logging.ERROR
        ) as cluster,
        distributed.Client(cluster) as c,
    ):
        yield c


def linear(n):
    A = (
        np.array([[-1.0, 2.0], [-3.0, -1.5]])
        if n == 2
        else np.array([[-1.0, 2.0, 0.0], [-3.0, -1.5, 1.0], [0.0, -1.0, -2.0]])
    )
    P = solve_continuous_lyapunov(A.T, -np.eye(n))
    x = ca.SX.sym("x", n)
    return ca.Function("V", [x], [ca.bilin(ca.DM(P), x, x)]), ca.Function("f", [x], [ca.mtimes(ca.DM(A), x)])


def assert_same_search(one, two):
    """The two reports hold the same search: leaves (in order), counts, counterexamples, verdict."""
    assert two.verdict == one.verdict
    for key in ("lo", "hi", "status", "depth", "proved"):
        np.testing.assert_array_equal(two.leaves[key], one.leaves[key], err_msg=key)
    assert two.boxes == one.boxes
    assert two.fractions == one.fractions and two.proved_fraction == one.proved_fraction
    assert [c.to_dict() if hasattr(c, "to_dict") else vars(c) for c in two.counterexamples] == [
        c.to_dict() if hasattr(c, "to_dict") else vars(c) for c in one.counterexamples
    ]
    assert two.n_counterexamples == one.n_counterexamples and two.n_open == one.n_open
    assert any(note.startswith("distributed: batches evaluated on the 2 Dask worker(s)") for note in two.notes), (
        two.notes
    )


# =============================================================== per-box samples
@st.composite
def boxes_of(draw):
    n = draw(st.integers(1, 4))
    B = draw(st.integers(1, 12))
    lo = np.array(draw(st.lists(st.floats(-1e3, 1e3), min_size=B * n, max_size=B * n))).reshape(B, n)
    w = np.array(draw(st.lists(st.floats(0, 10), min_size=B * n, max_size=B * n))).reshape(B, n)
    depth = np.array(draw(st.lists(st.integers(0, 60), min_size=B, max_size=B)), dtype=np.int16)
    boxes = Boxes.domain(np.zeros(n), np.ones(n), 1).take(np.zeros(B, dtype=int))
    return Boxes(lo, lo + w, depth, boxes.proved, boxes.routes, boxes.v_lo, boxes.grad_sq_lo, boxes.vdot_hi)


@given(boxes=boxes_of(), seed=st.integers(0, 2**32 - 1), count=st.integers(1, 4), order=st.randoms())
@settings(deadline=None)
def test_a_box_draws_the_same_numbers_in_any_batch(boxes, seed, count, order):
    u = box_uniforms(boxes, seed, count)
    assert u.shape == (len(boxes), count, boxes.lo.shape[1]) and np.all((u >= -1) & (u < 1))
    perm = np.array(order.sample(range(len(boxes)), len(boxes)))
    np.testing.assert_array_equal(box_uniforms(boxes.take(perm), seed, count), u[perm])  # order, batch size
    np.testing.assert_array_equal(box_uniforms(boxes.take(perm[:1]), seed, count), u[perm[:1]])
    if boxes.lo.size * count >= 4:  # 64 random bits per number: another seed or depth gives other numbers
        assert not np.array_equal(box_uniforms(boxes, seed ^ 1, count), u)
        deeper = boxes.take(slice(None))
        deeper.depth = deeper.depth + 1
        assert not np.array_equal(box_uniforms(deeper, seed, count), u)
    flipped = boxes.take(slice(None))
    flipped.lo = np.where(flipped.lo == 0, -0.0, flipped.lo)
    np.testing.assert_array_equal(box_uniforms(flipped, seed, count), u)  # -0.0 is the same corner


def dip():
    """V = |x|^2 - 0.5 exp(-|x - c|^2 / 0.01): negative on a small disc around c."""
    x = ca.SX.sym("x", 2)
    d = x - ca.DM([0.45, -0.3])
    return ca.Function("V", [x], [ca.dot(x, x) - 0.5 * ca.exp(-ca.dot(d, d) / 0.01)])


def test_the_batch_size_does_not_change_the_leaves_nor_the_counterexamples():
    """Planted: a negative dip refuted by sampled points. A box's samples are a function of the
    box (not of its row in one generator's stream), so batches of 7 and of 1024 boxes find the
    same counterexamples in the same boxes (the old shared generator gave each box other points
    for another batch size, and so other counterexample points)."""
    V = dip()
    runs = [certify(V, None, domain=([-1, -1], [1, 1]), max_boxes=20000, batch=b, samples_per_box=4) for b in (7, 1024)]
    for rep in runs:
        assert rep.verdict.startswith("not certified") and rep.n_counterexamples > 0
    keys = []
    for rep in runs:
        order = np.lexsort(np.concatenate([rep.leaves["lo"], rep.leaves["hi"]], axis=1).T)
        cex = sorted((tuple(c.box_lo), tuple(c.box_hi), tuple(c.point), c.V) for c in rep.counterexamples)
        keys.append((rep.leaves["lo"][order], rep.leaves["hi"][order], rep.leaves["status"][order], cex))
    for a, b in zip(keys[0][:3], keys[1][:3]):
        np.testing.assert_array_equal(a, b)
    assert keys[0][3] == keys[1][3]


# =============================================================== the cluster
@pytest.mark.parametrize("n", [2, 3])
def test_dask_gives_the_single_process_search_of_a_linear_system(client, n):
    V, f = linear(n)
    lo, hi = -np.ones(n), np.ones(n)
    kw = dict(domain=(lo, hi), r_min=0.02, time_limit=60, batch=32, initial_boxes=64)  # many batches in flight
    one = certify(V, f, **kw)
    two = certify(V, f, client=client, **kw)
    assert one.certified
    assert_same_search(one, two)


def test_dask_gives_the_single_process_search_of_a_torch_model_under_the_box_budget(client):
    """A 3-D REF field of random weights (torch, pickled to the workers) left undecided by the box
    budget: the same boxes are evaluated, so the same leaves are open."""
    torch.manual_seed(3)
    model = StableDynamics(make("ref", 3), hidden=(8,)).double()
    kw = dict(domain=(-np.ones(3), np.ones(3)), time_limit=60, max_boxes=1500, batch=100, initial_boxes=64)
    kw.update(global_route=False)  # the engine itself, not the route through certify_global
    one = certify(model.energy, model, **kw)
    two = certify(model.energy, model, client=client, **kw)
    assert one.boxes["evaluated"] <= 1500
    assert_same_search(one, two)


def test_a_planted_counterexample_is_found_the_same_on_the_cluster(client):
    kw = dict(domain=([-1, -1], [1, 1]), max_boxes=20000, batch=64, time_limit=60)
    one = certify(dip(), None, **kw)
    two = certify(dip(), None, client=client, **kw)
    assert one.verdict.startswith("not certified") and one.n_counterexamples > 0
    assert all(c.V <= 0 for c in two.counterexamples)
    assert_same_search(one, two)


class DiesOnce:
    """An energy ``|x|^2`` whose first unpickling (on a worker) kills that worker's process: the
    first process to create ``marker`` exits at once, as a worker killed by the system would."""

    dim = 2

    def __init__(self, marker):
        self.marker = str(marker)

    def to_casadi(self, x):
        return ca.dot(x, x)

    def __setstate__(self, state):
        self.__dict__.update(state)
        try:
            fd = os.open(self.marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            return
        os.close(fd)
        os._exit(1)


@pytest.fixture
def by_value():
    """DiesOnce is pickled by value (the workers need not import this test module)."""
    module = sys.modules[__name__]
    cloudpickle.register_pickle_by_value(module)
    yield
    cloudpickle.unregister_pickle_by_value(module)


def test_a_worker_killed_mid_run_is_retried_and_changes_nothing(client, by_value, tmp_path):
    kw = dict(domain=([-1, -1], [1, 1]), batch=32, initial_boxes=64, time_limit=60)
    one = certify(DiesOnce(tmp_path / "never"), None, **kw)  # unpickled nowhere: nothing dies
    two = certify(DiesOnce(tmp_path / "killed"), None, client=client, **kw)
    assert (tmp_path / "killed").exists()  # a worker did die
    assert one.certified
    assert_same_search(one, two)
    client.wait_for_workers(2, timeout=60)  # the nanny restarts it, for the tests that follow


def test_a_batch_whose_worker_died_for_good_is_left_undecided_never_proved(client, by_value, tmp_path):
    """With no retry allowed, the batches the killed worker held fail (KilledWorker): their boxes
    are open ("worker lost"), so the box is not certified, and every proved leaf is one of the
    single-process run's (the same fates, on a subtree; which batches were on the killed worker,
    and so how much is proved, depends on the scheduler's timing)."""
    kw = dict(domain=([-1, -1], [1, 1]), batch=32, initial_boxes=64, time_limit=60)
    one = certify(DiesOnce(tmp_path / "never"), None, **kw)
    scheduler = client.cluster.scheduler
    allowed, scheduler.allowed_failures = scheduler.allowed_failures, 0
    try:
        two = certify(DiesOnce(tmp_path / "killed"), None, client=client, **kw)
    finally:
        scheduler.allowed_failures = allowed
    client.wait_for_workers(2, timeout=60)
    assert (tmp_path / "killed").exists()
    assert one.certified and not two.certified and two.verdict.startswith("undecided")
    assert any(b.reason == dist.WORKER_LOST for b in two.open_boxes)
    proved = two.leaves["status"] == 0
    single = {
        (tuple(a), tuple(b)) for a, b, s in zip(one.leaves["lo"], one.leaves["hi"], one.leaves["status"]) if s == 0
    }
    assert all(
        (tuple(a), tuple(b)) in single for a, b in zip(two.leaves["lo"][proved], two.leaves["hi"][proved])
    )


def test_the_time_budget_leaves_the_batches_in_flight_undecided(client):
    V, f = linear(3)
    rep = certify(V, f, domain=(-np.ones(3), np.ones(3)), r_min=1e-4, time_limit=0.5, batch=16, client=client)
    assert rep.verdict.startswith("undecided") and not rep.certified
    assert {b.reason for b in rep.open_boxes} == {"time"}
    assert rep.fractions["undecided"] > 0


def test_a_client_that_is_not_a_dask_client_is_refused():
    V, _ = linear(2)
    with pytest.raises(InvalidInputError, match="needs a dask.distributed.Client, got str"):
        certify(V, None, domain=([-1, -1], [1, 1]), client="tcp://127.0.0.1:8786")


# =============================================================== the command line
def engine_only(*args, **kwargs):
    """certify with the box left to the engine (not the route through certify_global): the search to distribute."""
    kwargs.update(global_route=False, global_certificate=None)
    return certify(*args, **kwargs)


def test_cli_audit_certify_dask_against_a_local_cluster(client, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(audit_cli, "certify", engine_only)
    torch.manual_seed(0)
    model = StableDynamics(make("qf", 2), hidden=(8,)).double()
    runs = {}
    for name, extra in (("one", []), ("two", ["--dask", client.scheduler.address])):
        Run.from_model(model).save(tmp_path / name)
        argv = [str(tmp_path / name), "--box=-1,-1,1,1", "--budget", "400", "--top-k", "1", "--random-starts", "1"]
        code = main_audit(argv + ["--certify", "--certify-time", "60", "--no-figure"] + extra)
        assert code == 0, capsys.readouterr().out
        runs[name] = json.loads((tmp_path / name / "certificate.json").read_text())
    one, two = runs["one"], runs["two"]
    assert two["verdict"] == one["verdict"] and two["boxes"] == one["boxes"] and two["fractions"] == one["fractions"]
    assert two["proof_route"] == "engine" and any("Dask worker" in note for note in two["notes"])
    assert not any("Dask worker" in note for note in one["notes"])


def test_cli_dask_needs_certify_and_a_scheduler(tmp_path, capsys, monkeypatch):
    torch.manual_seed(0)
    Run.from_model(StableDynamics(make("qf", 2), hidden=(8,)).double()).save(tmp_path)
    assert main_audit([str(tmp_path), "--box=-1,-1,1,1", "--dask", "tcp://127.0.0.1:9"]) == 2
    assert "--dask distributes the box proof and needs --certify" in capsys.readouterr().err
    monkeypatch.setattr(dist, "CONNECT_TIMEOUT", 1.0)
    argv = [str(tmp_path), "--box=-1,-1,1,1", "--budget", "400", "--top-k", "1", "--random-starts", "1", "--no-figure"]
    assert main_audit(argv + ["--certify", "--dask", "tcp://127.0.0.1:9"]) == 2
    err = capsys.readouterr().err
    assert (
        "--dask tcp://127.0.0.1:9: no Dask scheduler answered within 1 s" in err and len(err.strip().splitlines()) == 1
    )
