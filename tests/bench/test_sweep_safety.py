"""Issue #15: concurrent and interrupted sweeps.

* a sweep holds a lock on ``--out``: a second one refuses at once (one line, exit 2), or with
  ``--wait`` queues behind it; every run, interrupted ones included, is kept in ``sweep.json``;
* Ctrl-C: one line on stderr, exit 130, no traceback, no partial or temporary file, and the
  workers of a process pool or the pending cells of a Dask executor are stopped.

Most tests replace the cell by :func:`fake_cell` (the sweep's machinery is under test, not the
training); a ``KeyboardInterrupt`` that escapes fails the test rather than stopping pytest.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import signal
import threading
import time
from pathlib import Path

import filelock
import pytest

from lyapcert.bench.cells import empty_row
from lyapcert.bench.sweep import run_sweep
from lyapcert.cli import main
from lyapcert.cli.common import run_command
from lyapcert.progress import Progress

#: The lock file a sweep holds in its output directory (lyapcert.bench.store.LOCK_NAME).
LOCK = "sweep.lock"
TINY = ["--small", "--epochs", "5", "--quiet", "--shapes", "Line", "--seeds", "1"]
CELL_CALLS: list[str] = []


def bench(out: Path, *extra: str, energies: str = "qf") -> int:
    """``lyapcert bench`` on one tiny cell per energy (Line, seed 0) into ``out``."""
    try:
        return main(["bench", "--energies", energies, *TINY, "--out", str(out), *extra])
    except KeyboardInterrupt as exc:
        pytest.fail(f"a KeyboardInterrupt escaped lyapcert.cli.main (expected exit status 130): {exc!r}")


def fake_cell(spec: dict) -> dict:
    """A finished cell without training."""
    CELL_CALLS.append(spec["energy"])
    return {"row": empty_row(spec), "details": {"sigint": str(signal.getsignal(signal.SIGINT))}}


def slow_cell(spec: dict) -> dict:
    """Seed 0 at once, the others after a minute (a cell still running when Ctrl-C comes)."""
    if spec["seed"] != 0:
        time.sleep(60)
    return fake_cell(spec)


def dask_cell(spec: dict) -> dict:
    """Seed 0 at once, the others after a second each."""
    if spec["seed"] != 0:
        time.sleep(1.0)
    return fake_cell(spec)


class InterruptedProgress(Progress):
    """A progress line that raises ``KeyboardInterrupt`` once the first cell is counted: Ctrl-C
    while the other cells are still running."""

    def update(self, n: int = 1, postfix: str | None = None) -> None:
        super().update(n, postfix)
        if n:
            raise KeyboardInterrupt


def cell_files(out: Path) -> list[str]:
    return sorted(p.name for p in (out / "cells").glob("*.json"))


def temp_files(out: Path) -> list[str]:
    return sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.name.endswith(".tmp"))


def runs(out: Path) -> list[dict]:
    return json.loads((out / "sweep.json").read_text())["runs"]


def one_line(err: str) -> str:
    assert err.endswith("\n") and err.count("\n") == 1, f"expected one line on stderr, got {err!r}"
    return err.rstrip("\n")


# ----------------------------------------------------------------------------- the lock on --out


def test_a_second_sweep_on_a_locked_out_is_refused_at_once_with_one_line(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    with filelock.FileLock(out / LOCK):
        start = time.perf_counter()
        code = bench(out)
        took = time.perf_counter() - start
    line = one_line(capsys.readouterr().err)
    assert code == 2
    assert line.startswith("lyapcert bench: error: ") and str(out) in line, line
    assert "another" in line and "--wait" in line, line
    assert took < 5.0, f"expected an immediate refusal, took {took:.1f} s"
    assert not (out / "cells").exists() and not (out / "sweep.json").exists()


def test_the_python_api_raises_sweep_in_use_error_a_lyapcert_error(tmp_path):
    from lyapcert.bench.store import sweep_lock
    from lyapcert.errors import LyapcertError, SweepInUseError

    assert issubclass(SweepInUseError, LyapcertError)
    with filelock.FileLock(tmp_path / LOCK), pytest.raises(SweepInUseError, match="--wait"):
        with sweep_lock(tmp_path):
            pass


def test_wait_queues_behind_a_running_sweep_and_both_runs_are_recorded(tmp_path, monkeypatch, capsys):
    out, release, codes = tmp_path / "out", threading.Event(), {}

    def blocking_cell(spec):
        if spec["energy"] == "qf":
            assert release.wait(20), "the test never released the first sweep"
        return fake_cell(spec)

    monkeypatch.setattr("lyapcert.bench.sweep.run_cell", blocking_cell)
    first = threading.Thread(target=lambda: codes.setdefault("first", bench(out, energies="qf")))
    second = threading.Thread(target=lambda: codes.setdefault("second", bench(out, "--wait", energies="ref")))
    try:
        first.start()
        deadline = time.monotonic() + 10
        while not (out / "sweep.json").exists() and time.monotonic() < deadline:
            time.sleep(0.05)  # the first sweep holds the lock once it has written sweep.json
        second.start()
        time.sleep(1.0)
        assert second.is_alive() and "ref__Line__0.json" not in cell_files(out), "expected --wait to wait"
    finally:
        release.set()
        first.join(20)
        second.join(20)
    assert codes == {"first": 0, "second": 0}
    assert [r["command"].split("--energies ")[1].split()[0] for r in runs(out)] == ["qf", "ref"]
    assert "waiting" in capsys.readouterr().err
    assert cell_files(out) == ["qf__Line__0.json", "ref__Line__0.json"]


def test_an_interrupted_run_and_its_resumption_are_both_recorded(tmp_path, monkeypatch, capsys):
    def interrupted_at_ref(spec):
        if spec["energy"] == "ref":
            raise KeyboardInterrupt
        return fake_cell(spec)

    out = tmp_path / "out"
    monkeypatch.setattr("lyapcert.bench.sweep.run_cell", interrupted_at_ref)
    assert bench(out, energies="qf,ref") == 130
    monkeypatch.setattr("lyapcert.bench.sweep.run_cell", fake_cell)
    assert bench(out, energies="qf,ref") == 0
    first, second = runs(out)
    assert (first["interrupted"], first["cells_run"], first["cells_already_done"]) == (True, 1, 0)
    assert (second["interrupted"], second["cells_run"], second["cells_already_done"]) == (False, 1, 1)
    assert cell_files(out) == ["qf__Line__0.json", "ref__Line__0.json"]


# ----------------------------------------------------------------------------- Ctrl-C


def test_ctrl_c_in_a_cell_exits_130_with_one_line_and_no_partial_file(tmp_path, monkeypatch, capsys):
    def interrupted_fit(*args, **kwargs):
        raise KeyboardInterrupt

    out = tmp_path / "out"
    monkeypatch.setattr("lyapcert.bench.cells.fit_model", interrupted_fit)  # inside the real cell
    code = bench(out)
    line = one_line(capsys.readouterr().err)
    assert code == 130
    assert line == "lyapcert bench: interrupted; 0 of 1 cells done, rerun the same command to resume"
    assert cell_files(out) == [] and temp_files(out) == []
    assert runs(out)[-1]["interrupted"] is True


def test_ctrl_c_while_a_cell_file_is_written_leaves_no_temporary_file(tmp_path, monkeypatch, capsys):
    real_replace = __import__("os").replace

    def interrupted_replace(src, dst):
        if "cells" in Path(dst).parts:
            raise KeyboardInterrupt  # the temporary file is complete, the rename has not happened
        return real_replace(src, dst)

    out = tmp_path / "out"
    monkeypatch.setattr("lyapcert.bench.sweep.run_cell", fake_cell)
    monkeypatch.setattr("lyapcert.atomic.os.replace", interrupted_replace)
    code = bench(out)
    assert code == 130 and one_line(capsys.readouterr().err).endswith("0 of 1 cells done, rerun the same command to resume")
    assert cell_files(out) == [] and temp_files(out) == []


def test_ctrl_c_in_any_command_is_one_line_and_exit_130(capsys):
    def handler(args):
        raise KeyboardInterrupt

    try:
        code = run_command("fit", handler, None)
    except KeyboardInterrupt:
        pytest.fail("a KeyboardInterrupt escaped run_command (expected exit status 130)")
    assert code == 130
    assert one_line(capsys.readouterr().err) == "lyapcert fit: interrupted"


def test_ctrl_c_stops_the_process_pool_workers_at_once(tmp_path, monkeypatch):
    """The second cell sleeps a minute in its worker: the sweep must not wait for it."""
    monkeypatch.setattr("lyapcert.bench.sweep.run_cell", slow_cell)
    monkeypatch.setattr("lyapcert.bench.sweep.Progress", InterruptedProgress)
    start = time.perf_counter()
    with pytest.raises(KeyboardInterrupt, match="1 of 2 cells done"):
        run_sweep(["qf"], ["Line"], [0, 1], tmp_path, workers=2, progress=False)
    took = time.perf_counter() - start
    assert took < 30, f"expected the running worker to be stopped, the sweep took {took:.0f} s"
    assert [p for p in mp.active_children() if p.is_alive()] == []
    assert cell_files(tmp_path) == ["qf__Line__0.json"] and temp_files(tmp_path) == []
    details = json.loads((tmp_path / "cells" / "qf__Line__0.json").read_text())["details"]
    assert details["sigint"] == str(signal.SIG_IGN)  # the workers leave Ctrl-C to the sweep


def test_ctrl_c_cancels_the_pending_cells_of_a_dask_executor(tmp_path, monkeypatch):
    distributed = pytest.importorskip("distributed")
    monkeypatch.setattr("lyapcert.bench.sweep.run_cell", dask_cell)
    monkeypatch.setattr("lyapcert.bench.sweep.Progress", InterruptedProgress)
    CELL_CALLS.clear()
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
        with distributed.Client(cluster) as client:
            with pytest.raises(KeyboardInterrupt, match="1 of 4 cells done"):
                run_sweep(["qf"], ["Line"], 4, tmp_path, executor=client.get_executor(), progress=False)
            time.sleep(3.5)  # long enough for the cells to run, had they not been cancelled
            assert len(CELL_CALLS) <= 2, f"expected the pending cells cancelled, {len(CELL_CALLS)} of 4 ran"
    assert cell_files(tmp_path) == ["qf__Line__0.json"]
