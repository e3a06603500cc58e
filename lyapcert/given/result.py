"""What :func:`~lyapcert.given.fit.fit_certificate` returns, and its folder on disk.

A :class:`GivenFit` folder holds, each file written atomically (:mod:`lyapcert.atomic`):

* ``energy.pt``: the float64 energy (a family's :meth:`~lyapcert.energies.Energy.to_file_dict`,
  or the plain network's), read back with ``torch.load(weights_only=True)`` only;
* ``field.casadi``: the field's CasADi serialisation (what the proof was about);
* ``sublevel.json``: the :class:`~lyapcert.verify.SublevelReport`, whose ``model_sha256`` is
  the hash of the energy's and the field's hashes (:func:`~lyapcert.verify.core.report_base.binding`);
* ``fit.json``: the system, the box, the options, the timings, the sample counts and the hashes.

:meth:`GivenFit.load` recomputes both hashes from the files it read and refuses the report
(:class:`~lyapcert.errors.StaleReportError`) when it is not about them: an energy or a field
replaced after the proof cannot keep the proof's verdict.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import types
from pathlib import Path
from typing import Any

import casadi as ca
import torch

from ..atomic import atomic_path, write_json, write_text
from ..energies import registry
from ..errors import InvalidInputError, ModelFileError
from ..fingerprint import model_sha256
from ..model_files import check_weights
from ..torch_files import read_weights_only, state_dict_diff
from ..verify import SublevelReport
from ..verify.core.report_base import SOURCE_HASH_ATTRIBUTE, binding, check_binding, read_json_file
from .training import NETWORK_FORMAT, PlainNetwork

#: The ``format`` of ``fit.json``.
FORMAT = "lyapcert-given-fit/1"
FIELD_WHAT = "the field's CasADi serialisation"
NETWORK_WHAT = "the network's weights and configuration"


@dataclasses.dataclass
class GivenFit:
    """The fitted energy (float64), its sublevel ``report``, the ``system`` (name or how it was
    given: ``source``), the box ``lo``/``hi``, ``timings`` (seconds: simulation, stage 1, stage 2,
    proof, total), the resolved ``options``, the ``samples`` counts with the shaping ``band``
    (:func:`~lyapcert.given.fit.shaping_band`) and the ``field`` (the ``casadi.Function``
    proved about)."""

    energy: torch.nn.Module
    report: SublevelReport
    system: str
    source: str
    lo: list[float]
    hi: list[float]
    timings: dict[str, float]
    options: dict[str, Any]
    samples: dict[str, Any]
    field: Any

    @property
    def certified(self) -> bool:
        return bool(self.report.certified)

    @property
    def area(self) -> dict[str, float] | None:
        """The volume (area in 2-D) of the certified set: estimate, proved lower and upper."""
        return self.report.volume

    def energy_sha256(self) -> str | None:
        return model_sha256(self.energy)

    def save(self, folder: str | Path, overwrite: bool = False) -> Path:
        """Write the folder (module docstring); an existing ``fit.json`` there is refused
        unless ``overwrite``. Returns the folder."""
        out = Path(folder)
        if (out / "fit.json").exists() and not overwrite:
            raise InvalidInputError(f"{out} already holds a fit (fit.json); pass overwrite=True or another folder")
        with atomic_path(out / "energy.pt") as tmp:
            torch.save(self.energy.to_file_dict(), tmp)  # type: ignore[operator]
        serial = self.field.serialize()
        write_text(out / "field.casadi", serial)
        self.report.save_json(out / "sublevel.json")
        summary = {
            "format": FORMAT,
            "system": self.system,
            "source": self.source,
            "energy": getattr(self.energy, "family", type(self.energy).__name__),
            "lo": self.lo,
            "hi": self.hi,
            "energy_sha256": self.energy_sha256(),
            "field_sha256": hashlib.sha256(serial.encode("utf-8")).hexdigest(),
            "report_sha256": self.report.model_sha256,
            "certified": self.certified,
            "c": self.report.c if self.certified else None,
            "area": self.area,
            "timings": self.timings,
            "options": self.options,
            "samples": self.samples,
        }
        write_json(out / "fit.json", summary, indent=1)
        return out

    @classmethod
    def load(cls, folder: str | Path) -> GivenFit:
        """Read a folder written by :meth:`save`, the report's binding checked.

        Raises:
            ModelFileError: a file missing or not what it should be.
            StaleReportError: the report is not about the energy and the field in the folder.
        """
        path = Path(folder)
        summary = read_json_file(path / "fit.json", "fit summary", "re-run fit_certificate")
        if not isinstance(summary, dict) or summary.get("format") != FORMAT:
            raise ModelFileError(f"{path / 'fit.json'} is not a lyapcert given-system fit (expected format {FORMAT!r})")
        energy = read_energy(path / "energy.pt")
        try:
            serial = (path / "field.casadi").read_text(encoding="utf-8")
            field = ca.Function.deserialize(serial)
        except (OSError, RuntimeError, UnicodeDecodeError) as exc:
            raise ModelFileError(
                f"cannot read the field {path / 'field.casadi'}: {exc}; re-run fit_certificate"
            ) from None
        setattr(field, SOURCE_HASH_ATTRIBUTE, (hashlib.sha256(serial.encode("utf-8")).hexdigest(), FIELD_WHAT))
        report = SublevelReport.load(path / "sublevel.json")
        check_binding(
            report.model_sha256,
            binding(energy_stand_in(energy), field)["model_sha256"],
            path / "sublevel.json",
            "fit_certificate(...).save(folder, overwrite=True)",
        )
        keys = ("system", "source", "lo", "hi", "timings", "options", "samples")
        return cls(energy=energy, report=report, field=field, **{k: summary.get(k) for k in keys})  # type: ignore[arg-type]


def energy_stand_in(energy: torch.nn.Module) -> Any:
    """What the verifier was given, for its hash: a family energy itself, the plain network as
    the hash its converted function was tagged with (:func:`~lyapcert.given.fit.verifier_energy`)."""
    if isinstance(energy, PlainNetwork):
        return types.SimpleNamespace(**{SOURCE_HASH_ATTRIBUTE: (model_sha256(energy), NETWORK_WHAT)})
    return energy


def read_energy(path: Path) -> torch.nn.Module:
    """The energy of ``energy.pt``: a registered family or the plain network (weights only)."""
    if not path.is_file():
        raise ModelFileError(f"no energy file {path}; re-run fit_certificate")
    obj = read_weights_only(path, "energy")
    if not isinstance(obj, dict):
        raise ModelFileError(f"{path} is not a lyapcert energy file: it holds a {type(obj).__name__}")
    if obj.get("format") != NETWORK_FORMAT:
        return registry.from_file_dict(obj, path)
    dim, hidden, sd = obj.get("dim"), obj.get("hidden"), obj.get("state_dict")
    if not (
        isinstance(dim, int) and dim >= 1 and isinstance(hidden, list) and hidden and isinstance(sd, dict)
    ) or not all(isinstance(h, int) and h >= 1 for h in hidden):
        raise ModelFileError(f"{path} is not a consistent lyapcert network file (dim {dim!r}, hidden {hidden!r})")
    check_weights(sd, "state_dict", path, "energy")
    net = PlainNetwork(dim, hidden, dtype=torch.float64)
    diff = state_dict_diff(net.state_dict(), sd)
    if diff:
        raise ModelFileError(f"weights in {path} do not fit a network of hidden widths {hidden}: {diff}")
    net.load_state_dict(sd)
    return net.eval()


def summary_json(fit: GivenFit) -> str:
    """One line of JSON: the system, the energy, the verdict, the level, the area, the seconds."""
    return json.dumps(
        {
            "system": fit.system,
            "energy": getattr(fit.energy, "family", "?"),
            "certified": fit.certified,
            "c": fit.report.c if fit.certified else None,
            "area": fit.area,
            "seconds": fit.timings,
        }
    )
