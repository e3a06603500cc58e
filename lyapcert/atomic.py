"""Files that are either wholly written or not written at all.

Every file lyapcert writes goes through :func:`atomic_path`: the content is written to a
temporary file beside the target (same directory, so the same file system), flushed and
``fsync``-ed, then renamed onto the target with :func:`os.replace`, which POSIX makes
atomic. A reader therefore sees the old file or the new one, never a prefix of the new one,
whatever stops the write: a full disk, Ctrl-C, ``kill -9``, a crash. The temporary file is
removed when the write fails; one left by ``kill -9`` is named ``.<name>.<pid>.<tag>.tmp``
and is ignored by every reader.

:func:`check_writable` is for the start of long work: a run directory that cannot be written
is refused before the audit or the export runs, not after.

Errors are :class:`~lyapcert.errors.FileWriteError`: one line naming the file, the cause
(no space left, permission denied, ...) and that the previous file, if any, was kept.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from .errors import FileWriteError

#: Suffix of the temporary files :func:`atomic_path` writes (readers skip such files).
TMP_SUFFIX = ".tmp"


def temporary_name(path: Path) -> Path:
    """``.<name>.<pid>.<random>.tmp`` beside ``path``: unique to one write."""
    return path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}{TMP_SUFFIX}")


def is_temporary(path: str | Path) -> bool:
    """Whether ``path`` is a temporary file of :func:`atomic_path` (to be skipped by readers)."""
    name = Path(path).name
    return name.startswith(".") and name.endswith(TMP_SUFFIX)


def _write_error(path: Path, exc: OSError) -> FileWriteError:
    reason = {
        errno.ENOSPC: "no space left on the device",
        errno.EDQUOT: "disk quota exceeded",
        errno.EACCES: "permission denied",
        errno.EPERM: "permission denied",
        errno.EROFS: "read-only file system",
    }.get(exc.errno or 0, exc.strerror or str(exc))
    kept = "the previous file was kept" if path.exists() else "nothing was written"
    return FileWriteError(f"cannot write {path}: {reason}; {kept}")


def _fsync(path: Path) -> None:
    with open(path, "rb") as fh:
        os.fsync(fh.fileno())


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path to write ``path``'s new content to; on a normal exit of the block it
    is synced and renamed onto ``path`` (creating its folder), on any exception (Ctrl-C
    included) it is removed and ``path`` is left as it was.

    For writers that take a file name (``torch.save``, ``savefig``, a C compiler)::

        with atomic_path(out / "model.pt") as tmp:
            torch.save(state, tmp)

    Raises:
        FileWriteError: the folder or the file cannot be written (the cause named).
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise _write_error(path, exc) from exc
    tmp = temporary_name(path)
    try:
        yield tmp
        if not tmp.exists():
            raise FileWriteError(f"cannot write {path}: the writer produced no file")
        _fsync(tmp)
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise _write_error(path, exc) from exc
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (:func:`atomic_path`); returns ``path``."""
    path = Path(path)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data)
    return path


def write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; returns ``path``."""
    return write_bytes(path, text.encode("utf-8"))


def write_json(path: str | Path, obj: Any, **dumps_options: Any) -> Path:
    """Write ``json.dumps(obj, allow_nan=False, **dumps_options)`` and a newline atomically.

    NaN and infinity are refused (:class:`ValueError` from :mod:`json`) rather than written as
    the non-JSON tokens ``NaN`` / ``Infinity``; callers encode them first."""
    return write_text(path, json.dumps(obj, allow_nan=False, **dumps_options) + "\n")


def check_writable(folder: str | Path) -> Path:
    """Refuse, before long work, a folder in which files cannot be created: creates it if
    missing, then creates and removes a probe file.

    Raises:
        FileWriteError: the folder cannot be created or written (the cause named).
    """
    folder = Path(folder)
    probe = folder / ".lyapcert-write-probe"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with open(temporary_name(probe), "wb") as fh:
            name = Path(fh.name)
        name.unlink()
    except OSError as exc:
        reason = _write_error(probe, exc).args[0].split(": ", 1)[1].split(";")[0]
        raise FileWriteError(f"cannot write into {folder}: {reason}; nothing was done") from exc
    return folder
