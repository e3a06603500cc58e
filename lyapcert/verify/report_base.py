"""What the audit and the certificate reports share: records stored as JSON, files, text.

A :class:`Record` is a dataclass stored as one JSON object, its fields in declaration order.
JSON has no infinities or NaN, so every float is written through :func:`json_number`
(``"inf"``, ``"-inf"``, ``"nan"`` as strings) and read back through :func:`unjson`, for the
fields declared with :func:`numbers` only: a text field that happens to read ``"nan"`` stays
text. A :class:`Report` is a record with a ``format`` tag, a text form and a 2-D figure,
saved as ``<FILE_STEM>.json`` (and ``<FILE_STEM>.png``).
"""

from __future__ import annotations

import dataclasses
import json
from abc import ABC, abstractmethod
from pathlib import Path
from typing import Any, Callable, ClassVar

import numpy as np

from ..plotting.save import figure_paths, save_figure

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


class Record:
    """Base of dataclasses stored as one JSON object (see the module docstring)."""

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
    lines += ["", f"wall time: {seconds:.2f} s ({', '.join(f'{k} {v:.2f} s' for k, v in timings.items())})",
              f"verdict: {verdict}"]
    return lines


def write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path``, creating its folder."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


@dataclasses.dataclass(kw_only=True)
class Report(Record, ABC):
    """Base of the verification reports: the fields they share and their JSON, text and
    file scaffolding.

    Attributes:
        energy, field: what was verified.
        seconds: total wall time; ``timings``: per stage.
        settings: every option that shaped the run.
        notes: things worth knowing (fallbacks, warnings).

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
    def from_json(cls, d: dict[str, Any] | str) -> Any:
        """Rebuild a report from :meth:`to_json` output (a dict or its JSON text)."""
        if isinstance(d, str):
            d = json.loads(d)
        return cls.from_dict({k: v for k, v in d.items() if k != "format"})

    # ------------------------------------------------------------------ text
    @abstractmethod
    def text_body(self) -> list[str]:
        """The lines of :meth:`to_text` between the energy and field and the footer."""

    def to_text(self) -> str:
        lines = [self.TITLE, f"energy: {self.energy}", f"field:  {self.field}", *self.text_body()]
        lines += text_footer(self.notes, self.seconds, self.timings, self.verdict)
        return "\n".join(lines)

    def __str__(self) -> str:  # pragma: no cover - convenience
        return self.to_text()

    # ------------------------------------------------------------------ figure
    @abstractmethod
    def plot(self, ax: Any = None) -> Any:
        """The 2-D figure of the report on ``ax`` (a new figure by default); returns the axes.
        The audit and the certificates also take ``demos=`` (drawn in the data's units)."""

    # ------------------------------------------------------------------ files
    def save_json(self, path: str | Path, **json_options: Any) -> Path:
        """Write :meth:`to_json` (called with ``json_options``) to ``path``."""
        return write_text(path, json.dumps(self.to_json(**json_options), indent=self.JSON_INDENT))

    def save_text(self, path: str | Path) -> Path:
        return write_text(path, self.to_text() + "\n")

    def save_plot(self, path: str | Path, formats: Any = None, dpi: float | None = None, demos: Any = None) -> list[Path]:
        """Write :meth:`plot`'s figure (with ``demos``: in the data's units) to ``path`` in each
        of ``formats`` (:func:`lyapcert.plotting.save_figure`); returns the paths written."""
        figure = self.plot() if demos is None else self.plot(demos=demos)
        return save_figure(figure, path, formats, dpi=dpi)

    def save(self, out_dir: str | Path, figure: bool = True, *, figure_formats: Any = None, demos: Any = None,
             **json_options: Any) -> dict[str, Path]:
        """Write ``<FILE_STEM>.json`` (``json_options``: see :meth:`save_json`) and, in 2-D with
        ``figure``, the figure ``<FILE_STEM>.png`` (or each of ``figure_formats``, such as
        ``"png,pdf"``; drawn in the data's units with ``demos``) into ``out_dir``; returns the
        paths by kind (``"figure"`` the first format, ``"figure (pdf)"`` the others)."""
        out = Path(out_dir)
        paths = {"json": self.save_json(out / f"{self.FILE_STEM}.json", **json_options)}
        if figure and self.dim == 2:
            paths.update(figure_paths(self.save_plot(out / f"{self.FILE_STEM}.png", figure_formats, demos=demos)))
        return paths
