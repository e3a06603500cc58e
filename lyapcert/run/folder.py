"""A run directory and its one owner, :class:`Run`.

A run (``lyapcert fit --out RUN``, :meth:`lyapcert.FittedModel.save`) is a folder:

* ``model.pt``: the model (:func:`lyapcert.load_model`) and its metadata (:class:`RunInfo`);
* ``summary.json``: the fit's metrics, with the ``model_sha256`` of the model it is about;
* ``loss.json``: the training loss per epoch;
* ``demonstrations.npz``: the demonstrations it was trained on (:func:`lyapcert.data.load_npz`);
* ``field.png`` (or other formats): the learned field;
* after ``lyapcert audit RUN [--certify [--global]]``: ``audit.json``, ``certificate.json``,
  ``global_certificate.json`` (and their figures), each bound to the model by its hash.

:meth:`Run.load` reads the folder by one rule and refuses, naming the file, a run whose files
disagree: a ``summary.json`` about another model (its ``model_sha256``), metadata of the wrong
kind or length (a ``scale`` that is not a finite number > 0, a ``target`` or ``data_box`` of
another length, :class:`RunInfo`), a ``demonstrations.npz`` of another dimension than the
model. Every command that reads a run (``lyapcert audit``, ``lyapcert export``) goes through it;
:meth:`Run.save` is how a run is written (:mod:`lyapcert.run.directory`: whole or not at all).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .. import atomic
from ..data import Demonstrations, load_npz, pad_box, save_npz
from ..datasets import dataset_names, load_dataset
from ..dynamics import StableDynamics, load_model
from ..errors import InvalidInputError, ModelFileError
from ..fingerprint import model_sha256
from .directory import write_run
from .info import RunFileError, RunInfo

MODEL_FILE, SUMMARY_FILE, LOSS_FILE, DEMOS_FILE = "model.pt", "summary.json", "loss.json", "demonstrations.npz"
#: Keys of the run's metadata that may hold a saved box (model coordinates), in order.
SAVED_BOX_KEYS = ("domain", "bounding_box", "box")


def run_folder(path: str | Path) -> Path:
    """The folder of a run given as the folder or as its ``model.pt``."""
    path = Path(path)
    return path if path.is_dir() else path.parent


def read_summary(path: Path, model_hash: str | None) -> dict[str, Any] | None:
    """The run's ``summary.json`` (None when there is none), checked to be about the model
    hashed ``model_hash``.

    Raises:
        RunFileError: not a JSON object, or a ``model_sha256`` of another model.
    """
    if not path.is_file():
        return None
    try:
        summary = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError):
        raise RunFileError(
            f"{path} is not a JSON file (empty, truncated or damaged): re-fit the run "
            f"(lyapcert fit --force) or remove it"
        ) from None
    if not isinstance(summary, dict):
        raise RunFileError(f"{path} holds a JSON {type(summary).__name__}, expected the object lyapcert fit writes")
    saved = summary.get("model_sha256")
    if saved is not None and saved != model_hash:
        raise RunFileError(
            f"{path} is about the model {str(saved)[:12]}, but the run's model.pt is {str(model_hash)[:12]} "
            f"(the files of two runs mixed?): re-fit the run (lyapcert fit --force) or remove it"
        )
    return summary


def reframe(demos: Demonstrations, info: RunInfo) -> Demonstrations:
    """``demos`` in the run's own frame (its ``scale`` and ``target``), so that figures map the
    run's coordinates exactly."""
    return Demonstrations(
        demos.positions, demos.velocities, demos.times, info.target_array, info.scale, demos.name, demos.units
    )


class Run:
    """A run directory: its model, its typed metadata (:attr:`info`), its summary, its
    demonstrations, its default audit box and its reports (module docstring).

    Build one with :meth:`load` (a saved run) or :meth:`from_model` (a model in memory, for
    :meth:`save`).
    """

    def __init__(
        self,
        model: StableDynamics,
        info: RunInfo,
        folder: Path | None = None,
        summary: dict[str, Any] | None = None,
        demonstrations: Demonstrations | None = None,
    ) -> None:
        self.model = model
        self.info = info
        self.folder = folder
        self.summary = summary
        self.saved_demonstrations = demonstrations

    def __repr__(self) -> str:
        return f"Run({str(self.folder)!r}, {self.model.dim}-D, energy {self.model.energy.family!r})"

    @property
    def model_file(self) -> Path:
        """The run's ``model.pt`` (relative to no folder when the run is in memory)."""
        return (self.folder or Path(".")) / MODEL_FILE

    @classmethod
    def from_model(
        cls, model: StableDynamics, info: dict[str, Any] | None = None, demonstrations: Demonstrations | None = None
    ) -> Run:
        """A run in memory: ``model`` with its metadata ``info`` (checked as :meth:`load` would)."""
        return cls(model, RunInfo.from_dict(info or {}, model.dim, "the run's metadata"), None, None, demonstrations)

    @classmethod
    def load(cls, path: str | Path) -> Run:
        """Read the run in the folder ``path`` (or whose ``model.pt`` is ``path``).

        Raises:
            ModelFileError: no model, or a damaged one (:func:`lyapcert.load_model`).
            RunFileError: files that disagree (module docstring); the message names the file.
        """
        folder = run_folder(path)
        model, extra = load_model(path)
        model_file = Path(path) if Path(path).is_file() else folder / MODEL_FILE
        info = RunInfo.from_dict(extra, model.dim, str(model_file))
        summary = read_summary(folder / SUMMARY_FILE, model_sha256(model)) if model_file.name == MODEL_FILE else None
        return cls(model, info, folder, summary, read_demonstrations(folder / DEMOS_FILE, model.dim))

    def demonstrations(self) -> Demonstrations | None:
        """The demonstrations the run was trained on, in the run's frame (:func:`reframe`): its
        ``demonstrations.npz``, else the dataset its metadata names (a LASA shape or a curated
        set, :func:`lyapcert.datasets.load_dataset`) when it has the model's dimension; None
        when there is neither."""
        return demonstrations_of(self.info, self.saved_demonstrations)

    def default_domain(
        self, box: Sequence[float] | None = None, data_units: bool = False, margin: float = 0.1
    ) -> tuple[np.ndarray, np.ndarray, str]:
        """``(lo, hi, rule)``: the box ``lyapcert audit`` checks, in model coordinates, and the
        rule that chose it (first that applies): ``box`` (``lo1..lon, hi1..hin``; in the data's
        units with ``data_units``); the bounding box of the LASA shape the run names, padded by
        ``margin``; the run's ``data_box``, padded by ``margin``; a box saved in the metadata
        (:data:`SAVED_BOX_KEYS`).

        Raises:
            InvalidInputError: a ``box`` of the wrong length, a saved box that is no box, or
                no box at all (then ``--box`` is asked for).
        """
        return domain_from_info(self.info, box, data_units, margin)

    def report(self, kind: str) -> Any:
        """The run's verification report ``kind`` (``"audit"``, ``"certify"``, ``"global"``),
        read and bound to the run's model (None when the run has none).

        Raises:
            ModelFileError: the report file is damaged or not this kind of report.
            StaleReportError: the report is about other weights (re-run ``lyapcert audit``).
        """
        classes = report_classes()
        if kind not in classes:
            raise InvalidInputError(f"unknown report {kind!r}; expected one of {list(classes)}")
        path = (self.folder or Path(".")) / f"{classes[kind].FILE_STEM}.json"
        return classes[kind].load(path, model=self.model) if path.is_file() else None

    def reports(self) -> dict[str, Any]:
        """Every report of :meth:`report`, by kind (None for a report not written)."""
        return {kind: self.report(kind) for kind in report_classes()}

    def save(
        self,
        out: str | Path,
        *,
        summary: dict[str, Any] | None = None,
        loss: list[float] | None = None,
        figures: Callable[[Path], dict[str, Path]] | None = None,
        overwrite: bool = False,
    ) -> dict[str, Path]:
        """Write the run into the folder ``out`` as one unit (:func:`lyapcert.run.directory.write_run`):
        ``model.pt`` (with the metadata as saved), ``summary.json`` (``summary`` with the model's
        ``model_sha256``), ``loss.json`` (when ``loss``), ``demonstrations.npz`` (when the run
        has them) and what ``figures(folder)`` writes; returns the paths by kind.

        Raises:
            InvalidInputError: ``out`` holds a run and ``overwrite`` is false.
            FileWriteError: a file cannot be written (the previous run is kept).
        """

        def write(folder: Path) -> dict[str, Path]:
            paths = {"model": self.model.save(folder / MODEL_FILE, extra=self.info.as_dict())}
            record = {**(summary or {}), "model_sha256": model_sha256(self.model)}
            paths["summary"] = atomic.write_text(folder / SUMMARY_FILE, json.dumps(record, indent=2))
            if loss is not None:
                paths["loss"] = atomic.write_text(folder / LOSS_FILE, json.dumps(loss))
            if self.saved_demonstrations is not None:
                paths["demonstrations"] = save_npz(self.saved_demonstrations, folder / DEMOS_FILE)
            if figures is not None:
                paths.update(figures(folder))
            return paths

        return write_run(out, write, overwrite=overwrite)


def demonstrations_of(info: RunInfo, saved: Demonstrations | None) -> Demonstrations | None:
    """:meth:`Run.demonstrations` of a run with metadata ``info`` and saved demonstrations
    ``saved`` (its ``demonstrations.npz``, or None)."""
    demos, name = saved, info.data
    if demos is None and name is not None and name in _named_sets():
        demos = load_dataset(name, downsample=1 if name in dataset_names()["curated"] else None)
    if demos is None or demos.dim != info.dim:
        return None
    return reframe(demos, info)


def _named_sets() -> set[str]:
    return {n for names in dataset_names().values() for n in names}


def report_classes() -> dict[str, Any]:
    """Report kind -> its class (``lyapcert.verify``'s public report types)."""
    from ..verify import AuditReport, CertificateReport, GlobalCertificate

    return {"audit": AuditReport, "certify": CertificateReport, "global": GlobalCertificate}


def read_demonstrations(path: Path, dim: int) -> Demonstrations | None:
    """The run's ``demonstrations.npz`` (None when there is none).

    Raises:
        RunFileError: the file cannot be read as demonstrations, or they are not ``dim``-D.
    """
    if not path.is_file():
        return None
    try:
        demos = load_npz(path, target_tol=None)
    except (ModelFileError, InvalidInputError, ValueError) as exc:
        raise RunFileError(
            f"{path}: not the run's demonstrations ({' '.join(str(exc).split())[:300]}): re-fit the "
            f"run (lyapcert fit --force) or remove it"
        ) from None
    if demos.dim != dim:
        raise RunFileError(
            f"{path} holds {demos.dim}-D demonstrations, but the run's model is {dim}-D (the files of "
            f"two runs mixed?): re-fit the run (lyapcert fit --force) or remove it"
        )
    return demos


def domain_from_info(
    info: RunInfo, box: Sequence[float] | None = None, data_units: bool = False, margin: float = 0.1
) -> tuple[np.ndarray, np.ndarray, str]:
    """:meth:`Run.default_domain` of a run's metadata ``info``."""
    dim, scale, target = info.dim, info.scale, info.target_array
    if box is not None:
        vals = np.asarray(box, dtype=float)
        if vals.size != 2 * dim:
            raise InvalidInputError(
                f"--box needs {2 * dim} numbers for a {dim}-D model (lo1..lo{dim}, hi1..hi{dim}); got {vals.size}"
            )
        lo, hi = vals[:dim], vals[dim:]
        if data_units:
            return (
                (lo - target) / scale,
                (hi - target) / scale,
                "--box (data units, converted with the run's scale and target)",
            )
        return lo, hi, "--box"
    name = info.data
    if name is not None and name in dataset_names()["lasa"]:
        demos = load_dataset(name, kind="lasa", downsample=1)
        lo, hi = demos.bounding_box(scaled=False, margin=margin)
        return (lo - target) / scale, (hi - target) / scale, f"bounding box of LASA {name!r} (margin {margin:g})"
    if info.data_box is not None:
        lo, hi = pad_box(info.data_box[0], info.data_box[1], margin)
        return lo, hi, f"bounding box of the run's demonstrations {name!r} (margin {margin:g})"
    for key in SAVED_BOX_KEYS:
        saved = info.saved.get(key)
        if saved is None:
            continue
        try:
            lo, hi = (saved["lo"], saved["hi"]) if isinstance(saved, dict) else saved
            lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
        except (KeyError, TypeError, ValueError):
            raise InvalidInputError(
                f"the run's {key!r} is not a box {{'lo': [...], 'hi': [...]}} or [lo, hi]; got {saved!r}"
            ) from None
        return lo, hi, f"box saved in the run ({key!r})"
    raise InvalidInputError(
        f"the run's data ({name!r}) is not a LASA shape and the run holds no bounding box; "
        f"give the audit box with --box lo1,...,lo{dim},hi1,...,hi{dim}"
    )
