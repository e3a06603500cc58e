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
  ``model_sha256``: :func:`lyapcert.fingerprint.model_sha256` (weights and configuration), the
  hash every verification report records of the model it verified;
* ``verdicts``: the run's ``audit.json``, ``certificate.json`` and ``global_certificate.json``
  (``lyapcert audit RUN [--certify [--global]]``), summarised, or ``null`` when not run. Each
  is bound to the model by its ``model_sha256``, never by file times (``git checkout``,
  ``cp -r`` and unzip reorder those): ``binding`` is ``"bound"`` when the report is about this
  model's weights, ``"stale"`` (with ``"stale": true``) when it is about other weights, and
  ``"unbound"`` for a report that records no hash (written before lyapcert recorded it). Only a
  bound report carries a verdict: for the others ``verdict`` is ``null``, ``certified`` /
  ``proved`` are false, and the report's own words are kept as ``report_verdict``.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import json
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ..dynamics import StableDynamics
from ..errors import ModelFileError
from ..fingerprint import model_sha256, short
from ..run import RunInfo
from ..verify.boxproof.report import CertificateReport
from ..verify.core.report_base import Report, read_json_file
from ..verify.falsify.report import VERDICT_FOUND, AuditReport
from ..verify.globally.proof import GlobalCertificate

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
REPORTS: dict[str, type[Report]] = {"audit": AuditReport, "certify": CertificateReport, "global": GlobalCertificate}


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
    identity (``0``, ``1``, ``recorded=False``) when the run saved neither; read by
    :class:`lyapcert.RunInfo`, the rule every reader of a run follows.

    Raises:
        ModelFileError: (a :class:`~lyapcert.run.RunFileError`) a saved ``scale`` that is not
            one finite number > 0, or a ``target`` that is not ``dim`` finite numbers.
    """
    frame = RunInfo.from_dict({k: info[k] for k in ("scale", "target") if k in info}, dim, "the run")
    return frame.target_array, frame.scale, frame.recorded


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


def _report_summary(key: str, path: Path, d: dict[str, Any], model_hash: str | None) -> dict[str, Any]:
    """The verdict of one report, if it is about the model hashed ``model_hash``, and the few
    numbers that qualify it (module docstring)."""
    reported = d.get("model_sha256")
    binding = "unbound" if not isinstance(reported, str) else ("bound" if reported == model_hash else "stale")
    bound = binding == "bound"
    summary: dict[str, Any] = {
        "file": path.name,
        "binding": binding,
        "stale": binding == "stale",
        "report_model_sha256": reported if isinstance(reported, str) else None,
        "verdict": d.get("verdict") if bound else None,
        "report_verdict": d.get("verdict"),
    }
    if key == "audit":
        summary["counterexamples_found"] = d.get("verdict") == VERDICT_FOUND if bound else None
    elif key == "certify":
        summary["certified"] = bound and bool(d.get("certified"))
        summary["n_counterexamples"] = d.get("n_counterexamples") if bound else None
    else:
        summary["proved"] = bound and bool(d.get("proved"))
    return summary


def verdict_text(summary: dict[str, Any] | None) -> str:
    """One report's summary in words: its verdict, or why it is not the model's."""
    if summary is None:
        return "not run"
    if summary["binding"] == "stale":
        return (
            f"stale report (about model {short(summary['report_model_sha256'])}, not this one; it said: "
            f"{summary['report_verdict']}); re-run lyapcert audit"
        )
    if summary["binding"] == "unbound":
        return "unbound report (it records no model hash, so it is no verdict on this model); re-run lyapcert audit"
    return str(summary["verdict"])


def run_verdicts(
    run_dir: Path | None, dim: int, target: np.ndarray, scale: float, model_hash: str | None = None
) -> dict[str, Any]:
    """The summaries of the run's verification reports (``None`` for a report not written),
    each bound to the model hashed ``model_hash`` (module docstring).

    Raises:
        ModelFileError: a report file that is empty, truncated or not JSON, is not the
            lyapcert report its name says, or is about a model of another dimension.
    """
    verdicts: dict[str, Any] = {key: None for key in REPORTS}
    if run_dir is None or not run_dir.is_dir():
        return verdicts
    for key, cls in REPORTS.items():
        path = run_dir / f"{cls.FILE_STEM}.json"
        if not path.is_file():
            continue
        d = read_json_file(path, "report", "re-run lyapcert audit or remove it")
        if not isinstance(d, dict) or d.get("format") != cls.FORMAT:
            got = d.get("format") if isinstance(d, dict) else type(d).__name__
            raise ModelFileError(f"{path} is not a lyapcert report (expected format {cls.FORMAT!r}, got {got!r})")
        if d.get("dim") != dim:
            raise ModelFileError(
                f"{path} is about a {d.get('dim')}-D model, but the run's model is {dim}-D; "
                f"re-run lyapcert audit or remove it"
            )
        verdicts[key] = {**_report_summary(key, path, d, model_hash), **_box_in_data_units(d, target, scale)}
    return verdicts


def lyapcert_version() -> str:
    """The installed lyapcert's version (``"unknown"`` when run from a tree that is not installed)."""
    try:
        return importlib.metadata.version("lyapcert")
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def export_metadata(
    model: StableDynamics, info: dict[str, Any], *, name: str, export_format: str, run_dir: Path | None = None
) -> dict[str, Any]:
    """The metadata every export carries (see the module docstring)."""
    import casadi

    target, scale, recorded = data_scaling(info, model.dim)
    model_hash = model_sha256(model)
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
        "model_sha256": model_hash,
        "verdicts": run_verdicts(run_dir, model.dim, target, scale, model_hash),
        "source": {"run": None if run_dir is None else str(run_dir)},
        "versions": {"lyapcert": lyapcert_version(), "torch": torch.__version__, "casadi": casadi.__version__},  # type: ignore[attr-defined]  # casadi's stubs omit it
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
        f"model sha256: {meta.get('model_sha256')} (weights and configuration; the reports' binding)",
    ]
    lines += [f"{key}: {verdict_text(v)}" for key, v in meta["verdicts"].items()]
    return lines
