"""Compiling a C export and calling it from Python (``ctypes``): for checks, tests and benchmarks.

:func:`find_compiler` looks for ``$CC``, then ``cc``, ``gcc`` and ``clang`` on ``PATH``;
:func:`compile_shared` builds a shared library from the export's ``.c`` file; :class:`CExport`
calls its ``<name>_eval`` entry point one state at a time, as a C caller would.
"""

from __future__ import annotations

import ctypes
import json
import os
import shlex
import shutil
import subprocess
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..atomic import atomic_path
from ..errors import BuildError, DimensionError

#: The compilers :func:`find_compiler` looks for after ``$CC``.
COMPILERS = ("cc", "gcc", "clang")
#: Flags of :func:`compile_shared` unless told otherwise (ISO arithmetic: no -ffast-math).
DEFAULT_FLAGS = ("-O2",)


def find_compiler() -> list[str] | None:
    """The C compiler command (``$CC`` split like a shell, else the first of :data:`COMPILERS`
    on ``PATH``), or ``None`` when there is none."""
    env = os.environ.get("CC", "").strip()
    if env:
        command = shlex.split(env)
        if shutil.which(command[0]):
            return command
    for name in COMPILERS:
        path = shutil.which(name)
        if path:
            return [path]
    return None


def compile_shared(
    sources: Sequence[Path], output: Path, flags: Sequence[str] = DEFAULT_FLAGS, shared: bool = True
) -> Path:
    """Compile ``sources`` into ``output`` (a shared library, or an executable with ``shared=False``);
    the folder of every source is on the include path (``-I``), so a caller finds the export's header.

    Raises:
        BuildError: no C compiler, or the compiler failed (its first error lines are quoted).
    """
    compiler = find_compiler()
    if compiler is None:
        raise BuildError(f"no C compiler found (looked for $CC, {', '.join(COMPILERS)} on PATH); install one or set CC")
    kind = ["-shared", "-fPIC"] if shared else []
    includes = [f"-I{folder}" for folder in dict.fromkeys(str(Path(s).parent) for s in sources)]

    def command(out: Path) -> list[str]:
        return [*compiler, *flags, *kind, *includes, "-o", str(out), *map(str, sources), "-lm"]

    with atomic_path(output) as tmp:  # the compiler writes a temporary file, renamed when it succeeded
        done = subprocess.run(command(tmp), capture_output=True, text=True)
        if done.returncode != 0:
            first = " | ".join(line for line in done.stderr.splitlines() if line.strip())[:400]
            raise BuildError(f"{shlex.join(command(output))} failed with status {done.returncode}: {first}")
    return output.resolve()  # absolute: ctypes.CDLL searches the system's folders for a bare name


class CExport:
    """A compiled C export, called through ``ctypes``.

    Args:
        library: the shared library built from ``<name>.c`` (:func:`compile_shared`).
        name: the export's name (the prefix of its C functions).
    """

    def __init__(self, library: Path, name: str) -> None:
        self.library = ctypes.CDLL(str(Path(library).resolve()))
        self.name = name
        double_p = ctypes.POINTER(ctypes.c_double)
        self._eval = getattr(self.library, f"{name}_eval")
        self._eval.restype = ctypes.c_int
        self._eval.argtypes = [double_p] * 5
        meta = getattr(self.library, f"{name}_metadata")
        meta.restype = ctypes.c_char_p
        meta.argtypes = []
        self.metadata = json.loads(meta().decode("ascii"))
        self.dim = int(self.metadata["dim"])

    def eval_one(self, x: np.ndarray, out: dict[str, np.ndarray] | None = None) -> tuple[int, dict[str, np.ndarray]]:
        """``(status, {f, V, gradV, Vdot})`` at one state ``x`` (``n`` floats, data units)."""
        x = np.ascontiguousarray(x, dtype=np.float64)
        if x.shape != (self.dim,):
            raise DimensionError(f"{self.name} takes one state of shape ({self.dim},), got {x.shape}")
        if out is None:
            out = {"f": np.zeros(self.dim), "V": np.zeros(1), "gradV": np.zeros(self.dim), "Vdot": np.zeros(1)}
        double_p = ctypes.POINTER(ctypes.c_double)
        args = [a.ctypes.data_as(double_p) for a in (x, out["f"], out["V"], out["gradV"], out["Vdot"])]
        return int(self._eval(*args)), out

    def __call__(self, points: np.ndarray) -> dict[str, np.ndarray]:
        """``{f, V, gradV, Vdot}`` at every row of ``points`` (``(N, n)``); NaN rows where the
        entry point refused the state (outside the valid input box)."""
        pts = np.asarray(points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != self.dim:
            raise DimensionError(f"{self.name} takes points of shape (N, {self.dim}), got {pts.shape}")
        out = {
            "f": np.full(pts.shape, np.nan),
            "V": np.full(len(pts), np.nan),
            "gradV": np.full(pts.shape, np.nan),
            "Vdot": np.full(len(pts), np.nan),
        }
        for i, x in enumerate(pts):
            status, one = self.eval_one(x)
            if status == 0:
                out["f"][i], out["V"][i], out["gradV"][i], out["Vdot"][i] = (
                    one["f"],
                    one["V"][0],
                    one["gradV"],
                    one["Vdot"][0],
                )
        return out
