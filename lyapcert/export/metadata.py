"""What an exported artefact says about itself: the model, its units, its range, its verdicts.

Every export (:mod:`lyapcert.export`) carries one JSON object, :func:`export_metadata`:

* ``energy`` (family and options), ``field`` (the options of Eq. 5), ``dim``;
* ``target`` and ``scale`` of the run's scaled coordinates ``x_s = (x - target) / scale``,
  and ``units``, the convention of the exported quantities (:data:`UNITS`);
* ``valid_input``: where the export computes what the model computes. The energies switch to
  a scaled "far form" beyond ``max_i |x_s,i| > far_threshold`` (:mod:`lyapcert.energies.far`);
  the exports hold the ordinary formulas only, so they are valid for
  ``max_i |x_i - target_i| <= far_threshold * scale`` (the C entry point refuses other points);
* ``weights_sha256``: :func:`weights_sha256`, the same for the same weights whatever the file;
* ``verdicts``: the run's ``audit.json``, ``certificate.json`` and ``global_certificate.json``
  (``lyapcert audit RUN [--certify [--global]]``), summarised, or ``null`` when not run. A
  report older than ``model.pt`` is flagged ``older_than_model``: it may be about an earlier model.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ..dynamics import StableDynamics
from ..errors import ModelFileError
from ..verify.audit_report import VERDICT_FOUND, AuditReport
from ..verify.certificate_report import CertificateReport
from ..verify.certify_global import GlobalCertificate

FORMAT = "lyapcert-export/1"
#: The exported quantities and their units.
UNITS = {
    "x": "state, in the data's units",
    "f": "f(x) = scale * f_s((x - target) / scale): velocity, data units per second",
    "V": "V(x) = V_s((x - target) / scale): dimensionless, 0 at the target",
    "gradV": "gradV(x) = gradV_s((x - target) / scale) / scale: per data unit",
    "Vdot": "Vdot(x) = gradV(x) . f(x) = gradV_s . f_s: per second (time is not rescaled)",
}
#: How :func:`weights_sha256` is computed, written into every export.
WEIGHTS_HASH_RECIPE = (
    "sha256 over the model's state_dict (energy.* and net.*) in sorted key order; per entry: "
    "the key in UTF-8, a NUL byte, the shape as comma-separated integers, a NUL byte, then the "
    "values as little-endian float64 in row-major (C) order"
)
#: Verification report -> (key in the metadata, its class).
REPORTS = {"audit": AuditReport, "certify": CertificateReport, "global": GlobalCertificate}


def weights_sha256(model: torch.nn.Module) -> str:
    """The hex sha256 of ``model``'s weights in canonical order (:data:`WEIGHTS_HASH_RECIPE`)."""
    digest = hashlib.sha256()
    state = model.state_dict()
    for key in sorted(state):
        values = state[key].detach().cpu().to(torch.float64).contiguous().numpy()
        digest.update(key.encode("utf-8") + b"\0")
        digest.update(",".join(str(s) for s in values.shape).encode("ascii") + b"\0")
        digest.update(values.astype("<f8", copy=False).tobytes(order="C"))
    return digest.hexdigest()


def data_scaling(info: dict[str, Any], dim: int) -> tuple[np.ndarray, float, bool]:
    """``(target, scale, recorded)`` of a run: the run's ``target`` and ``scale``, or the
    identity (``0``, ``1``, ``recorded=False``) when the run saved neither.

    Raises:
        ModelFileError: a saved ``scale`` that is not a finite number > 0, or a ``target`` that
            is not ``dim`` finite numbers.
    """
    has_target, has_scale = info.get("target") is not None, info.get("scale") is not None
    if not (has_target or has_scale):
        return np.zeros(dim), 1.0, False
    try:
        scale = float(info.get("scale", 1.0))
        target = np.asarray(info.get("target", np.zeros(dim)), dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ModelFileError(f"the run's scale and target must be numbers; got scale={info.get('scale')!r}, "
                             f"target={info.get('target')!r}") from None
    if not (math.isfinite(scale) and scale > 0):
        raise ModelFileError(f"the run's scale must be a finite number > 0, got {info.get('scale')!r}")
    if target.size != dim or not np.all(np.isfinite(target)):
        raise ModelFileError(f"the run's target must be {dim} finite numbers for a {dim}-D model, got {info.get('target')!r}")
    return target, scale, True


def valid_input(model: StableDynamics, target: np.ndarray, scale: float) -> dict[str, Any]:
    """The inputs on which an export equals the model: the energy's ordinary-formula box."""
    threshold = float(model.energy.far_threshold)
    radius = threshold * scale
    return {
        "rule": "max_i |x_i - target_i| <= max_abs_offset (data units)",
        "far_threshold_scaled": threshold,
        "max_abs_offset": radius,
        "lo": (target - radius).tolist(),
        "hi": (target + radius).tolist(),
        "beyond": "the model evaluates V by its scaled far form there; the exports hold the ordinary formulas "
                  "only (the C entry point returns 1 and writes nothing)",
    }


def _box_in_data_units(d: dict[str, Any], target: np.ndarray, scale: float) -> dict[str, Any]:
    """The report's box (model coordinates) and ``r_min`` in the data's units."""
    out: dict[str, Any] = {}
    if "lo" in d and "hi" in d:
        lo, hi = np.asarray(d["lo"], dtype=float), np.asarray(d["hi"], dtype=float)
        out["box_data_units"] = {"lo": (target + scale * lo).tolist(), "hi": (target + scale * hi).tolist()}
    if isinstance(d.get("r_min"), (int, float)):
        out["r_min_data_units"] = float(d["r_min"]) * scale
    return out


def _report_summary(key: str, path: Path, d: dict[str, Any], model_mtime: float | None) -> dict[str, Any]:
    """The verdict of one report and the few numbers that qualify it."""
    summary: dict[str, Any] = {"file": path.name, "verdict": d.get("verdict")}
    if key == "audit":
        summary["counterexamples_found"] = d.get("verdict") == VERDICT_FOUND
    elif key == "certify":
        summary["certified"] = bool(d.get("certified"))
        summary["n_counterexamples"] = d.get("n_counterexamples")
    else:
        summary["proved"] = bool(d.get("proved"))
    summary["older_than_model"] = model_mtime is not None and path.stat().st_mtime < model_mtime
    return summary


def run_verdicts(run_dir: Path | None, dim: int, target: np.ndarray, scale: float) -> dict[str, Any]:
    """The summaries of the run's verification reports (``None`` for a report not written).

    Raises:
        ModelFileError: a report file that is not JSON, is not the lyapcert report its name
            says, or is about a model of another dimension.
    """
    verdicts: dict[str, Any] = {key: None for key in REPORTS}
    if run_dir is None or not run_dir.is_dir():
        return verdicts
    model_file = run_dir / "model.pt"
    model_mtime = model_file.stat().st_mtime if model_file.is_file() else None
    for key, cls in REPORTS.items():
        path = run_dir / f"{cls.FILE_STEM}.json"
        if not path.is_file():
            continue
        try:
            d = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, ValueError) as exc:
            raise ModelFileError(f"{path} is not readable JSON ({' '.join(str(exc).split())}); "
                                 f"re-run lyapcert audit or remove it") from None
        if not isinstance(d, dict) or d.get("format") != cls.FORMAT:
            got = d.get("format") if isinstance(d, dict) else type(d).__name__
            raise ModelFileError(f"{path} is not a lyapcert report (expected format {cls.FORMAT!r}, got {got!r})")
        if d.get("dim") != dim:
            raise ModelFileError(f"{path} is about a {d.get('dim')}-D model, but the run's model is {dim}-D; "
                                 f"re-run lyapcert audit or remove it")
        verdicts[key] = {**_report_summary(key, path, d, model_mtime), **_box_in_data_units(d, target, scale)}
    return verdicts


def lyapcert_version() -> str:
    """The installed lyapcert's version (``"unknown"`` when run from a tree that is not installed)."""
    try:
        return importlib.metadata.version("lyapcert")
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def export_metadata(model: StableDynamics, info: dict[str, Any], *, name: str, export_format: str,
                    run_dir: Path | None = None) -> dict[str, Any]:
    """The metadata every export carries (see the module docstring)."""
    import casadi

    target, scale, recorded = data_scaling(info, model.dim)
    return {
        "format": FORMAT,
        "name": name,
        "export_format": export_format,
        "energy": {"family": model.energy.family, "options": model.energy.config},
        "field": dict(model.config),
        "dim": model.dim,
        "target": target.tolist(),
        "scale": scale,
        "scaling_recorded": recorded,
        "units": dict(UNITS),
        "valid_input": valid_input(model, target, scale),
        "data": info.get("data"),
        "weights_sha256": weights_sha256(model),
        "weights_sha256_recipe": WEIGHTS_HASH_RECIPE,
        "verdicts": run_verdicts(run_dir, model.dim, target, scale),
        "source": {"run": None if run_dir is None else str(run_dir)},
        "versions": {"lyapcert": lyapcert_version(), "torch": torch.__version__, "casadi": casadi.__version__},
    }


def summary_lines(meta: dict[str, Any]) -> list[str]:
    """A few human lines about ``meta``: model, scaling, range, hash, verdicts."""
    energy = meta["energy"]
    lines = [
        f"model: energy {energy['family']} {json.dumps(energy['options'], sort_keys=True)}, dimension {meta['dim']}, "
        f"field hidden {meta['field'].get('hidden')}",
        f"data units: target {meta['target']}, scale {meta['scale']!r}"
        + ("" if meta["scaling_recorded"] else " (the run records no scaling: model coordinates)"),
        f"valid input: max_i |x_i - target_i| <= {meta['valid_input']['max_abs_offset']:.6g}",
        f"weights sha256: {meta['weights_sha256']}",
    ]
    for key, v in meta["verdicts"].items():
        if v is None:
            lines.append(f"{key}: not run")
        else:
            lines.append(f"{key}: {v['verdict']}" + (" (report older than model.pt)" if v["older_than_model"] else ""))
    return lines
