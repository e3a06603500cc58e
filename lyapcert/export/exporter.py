"""One call from a model (or a run directory) to an export on disk, checked against the model.

:func:`export_model` writes the artefact of one format (:data:`FORMATS`) and, unless told not
to, evaluates it where the model was trained (:mod:`lyapcert.export.check`): the C file through
the system C compiler and ``ctypes``, the ONNX file through ONNX Runtime, the CasADi file
through ``casadi.Function.load``. :func:`export_run` is the same for a run directory (its
``model.pt`` and verification reports), what ``lyapcert export`` runs.

**Nothing unchecked that looks checked.** The files are written into a temporary folder
``.<name>.<pid>.<tag>.tmp`` inside the export folder (readers skip it,
:func:`lyapcert.atomic.is_temporary`) and checked there; only an export whose check passed,
or that was not asked to be checked (``check=False``, or no C compiler: the metadata file
says which under ``"check"``), is moved into the export folder, one ``os.replace`` per file.
A failed build (``--cflags=-Onope``), a failed check or any error removes the temporary folder
and leaves the export folder as it was; a failed check writes nothing (the result says so,
and ``check=False`` writes the files unchecked).
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .. import atomic
from ..dynamics import StableDynamics
from ..errors import FileWriteError, InvalidInputError, UnknownNameError
from ..options import Choice, Flag, Integer, Option, Strings, Text, validate
from ..run import Run
from .c_build import DEFAULT_FLAGS, CExport, compile_shared, find_compiler
from .c_code import check_name, generate_c
from .casadi_export import casadi_evaluator, data_units_function, save_casadi
from .check import check_export
from .metadata import data_scaling, export_metadata

#: The export formats: C source (CasADi's code generator), ONNX (torch.onnx), CasADi (Function.save).
FORMATS = ("c", "onnx", "casadi")
DEFAULT_NAME = "lyapcert_field"
#: The options of :func:`export_model` (``fmt`` and the keywords), each declared once
#: (:mod:`lyapcert.options`; the signature repeats the defaults for the reader, a test holds them
#: equal, and ``lyapcert export`` builds its flags from them).
EXPORT_OPTIONS: tuple[Option, ...] = (
    Choice("format", "c", choices=FORMATS, names=True, help=f"one of {', '.join(FORMATS)}"),
    Text("name", DEFAULT_NAME, help="the files' stem and the C functions' prefix (a C identifier)"),
    Flag("check", True, help="evaluate the artefact against the model"),
    Integer(
        "check_points",
        500,
        minimum=2,
        maximum=10**7,
        why="memory",
        help="points of the check (at most what fits in 1 GiB: about 10^5 to 10^6)",
    ),
    Strings("cflags", tuple(DEFAULT_FLAGS), help="C compiler flags of the check (format c)"),
)


@dataclasses.dataclass
class ExportResult:
    """What :func:`export_model` wrote and how it compared with the model.

    Attributes:
        format: one of :data:`FORMATS`.
        paths: the files written (``source``, ``header``, ``metadata``, ``model``, ``function``);
            empty when the check failed (nothing is written then).
        metadata: the metadata the artefact carries (:mod:`lyapcert.export.metadata`).
        check: :func:`~lyapcert.export.check.check_export`'s result, or ``None`` when not checked.
        note: why the export was not checked, when it was not.
    """

    format: str
    paths: dict[str, Path]
    metadata: dict[str, Any]
    check: dict[str, Any] | None = None
    note: str = ""


def check_format(fmt: str) -> str:
    """``fmt`` if it is one of :data:`FORMATS`, else :class:`UnknownNameError`."""
    if fmt not in FORMATS:
        raise UnknownNameError(f"unknown export format {fmt!r}; expected one of {', '.join(FORMATS)}")
    return fmt


def _check_c(
    paths: dict[str, Path], name: str, flags: Sequence[str], checker: Any
) -> tuple[dict[str, Any] | None, str]:
    """Compile the C export in a temporary folder and check it; ``(None, note)`` without a compiler."""
    if find_compiler() is None:
        return None, "not checked: no C compiler found (looked for $CC, cc, gcc, clang)"
    with tempfile.TemporaryDirectory(prefix="lyapcert-export-") as tmp:
        library = compile_shared([paths["source"]], Path(tmp) / f"lib{name}.so", flags)
        return checker(CExport(library, name)), ""


def export_model(
    model: StableDynamics,
    fmt: str,
    out_dir: str | Path,
    *,
    info: dict[str, Any] | None = None,
    run_dir: str | Path | None = None,
    name: str = DEFAULT_NAME,
    check: bool = True,
    check_points: int = 500,
    cflags: Sequence[str] = DEFAULT_FLAGS,
) -> ExportResult:
    """Export ``model`` in format ``fmt`` into ``out_dir``.

    Args:
        info: the run's saved metadata (``load_model``'s ``extra``): ``target`` and ``scale``
            fold the scaling in; ``data_box`` places the check's points. Without them the
            export works in the model's own coordinates.
        run_dir: where the verification reports are (``audit.json`` ...), if anywhere.
        name: the export's name: the files' stem and the C functions' prefix (a C identifier).
        check: evaluate the artefact on ``check_points`` points against the model.
        cflags: the compiler flags of the C check.

    Raises:
        UnknownNameError: ``fmt`` is not one of :data:`FORMATS`.
        InvalidInputError: ``name`` is not a C identifier, or ``out_dir`` is an existing file.
        MissingDependencyError: ONNX without the ``onnx`` package (or ``onnxruntime`` for the check).
        BuildError: the C check's compilation failed.
    """
    fmt = check_format(fmt)
    validate(
        EXPORT_OPTIONS,
        {"format": fmt, "name": name, "check": check, "check_points": check_points, "cflags": cflags},
        "export_model",
    )
    name, info = check_name(name), dict(info or {})
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InvalidInputError(f"the export folder {out} is an existing file; expected a directory (new or existing)")
    run = None if run_dir is None else Path(run_dir)
    if fmt == "onnx":
        from ..optional import require

        require("onnx", purpose="the ONNX export")
        if check:
            require(
                "onnxruntime",
                purpose="checking the ONNX export against the model",
                alternative="or skip the check (lyapcert export --no-check, export_model(check=False))",
            )
    created = not out.exists()
    atomic.check_writable(out)  # before any work
    staging, installed = atomic.temporary_name(out / name), False
    try:
        target, scale, _ = data_scaling(info, model.dim)
        meta = export_metadata(model, info, name=name, export_format=fmt, run_dir=run)
        staging.mkdir(parents=True)
        result = _write_and_check(model, fmt, staging, meta, info, target, scale, name, check, check_points, cflags)
        if result.check is not None and not result.check["passed"]:
            result.paths, result.note = {}, "check failed: nothing was written (check=False writes the files unchecked)"
            return result
        _record_check(result)
        result.paths, installed = _install(result.paths, staging, out), True
        return result
    finally:
        shutil.rmtree(staging, ignore_errors=True)
        if created and not installed and out.is_dir() and not any(out.iterdir()):
            out.rmdir()  # a folder made for an export that did not happen


def _write_and_check(
    model: StableDynamics,
    fmt: str,
    out: Path,
    meta: dict[str, Any],
    info: dict[str, Any],
    target: Any,
    scale: float,
    name: str,
    check: bool,
    check_points: int,
    cflags: Sequence[str],
) -> ExportResult:
    """The artefact of ``fmt`` written into ``out`` (the staging folder) and checked there."""

    def checker(evaluate: Any) -> dict[str, Any]:
        return check_export(evaluate, model, info, target, scale, fmt, n=check_points)

    if fmt == "onnx":
        from .onnx_export import export_onnx, onnx_evaluator

        paths, meta = export_onnx(model, meta, out)
        return ExportResult(fmt, paths, meta, checker(onnx_evaluator(paths["model"])) if check else None)
    function = data_units_function(model, target, scale, name)
    if fmt == "casadi":
        paths, meta = save_casadi(function, meta, out, name)
        return ExportResult(fmt, paths, meta, checker(casadi_evaluator(paths["function"])) if check else None)
    paths, meta = generate_c(function, meta, out)
    result, note = _check_c(paths, name, cflags, checker) if check else (None, "")
    return ExportResult(fmt, paths, meta, result, note)


def _record_check(result: ExportResult) -> None:
    """Add the check's outcome to the metadata file beside the artefact (C, CasADi)."""
    if "metadata" not in result.paths:
        return
    outcome = (
        result.check
        if result.check is not None
        else {"passed": None, "note": result.note or "not checked (check=False)"}
    )
    result.metadata = {**result.metadata, "check": outcome}
    atomic.write_text(result.paths["metadata"], json.dumps(result.metadata, indent=2, sort_keys=True) + "\n")


def _install(paths: dict[str, Path], staging: Path, out: Path) -> dict[str, Path]:
    """Move the staged files into ``out`` (the metadata file last); returns their new paths."""
    order = sorted(paths.items(), key=lambda kv: kv[0] == "metadata")
    installed = {}
    for kind, path in order:
        target = out / Path(path).relative_to(staging)
        try:
            os.replace(path, target)
        except OSError as exc:
            raise FileWriteError(f"cannot write {target}: {exc.strerror or exc}") from exc
        installed[kind] = target
    return {kind: installed[kind] for kind in paths}


def export_run(run: str | Path, fmt: str, out_dir: str | Path | None = None, **options: Any) -> ExportResult:
    """:func:`export_model` for the model of a run directory (or model file) ``run``: its saved
    metadata and verification reports go into the export; ``out_dir`` defaults to ``<run>/export``.

    Raises:
        ModelFileError: ``run`` holds no lyapcert model (or not a readable one), or its files
            disagree (:meth:`lyapcert.Run.load`).
    """
    check_format(fmt)
    check_name(options.get("name", DEFAULT_NAME))
    saved = Run.load(run)
    assert saved.folder is not None  # Run.load sets it (a Run from_model has none)
    out = Path(out_dir) if out_dir is not None else saved.folder / "export"
    return export_model(saved.model, fmt, out, info=saved.info.as_dict(), run_dir=saved.folder, **options)
