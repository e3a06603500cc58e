"""A run directory as one consistent unit: written whole, replaced only when asked, never half.

:func:`write_run` is how :meth:`lyapcert.Run.save` (and so
:meth:`~lyapcert.fit.pipeline.FittedModel.save`) writes a run:

1. **Refuse** a folder that already holds a run (any of :data:`RUN_FILES`) unless
   ``overwrite`` (``lyapcert fit --force``): a new model must not be paired with the old
   model's ``audit.json`` or ``certificate.json``. :func:`check_run_target` is the same check,
   for the command line to make before it trains.
2. **Build** every file in a temporary sibling folder ``.<name>.<pid>.<tag>.tmp`` (each file
   itself written atomically, :mod:`lyapcert.atomic`); a failure or Ctrl-C there removes the
   folder and leaves the old run as it was. ``kill -9`` leaves the temporary folder, which
   readers skip (:func:`lyapcert.atomic.is_temporary`).
3. **Install** it. A folder that does not exist yet is created by renaming the temporary
   folder onto it: one ``rename``, atomic, so a reader sees no run or the whole new one. Into
   an existing folder (an empty one, or a run replaced with ``overwrite``) the files move one
   ``os.replace`` each, with Ctrl-C held back for those few renames (it is delivered after
   them): first the old run's reports and exports (:data:`STALE_ENTRIES`) are removed, then
   every new file except ``model.pt`` is moved in, and ``model.pt`` last. ``model.pt`` is the
   commit point: when it is the new one, every other file is too. Only a hard kill within
   those renames (microseconds) can leave a mix, and then it shows: ``summary.json`` records
   the ``model_sha256`` of its model (:mod:`lyapcert.fingerprint`), and every report is
   bound to the model by the same hash, so no reader takes a verdict for the wrong weights.
   Files of the folder that lyapcert did not write are left alone.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import threading
from collections.abc import Callable, Iterator
from pathlib import Path

from ..atomic import is_temporary, temporary_name
from ..errors import FileWriteError, InvalidInputError

#: The entries a run (``lyapcert fit``, then ``lyapcert audit``, ``lyapcert export``) writes,
#: as glob patterns; a folder holding any of them is a run.
RUN_FILES = ("model.pt", "summary.json", "loss.json", "demonstrations.npz", "field.*")
#: What belongs to the verification and export of a run, removed when the run is replaced.
STALE_ENTRIES = (
    "audit.json",
    "audit.png",
    "audit.pdf",
    "audit.svg",
    "certificate.json",
    "certificate.leaves.npz",
    "certificate.png",
    "certificate.pdf",
    "certificate.svg",
    "global_certificate.json",
    "sublevel.json",
    "sublevel.png",
    "sublevel.pdf",
    "sublevel.svg",
    "export",
)
#: The entry moved last into an existing folder (the commit point).
COMMIT_ENTRY = "model.pt"


def run_entries(folder: Path) -> list[str]:
    """The names of the run files and reports in ``folder`` (sorted; none: not a run)."""
    if not folder.is_dir():
        return []
    found = {p.name for pattern in (*RUN_FILES, *STALE_ENTRIES) for p in folder.glob(pattern) if not is_temporary(p)}
    return sorted(found)


def check_run_target(out: str | Path, overwrite: bool, option: str = "overwrite=True") -> Path:
    """Refuse, before any work, to write a run over an existing one unless ``overwrite``.

    Raises:
        InvalidInputError: ``out`` is a file, or holds a run and ``overwrite`` is false (the
            message names ``option``, which allows it).
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InvalidInputError(f"{out} is an existing file; expected a directory for the run")
    found = run_entries(out)
    if found and not overwrite:
        shown = ", ".join(found[:5]) + (f", ... ({len(found) - 5} more)" if len(found) > 5 else "")
        raise InvalidInputError(
            f"{out} already holds a run ({shown}); pass {option} to replace it (its reports and "
            f"exports are removed with it) or write to another folder"
        )
    return out


@contextlib.contextmanager
def sigint_held() -> Iterator[None]:
    """Hold Ctrl-C back during the block (re-raised as KeyboardInterrupt after it)."""
    if threading.current_thread() is not threading.main_thread() or signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        yield
        return
    caught: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: caught.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if caught:
        raise KeyboardInterrupt


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    else:
        path.unlink(missing_ok=True)


def _install(tmp: Path, out: Path) -> None:
    """Move the built run ``tmp`` into the existing folder ``out`` (module docstring, step 3)."""
    entries = sorted(tmp.iterdir(), key=lambda p: p.name == COMMIT_ENTRY)  # model.pt last
    with sigint_held():
        for pattern in STALE_ENTRIES:
            for stale in out.glob(pattern):
                _remove(stale)
        for entry in entries:
            target = out / entry.name
            if entry.is_dir() and target.is_dir():
                _remove(target)
            os.replace(entry, target)


def write_run(out: str | Path, write: Callable[[Path], dict[str, Path]], overwrite: bool = False) -> dict[str, Path]:
    """Write a run with ``write(folder) -> paths`` into ``out`` as one unit (module docstring);
    returns the paths as they are in ``out``.

    Raises:
        InvalidInputError: ``out`` holds a run and ``overwrite`` is false.
        FileWriteError: a file or the folder cannot be written (the old run is kept).
    """
    out = check_run_target(out, overwrite)
    tmp = temporary_name(Path(os.path.abspath(out)))  # --out . has no name of its own
    try:
        tmp.mkdir(parents=True)
        paths = write(tmp)
        if out.exists():
            _install(tmp, out)
        else:
            os.rename(tmp, out)
    except FileWriteError:
        raise
    except OSError as exc:
        raise FileWriteError(
            f"cannot write the run {out}: {exc.strerror or exc}; the previous run, if any, was kept"
        ) from exc
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    return {kind: out / Path(p).relative_to(tmp) for kind, p in paths.items()}
