"""Issue #25: a ``lyapcert bench`` killed with ``kill -9`` leaves no worker behind, and its run
is in ``sweep.json`` as started and never finished.

A real ``lyapcert bench --workers 2`` subprocess at a tiny size: once its workers have started
cells, the parent is killed with SIGKILL (no handler runs); its workers (each ~0.8 GB with
torch) must be gone within a few seconds rather than stay blocked on the pool's queue.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

#: Seconds the workers may take to die once their parent is killed.
GRACE = 5.0


def _workers(proc: psutil.Process) -> list[psutil.Process]:
    """The sweep's pool workers: its children running multiprocessing's spawn entry point."""
    found = []
    for child in proc.children(recursive=True):
        try:
            if "multiprocessing" in " ".join(child.cmdline()) and "resource_tracker" not in " ".join(child.cmdline()):
                found.append(child)
        except psutil.NoSuchProcess:
            continue
    return found


def _alive(p: psutil.Process) -> bool:
    try:
        return p.is_running() and p.status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


def _wait_for(condition, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(0.2)
    pytest.fail(f"timed out after {timeout:.0f} s waiting for {what}")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="kill -9 and /proc semantics checked on Linux")
def test_kill_9_of_a_real_bench_leaves_no_worker_and_a_started_run(tmp_path):
    out = tmp_path / "out"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "lyapcert.cli", "bench", "--energies", "qf", "--shapes", "Line", "--seeds", "6",
           "--small", "--epochs", "3", "--audit-budget", "50", "--workers", "2", "--quiet", "--out", str(out)]
    log = open(tmp_path / "stderr.txt", "wb")
    proc = subprocess.Popen(cmd, env=env, cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=log, start_new_session=True)
    parent, workers = psutil.Process(proc.pid), []
    try:
        workers = _wait_for(lambda: len(w := _workers(parent)) == 2 and w, 120, "two pool workers")
        _wait_for(lambda: list((out / "cells").glob("*.json")), 120, "a first finished cell (the workers running)")
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
        start = time.monotonic()
        alive = workers
        while alive and time.monotonic() - start < GRACE:
            time.sleep(0.1)
            alive = [w for w in alive if _alive(w)]
        assert not alive, f"pool workers {[w.pid for w in alive]} outlived their killed parent by {GRACE} s"
    finally:
        for p in [parent, *workers]:
            with contextlib.suppress(psutil.Error):
                p.kill()
        with contextlib.suppress(OSError):
            os.killpg(proc.pid, signal.SIGKILL)  # whatever is left of the session the test started
        proc.wait(10)
        log.close()
    (run,) = json.loads((out / "sweep.json").read_text())["runs"]
    assert run["status"] == "started" and "wall_s" not in run and "ended" not in run
    assert run["command"].startswith("lyapcert bench --energies qf") and run["settings"]["epochs"] == 3
    assert all(not p.name.endswith(".tmp") for p in Path(out).rglob("*"))
