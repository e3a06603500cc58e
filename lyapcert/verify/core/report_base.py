"""What the audit and the certificate reports share: records stored as JSON, files, text.

A :class:`Record` is a dataclass stored as one JSON object, its fields in declaration order.
JSON has no infinities or NaN, so every float is written through :func:`json_number`
(``"inf"``, ``"-inf"``, ``"nan"`` as strings) and read back through :func:`unjson`, for the
fields declared with :func:`numbers` only: a text field that happens to read ``"nan"`` stays
text. A :class:`Report` is a record with a ``format`` tag, a text form and a 2-D figure,
saved as ``<FILE_STEM>.json`` (and ``<FILE_STEM>.png``), every file written atomically
(:mod:`lyapcert.atomic`: a reader sees the old file or the new one, never a prefix).

**Binding.** A verdict is about one set of weights. Every report records ``model_sha256``, the
:func:`lyapcert.fingerprint.model_sha256` of what it verified (:func:`binding`): of the
:class:`~lyapcert.dynamics.StableDynamics` (weights and configuration of the field and its
energy), or of the energy alone without a field; for a ``casadi.Function`` read from an ONNX
file (:func:`~lyapcert.verify.from_onnx`) the SHA-256 of the file's bytes, and
``model_hash_of`` says which. An object without weights lyapcert can serialise (a plain
``casadi.Function``, a user's ``to_casadi`` object) gives ``model_sha256 = None``:
``"unbound"``, and so does every report written before the hash existed. Whoever reads a
report back for a model compares the hashes (:meth:`Report.binding_to`, :meth:`Report.load`
with ``model=``): a report about other weights is refused with
:class:`~lyapcert.errors.StaleReportError`, an unbound one is never the model's verdict.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from abc import ABC, abstractmethod
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, dataclass_transform

import numpy as np

from ... import atomic
from ...errors import ModelFileError, StaleReportError
from ...fingerprint import model_sha256, short
from ...plotting.save import figure_paths, save_figure

_DECODE = "decode"
_STORED = "stored"


def json_number(v: Any) -> float | str:
    """``v`` as a JSON number, or ``"inf"``, ``"-inf"``, ``"nan"`` where it is not finite."""
    v = float(v)
    if np.isfinite(v):
        return v
    return "nan" if np.isnan(v) else ("inf" if v > 0 else "-inf")


def jsonable(obj: Any) -> Any:
    """``obj`` with records as dicts, arrays and tuples as lists, numpy scalars as Python ones
    and floats through :func:`json_number`; ``json.dumps`` accepts the result."""
    if isinstance(obj, Record):
        return obj.as_dict()
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return [jsonable(v) for v in obj.tolist()]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return json_number(obj)
    return obj


def unjson(obj: Any) -> Any:
    """The inverse of :func:`jsonable` for numbers: ``"inf"``, ``"-inf"``, ``"nan"`` become floats."""
    if isinstance(obj, dict):
        return {k: unjson(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [unjson(v) for v in obj]
    if obj in ("inf", "-inf", "nan"):
        return float(obj)
    return obj


def numbers(**field_options: Any) -> Any:
    """A record field of numbers (or containers of them): read back through :func:`unjson`."""
    return dataclasses.field(metadata={_DECODE: unjson}, **field_options)


def records(record_type: type[Record], **field_options: Any) -> Any:
    """A record field holding a list, or a dict by name, of ``record_type`` records."""

    def decode(v: Any) -> Any:
        if isinstance(v, dict):
            return {k: record_type.from_dict(r) for k, r in v.items()}
        return [record_type.from_dict(r) for r in v]

    return dataclasses.field(metadata={_DECODE: decode}, **field_options)


def not_stored(**field_options: Any) -> Any:
    """A record field left out of :meth:`Record.as_dict` (a live object, or stored by hand)."""
    return dataclasses.field(metadata={_STORED: False}, **field_options)


@dataclass_transform(field_specifiers=(dataclasses.field, numbers, records, not_stored))
def record(cls: Any = None, /, **options: Any) -> Any:
    """``dataclasses.dataclass`` (with the same ``options``) for a :class:`Record` subclass.

    The same class at run time; it tells a type checker that :func:`numbers`, :func:`records`
    and :func:`not_stored` make fields as ``dataclasses.field`` does (a field has a default only
    when given ``default=`` or ``default_factory=``), which it cannot see through the helpers."""
    if cls is None:
        return lambda c: dataclasses.dataclass(c, **options)
    return dataclasses.dataclass(cls, **options)


class Record:
    """Base of dataclasses stored as one JSON object (see the module docstring); a subclass is
    declared with :func:`record`."""

    # what dataclasses.dataclass sets on every subclass (declared for the type checker)
    __dataclass_fields__: ClassVar[dict[str, dataclasses.Field[Any]]]

    def stored_fields(self) -> list[dataclasses.Field]:
        """The fields :meth:`as_dict` writes, in its order (here: declaration order)."""
        return [f for f in dataclasses.fields(self) if f.metadata.get(_STORED, True)]

    def as_dict(self) -> dict[str, Any]:
        """The stored fields through :func:`jsonable`."""
        return {f.name: jsonable(getattr(self, f.name)) for f in self.stored_fields()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Any:
        """Rebuild a record from :meth:`as_dict` output (after a JSON round trip)."""
        decoders: dict[str, Callable[[Any], Any]] = {
            f.name: f.metadata[_DECODE] for f in dataclasses.fields(cls) if _DECODE in f.metadata
        }
        return cls(**{k: decoders[k](v) if k in decoders else v for k, v in d.items()})


def box_text(lo: Any, hi: Any, spec: str = ".4g") -> str:
    """``[lo_1, hi_1] x ... x [lo_n, hi_n]`` with numbers in format ``spec``."""
    return " x ".join(f"[{a:{spec}}, {b:{spec}}]" for a, b in zip(lo, hi))


def text_footer(notes: list[str], seconds: float, timings: dict[str, float], verdict: str) -> list[str]:
    """The last lines of a report's text: notes, wall time with its parts, and the verdict."""
    lines: list[str] = []
    if notes:
        lines += ["", "notes:"] + [f"  - {n}" for n in notes]
    lines += [
        "",
        f"wall time: {seconds:.2f} s ({', '.join(f'{k} {v:.2f} s' for k, v in timings.items())})",
        f"verdict: {verdict}",
    ]
    return lines


def write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` atomically (:func:`lyapcert.atomic.write_text`), creating its folder."""
    return atomic.write_text(path, text)


def read_json_file(path: str | Path, what: str = "report", fix: str = "re-run the command that wrote it") -> Any:
    """The JSON value stored in ``path``.

    Raises:
        ModelFileError: one line naming the file: missing, empty (0 bytes), not UTF-8, or not
            complete JSON (truncated), with ``fix``.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ModelFileError(f"cannot read the {what} {path}: {exc.strerror or exc}; {fix}") from None
    if not raw.strip():
        raise ModelFileError(f"the {what} {path} is empty ({len(raw)} bytes; an interrupted write?); {fix}")
    try:
        return json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise ModelFileError(
            f"the {what} {path} is not complete JSON ({len(raw)} bytes; "
            f"{' '.join(str(exc).split())[:120]}: truncated or corrupt?); {fix}"
        ) from None


# ----------------------------------------------------------------------------- binding
#: ``model_hash_of`` of a report: what its ``model_sha256`` is the hash of.
HASH_OF_MODEL = "weights and configuration"
HASH_OF_PAIR = "sha256 of the energy's and the field's hashes"
UNBOUND = "unbound"
#: The attribute by which a converter (``from_onnx``) tags the ``casadi.Function`` it returns
#: with the SHA-256 of the file it read.
SOURCE_HASH_ATTRIBUTE = "lyapcert_source_sha256"


def tag_source(function: Any, data: bytes, what: str) -> Any:
    """Tag ``function`` (a converter's ``casadi.Function``) with the SHA-256 of ``data``, the
    bytes it was read from (``what`` names them, e.g. ``"the ONNX file's bytes"``), so that the
    reports about it are bound to them (:func:`binding`); returns ``function``."""
    setattr(function, SOURCE_HASH_ATTRIBUTE, (hashlib.sha256(data).hexdigest(), what))
    return function


def _object_hash(obj: Any) -> tuple[str | None, str]:
    """``(hash, what it is of)`` of one verified object (``(None, UNBOUND)`` without one)."""
    if obj is None:
        return None, UNBOUND
    if hasattr(obj, "model") and hasattr(obj, "demos"):  # a FittedModel
        obj = obj.model
    tagged = getattr(obj, SOURCE_HASH_ATTRIBUTE, None)
    if isinstance(tagged, tuple) and len(tagged) == 2:
        return tagged[0], tagged[1]
    sha = model_sha256(obj)
    return (sha, HASH_OF_MODEL) if sha is not None else (None, UNBOUND)


def binding(energy: Any, field: Any = None) -> dict[str, Any]:
    """``{"model_sha256": ..., "model_hash_of": ...}`` of what a verifier was given (module
    docstring): the field's hash when it is a model around ``energy`` (or ``energy`` is None),
    the energy's without a field, a hash of both hashes otherwise; None (``"unbound"``) when
    either has no hash."""
    if hasattr(field, "model") and hasattr(field, "demos"):
        field = field.model
    if field is not None and (energy is None or energy is getattr(field, "energy", None)):
        sha, of = _object_hash(field)
    elif field is None:
        sha, of = _object_hash(energy)
    else:
        (he, _), (hf, _) = _object_hash(energy), _object_hash(field)
        sha = None if he is None or hf is None else hashlib.sha256(f"energy:{he};field:{hf}".encode()).hexdigest()
        of = UNBOUND if sha is None else HASH_OF_PAIR
    return {"model_sha256": sha, "model_hash_of": of}


def check_binding(report_sha: str | None, model_sha: str | None, source: Any, command: str) -> None:
    """Refuse a verdict recorded for ``report_sha`` when the model at hand is ``model_sha``.

    Raises:
        StaleReportError: the hashes differ, or the report records none (``"unbound"``).
    """
    if report_sha is not None and report_sha == model_sha:
        return
    if report_sha is None:
        raise StaleReportError(
            f"{source} is not bound to any model (no model_sha256: written before lyapcert "
            f"recorded it, or about an object without weights), the model is {short(model_sha)}; "
            f"make a fresh report: {command}"
        )
    raise StaleReportError(
        f"{source} is about model {short(report_sha)}, not the model at hand ({short(model_sha)}); "
        f"make a fresh report: {command}"
    )


@record(kw_only=True)
class Report(Record, ABC):
    """Base of the verification reports: the fields they share and their JSON, text and
    file scaffolding.

    Attributes:
        energy, field: what was verified.
        seconds: total wall time; ``timings``: per stage.
        settings: every option that shaped the run.
        notes: things worth knowing (fallbacks, warnings).
        model_sha256, model_hash_of: the hash of what was verified and what it is the hash
            of (:func:`binding`; None and ``"unbound"``: not bound to weights).

    A subclass is a dataclass that also has the fields ``verdict`` and ``dim``; it sets
    :attr:`FORMAT`, :attr:`FILE_STEM` and :attr:`TITLE` and implements :meth:`text_body` and
    :meth:`plot`. Its JSON lists its own fields first, then these.
    """

    #: The ``format`` tag of the JSON file.
    FORMAT: ClassVar[str]
    #: Name of the files :meth:`save` writes (``<FILE_STEM>.json``, ``<FILE_STEM>.png``).
    FILE_STEM: ClassVar[str]
    #: First line of :meth:`to_text`.
    TITLE: ClassVar[str]
    #: ``indent`` of ``json.dumps`` in :meth:`save_json` (``None``: one line).
    JSON_INDENT: ClassVar[int | None] = None

    energy: str
    field: str
    seconds: float
    timings: dict[str, float] = numbers()
    settings: dict[str, Any] = numbers()
    notes: list[str] = dataclasses.field(default_factory=list)
    model_sha256: str | None = None
    model_hash_of: str = UNBOUND

    if TYPE_CHECKING:  # fields of every subclass (class docstring), declared here for the type checker only:
        # at run time they stay the subclass's own fields, first in its JSON

        @property
        def verdict(self) -> str: ...

        @property
        def dim(self) -> int: ...

    def stored_fields(self) -> list[dataclasses.Field]:
        """The subclass's own stored fields, then the shared ones above."""
        shared = {f.name for f in dataclasses.fields(Report)}
        fields = super().stored_fields()
        return [f for f in fields if f.name not in shared] + [f for f in fields if f.name in shared]

    # ------------------------------------------------------------------ json
    def to_json(self) -> dict[str, Any]:
        """A JSON-serialisable dict (``json.dumps(report.to_json())`` works); see :meth:`from_json`."""
        return {"format": self.FORMAT, **self.as_dict()}

    @classmethod
    def from_json(cls, d: dict[str, Any] | str, folder: str | Path | None = None) -> Any:
        """Rebuild a report from :meth:`to_json` output (a dict or its JSON text); ``folder``:
        where its sidecar files are (see :meth:`load`, which reads a saved report)."""
        if isinstance(d, str):
            d = json.loads(d)
        return cls.from_dict({k: v for k, v in d.items() if k != "format"})

    # ------------------------------------------------------------------ text
    @abstractmethod
    def text_body(self) -> list[str]:
        """The lines of :meth:`to_text` between the energy and field and the footer."""

    def binding_line(self) -> str:
        """``model:  sha256 <12 digits> (<what it is of>)``, or that the report is unbound."""
        if self.model_sha256 is None:
            return "model:  unbound (no weights lyapcert can hash; this report is no model's verdict)"
        return f"model:  sha256 {short(self.model_sha256)} ({self.model_hash_of})"

    def to_text(self) -> str:
        lines = [self.TITLE, f"energy: {self.energy}", f"field:  {self.field}", self.binding_line(), *self.text_body()]
        lines += text_footer(self.notes, self.seconds, self.timings, self.verdict)
        return "\n".join(lines)

    def __str__(self) -> str:  # pragma: no cover - convenience
        return self.to_text()

    # ------------------------------------------------------------------ binding
    def binding_to(self, model: Any) -> str:
        """``"bound"`` (this report is about ``model``'s weights), ``"stale"`` (about other
        weights) or ``"unbound"`` (no hash recorded: a report from before the hash, or about
        an object without weights)."""
        if self.model_sha256 is None:
            return UNBOUND
        return "bound" if self.model_sha256 == binding(model)["model_sha256"] else "stale"

    def check_bound(self, model: Any, source: Any = "this report", command: str = "lyapcert audit RUN_DIR") -> None:
        """Refuse a report that is not about ``model`` (:meth:`binding_to`).

        Raises:
            StaleReportError: one line naming both hashes and ``command``, which makes a fresh report.
        """
        check_binding(self.model_sha256, binding(model)["model_sha256"], source, command)

    # ------------------------------------------------------------------ figure
    @abstractmethod
    def plot(self, ax: Any = None, *, demos: Any = None) -> Any:
        """The 2-D figure of the report on ``ax`` (a new figure by default); returns the axes.
        ``demos``: the model's demonstrations; the audit and the box certificates draw in the
        data's units with them (a report without a state-space figure ignores them)."""

    # ------------------------------------------------------------------ files
    def save_json(self, path: str | Path, **json_options: Any) -> Path:
        """Write :meth:`to_json` (called with ``json_options``) to ``path``."""
        return write_text(path, json.dumps(self.to_json(**json_options), indent=self.JSON_INDENT))

    @classmethod
    def load(cls, path: str | Path, model: Any = None, command: str = "lyapcert audit RUN_DIR") -> Any:
        """Read a report saved by :meth:`save_json` (its sidecar files too, where it has them).

        With ``model``, the report must be about it (:meth:`check_bound`).

        Raises:
            ModelFileError: the file is missing, empty, truncated, or not this kind of report.
            StaleReportError: ``model`` given and the report is about other weights, or unbound.
        """
        path = Path(path)
        d = read_json_file(path, "report", f"re-run {command} or remove it")
        if not isinstance(d, dict) or d.get("format") != cls.FORMAT:
            got = d.get("format") if isinstance(d, dict) else type(d).__name__
            raise ModelFileError(f"{path} is not a {cls.__name__} (expected format {cls.FORMAT!r}, got {got!r})")
        report = cls.from_json(d, folder=path.parent)
        if model is not None:
            report.check_bound(model, path, command)
        return report

    def save_text(self, path: str | Path) -> Path:
        return write_text(path, self.to_text() + "\n")

    def save_plot(
        self, path: str | Path, formats: Any = None, dpi: float | None = None, demos: Any = None
    ) -> list[Path]:
        """Write :meth:`plot`'s figure (with ``demos``: in the data's units) to ``path`` in each
        of ``formats`` (:func:`lyapcert.plotting.save_figure`); returns the paths written."""
        figure = self.plot() if demos is None else self.plot(demos=demos)
        return save_figure(figure, path, formats, dpi=dpi)

    def save(
        self,
        out_dir: str | Path,
        figure: bool = True,
        *,
        figure_formats: Any = None,
        demos: Any = None,
        **json_options: Any,
    ) -> dict[str, Path]:
        """Write ``<FILE_STEM>.json`` (``json_options``: see :meth:`save_json`) and, in 2-D with
        ``figure``, the figure ``<FILE_STEM>.png`` (or each of ``figure_formats``, such as
        ``"png,pdf"``; drawn in the data's units with ``demos``) into ``out_dir``; returns the
        paths by kind (``"figure"`` the first format, ``"figure (pdf)"`` the others)."""
        out = Path(out_dir)
        paths = {"json": self.save_json(out / f"{self.FILE_STEM}.json", **json_options)}
        if figure and self.dim == 2:
            paths.update(figure_paths(self.save_plot(out / f"{self.FILE_STEM}.png", figure_formats, demos=demos)))
        return paths
