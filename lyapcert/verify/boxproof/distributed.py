"""``certify(..., client=...)``: the branch and bound's batches evaluated on a Dask cluster.

The scheduler loop runs here, in the caller's process; the workers only evaluate batches.
It keeps the verdict identical to the single-process run by making the distributed run
evaluate *the same batches in the same order* as :meth:`BranchAndBound.run
<lyapcert.verify.boxproof.search.BranchAndBound.run>` would:

* the queue is first in, first out, and a batch's children go to its back. So while the queue
  holds at least a full batch (``min(batch, max_boxes - evaluated)`` boxes), the next batch is
  the same whether or not the batches in flight have come back: it is popped and sent at once.
  When the queue holds fewer, the loop waits for the oldest batch in flight;
* outcomes are absorbed (their leaves added, their children queued, their counterexamples
  listed) strictly in the order the batches were sent, whatever order they finish in;
* a box's fate is a function of the box (:meth:`BranchAndBound.evaluate
  <lyapcert.verify.boxproof.search.BranchAndBound.evaluate>`: interval passes per box, and
  sampled points that are a function of the box and the seed,
  :func:`~lyapcert.verify.boxproof.search.box_uniforms`), so which worker evaluates it does not
  matter; a task Dask retries after a worker died gives the same outcome.

So the leaves, their order, the counterexamples and the verdict are those of the
single-process run, and so is the box budget's stop. The time budget is checked before each
batch is sent and while waiting: at the stop, the batches that came back are absorbed, and the
boxes of those still in flight are cancelled and left undecided (reason ``"time"``), never
proved. A batch whose task failed for good because its workers died (Dask's ``KilledWorker``)
is left undecided (reason ``"worker lost"``) and the search goes on without its children; any
other error of a worker is raised, as it would be in one process.

**What the workers get.** The interval functions (:class:`~lyapcert.verify.core.bounds.Bounders`)
as their ``casadi.Function`` objects, which serialise exactly through CasADi's own format, and are
recompiled into :class:`~lyapcert.verify.IntervalFunction` on the worker (an ``IntervalFunction``
pickled by ``cloudpickle`` copies its operations' closures by value, and a copy is not the
function the evaluator compares by identity: the bounds it gives are sound but looser, and the
verdicts would differ); the search's other settings by plain pickle (so a function that would be
copied is refused, not changed); the energy and the field by ``cloudpickle`` (a torch model's
classes by reference, a user's class defined in ``__main__`` by value; any other class must be
importable on the workers). One payload, scattered once to every worker. Each worker rebuilds
the :class:`~lyapcert.verify.core.problem.Problem` (the SX graphs, used for the float64
re-checks of samples) and the interval functions from it on its first batch and keeps the
rebuilt settings, keyed by the SHA-256 of the payload (which holds the model's weights and
every setting), for the batches that follow (a worker keeps those of one run at a time); each
task evaluates its batch in a fresh search, so the threads of a worker share only read-only
state.
"""

from __future__ import annotations

import copyreg
import dataclasses
import hashlib
import io
import pickle
import time
from collections import deque
from concurrent.futures import CancelledError
from typing import Any

import casadi as ca

from ...errors import InvalidInputError, LyapcertError
from ...optional import require
from ..core.boxes import Boxes
from ..core.problem import Problem
from ..interval import IntervalFunction
from .search import UNDECIDED, BranchAndBound, SearchResult, SearchSpec, StepOutcome

#: The command that installs Dask for ``certify(client=...)`` and ``lyapcert audit --dask``.
INSTALL_DASK = 'pip install "lyapcert[dask]"'
#: Seconds :func:`connect` waits for the scheduler.
CONNECT_TIMEOUT = 10.0
#: Batches kept in flight per worker thread (one evaluating, one waiting to be picked up).
IN_FLIGHT_PER_THREAD = 2
#: Times a batch the scheduler cancelled (its input lost with a worker) is sent again.
RESUBMITS = 2
#: The reason of the boxes of a batch whose workers died (Dask's ``KilledWorker``).
WORKER_LOST = "worker lost"

#: On a worker: the rebuilt settings of the current run, keyed by the payload's SHA-256.
_WORKER_SPEC: dict[str, SearchSpec] = {}


class DistributedError(LyapcertError, RuntimeError):
    """The Dask cluster could not run the search (no workers, a payload that does not pickle or
    cannot be rebuilt on a worker)."""


def check_client(client: Any) -> Any:
    """``client`` if it is a ``distributed.Client`` with at least one worker.

    Raises:
        MissingDependencyError: ``distributed`` is not installed.
        InvalidInputError: ``client`` is something else.
        DistributedError: the cluster has no workers.
    """
    (distributed,) = require("distributed", purpose="certify(client=...)", install=INSTALL_DASK)
    if not isinstance(client, distributed.Client):
        raise InvalidInputError(
            f"certify(client=...) needs a dask.distributed.Client, got {type(client).__name__}; "
            "pass distributed.Client(ADDRESS), or client=None to search in this process"
        )
    if not client.nthreads():
        raise DistributedError(
            f"certify(client=...): the Dask cluster at {client.scheduler.address} has no workers; "
            "start some (dask worker ADDRESS) or pass client=None to search in this process"
        )
    return client


def connect(address: str, timeout: float | None = None) -> Any:
    """A ``distributed.Client`` of the scheduler at ``address`` (``lyapcert audit --dask``).

    Raises:
        MissingDependencyError: ``distributed`` is not installed.
        InvalidInputError: no scheduler answers at ``address`` within ``timeout`` seconds
            (default :data:`CONNECT_TIMEOUT`).
    """
    (distributed,) = require("distributed", purpose="--dask", install=INSTALL_DASK)
    wait = CONNECT_TIMEOUT if timeout is None else timeout
    try:
        return distributed.Client(address, timeout=wait)
    except (OSError, TimeoutError, ValueError) as exc:
        raise InvalidInputError(
            f"--dask {address}: no Dask scheduler answered within {wait:g} s ({type(exc).__name__}: {exc}); "
            "give the address the scheduler prints (tcp://HOST:PORT), or leave out --dask"
        ) from None


class _SettingsPickler(pickle.Pickler):
    """Plain pickle (no function pickled by value: a copy of a module's function is not the
    function, and the evaluators compare their operations by identity), with every
    :class:`~lyapcert.verify.IntervalFunction` sent as its ``casadi.Function`` and recompiled
    where it is read (the function serialises exactly, through CasADi's own format)."""

    dispatch_table = copyreg.dispatch_table.copy()
    dispatch_table[IntervalFunction] = lambda f: (IntervalFunction, (f.fn, f.affine))


def payload_of(spec: SearchSpec) -> bytes:
    """What a worker needs to rebuild ``spec``: the energy and the field (cloudpickle: a user's
    class may live in ``__main__``) and every other setting (:class:`_SettingsPickler`)."""
    import cloudpickle  # type: ignore[import-untyped]  # a dependency of distributed

    settings = {f.name: getattr(spec, f.name) for f in dataclasses.fields(spec) if f.name != "problem"}
    try:
        buffer = io.BytesIO()
        with ca.global_pickle_context():
            _SettingsPickler(buffer, protocol=pickle.HIGHEST_PROTOCOL).dump(settings)
            return bytes(cloudpickle.dumps((spec.problem.energy, spec.problem.field, buffer.getvalue())))
    except Exception as exc:
        raise DistributedError(
            f"certify(client=...): the problem cannot be sent to the workers ({type(exc).__name__}: {exc}); "
            "the energy and the field must pickle (cloudpickle), or pass client=None"
        ) from exc


def rebuild(payload: bytes) -> SearchSpec:
    """The :class:`SearchSpec` of :func:`payload_of` (on a worker): the problem rebuilt from the
    energy and the field, the interval functions recompiled from their CasADi functions.

    Raises:
        DistributedError: the payload cannot be read here (a class not importable on the worker).
    """
    try:
        with ca.global_unpickle_context():
            energy, field, settings = pickle.loads(payload)
            return SearchSpec(problem=Problem(energy, field), **pickle.loads(settings))
    except LyapcertError:
        raise
    except Exception as exc:
        raise DistributedError(
            f"certify(client=...): a worker cannot rebuild the problem ({type(exc).__name__}: {exc}); "
            "the energy's and the field's classes must be importable on the workers"
        ) from exc


def evaluate_on_worker(key: str, payload: bytes, batch: Boxes) -> StepOutcome:
    """A Dask task: ``batch``'s step, with the settings rebuilt from ``payload`` once per worker
    (a fresh search per task, so that threads of one worker share only the read-only settings)."""
    spec = _WORKER_SPEC.get(key)
    if spec is None:
        _WORKER_SPEC.clear()  # one run at a time: the last run's settings are dropped
        spec = _WORKER_SPEC[key] = rebuild(payload)
    return BranchAndBound(spec, {}).evaluate(batch)


class DistributedBranchAndBound:
    """The search of :class:`~lyapcert.verify.boxproof.search.BranchAndBound`, its batches
    evaluated on the workers of ``client`` (see the module docstring for why the verdict is
    the single-process one); :meth:`run` returns the same :class:`SearchResult`. A note for
    the report (the cluster) is added to ``notes``."""

    def __init__(self, spec: SearchSpec, timings: dict[str, float], client: Any, notes: list[str]) -> None:
        self.client = check_client(client)
        self.search = BranchAndBound(spec, timings)
        self.spec = spec
        threads = client.nthreads()
        self.in_flight = IN_FLIGHT_PER_THREAD * sum(threads.values())
        self._pending: deque[tuple[Any, Boxes, int]] = deque()  # (future, batch, times sent again)
        self._payload, self._key = b"", ""
        self._shipped: list[Any] = []  # the scattered payloads (one, or more after a loss)
        notes.append(
            f"distributed: batches evaluated on the {len(threads)} Dask worker(s) of {client.scheduler.address} "
            f"({sum(threads.values())} threads); the timings of the stages are summed over them"
        )

    def run(self, boxes: Boxes, t_start: float) -> SearchResult:
        """Search from ``boxes`` as :meth:`BranchAndBound.run` does, the batches on the cluster."""
        self._payload = payload_of(self.spec)
        self._key = hashlib.sha256(self._payload).hexdigest()
        self._shipped = [self.client.scatter(self._payload, broadcast=True, hash=False)]
        search, pending = self.search, self._pending
        search.queue.push(boxes)
        stop: str | None = None
        try:
            while True:
                stop = self._send(t_start)
                if not pending or stop == "time":
                    break
                if not self._absorb_oldest(t_start):
                    stop = "time"
                    break
                search.record_progress(t_start)
            self._settle(stop)
        finally:
            self.client.cancel([future for future, _, _ in pending] + self._shipped)
            pending.clear()
        return search.finish(stop)

    def _submit(self, batch: Boxes) -> Any:
        return self.client.submit(evaluate_on_worker, self._key, self._shipped[-1], batch, pure=False)

    def _send(self, t_start: float) -> str | None:
        """Send the batches the single-process run would evaluate next, up to :attr:`in_flight`;
        the budget's stop reason if it is spent."""
        search, pending = self.search, self._pending
        while search.queue.size and len(pending) < self.in_flight:
            stop = search.budget_spent(t_start)
            if stop is not None:
                return stop
            if pending and search.queue.size < search.next_batch_size():
                return None  # the next batch holds children of a batch in flight: wait for it
            batch = search.pop_batch()
            pending.append((self._submit(batch), batch, 0))
        return None

    def _absorb_oldest(self, t_start: float) -> bool:
        """Wait for the oldest batch in flight (until the time budget's end) and absorb it;
        False when the time ran out first. A batch the scheduler cancelled (its input lost with
        a worker) is sent again, with the payload scattered again, :data:`RESUBMITS` times."""
        from distributed import wait

        while True:
            future, batch, tries = self._pending[0]
            remaining = self.spec.time_limit - (time.perf_counter() - t_start)
            if remaining <= 0:
                return False
            try:
                wait([future], timeout=remaining)
            except TimeoutError:
                return False
            except CancelledError:
                pass  # sent again below, or left undecided by _take
            if future.status == "pending":
                return False
            if not future.cancelled() or tries >= RESUBMITS:
                break
            self._shipped.append(self.client.scatter(self._payload, broadcast=True, hash=False))
            self._pending[0] = (self._submit(batch), batch, tries + 1)
        self._pending.popleft()
        self._take(future, batch)
        return True

    def _settle(self, stop: str | None) -> None:
        """At a time stop: absorb the batches that came back, leave the others undecided."""
        for future, batch, _ in list(self._pending):
            if future.done():
                self._take(future, batch)
            else:
                future.cancel()
                self.search.evaluated -= len(batch)
                self.search.leaves.add(batch, UNDECIDED, stop or "time")
        self._pending.clear()

    def _take(self, future: Any, batch: Boxes) -> None:
        """Absorb a finished batch's outcome; a batch whose workers died (or that was cancelled
        for good) is left undecided."""
        from distributed.scheduler import KilledWorker

        try:
            outcome = future.result()
        except (KilledWorker, CancelledError):
            self.search.evaluated -= len(batch)
            self.search.leaves.add(batch, UNDECIDED, WORKER_LOST)
            return
        self.search.absorb(outcome)
