"""One cell of a sweep: train, measure, audit and optionally certify one (energy, shape, seed).

A cell trains with :func:`~lyapcert.fit.fit_model`, rolls out from every demonstration start
and measures SEA (2-D only), DTW, final distance, convergence, reach-time ratio, V_rmse, E1/E2
(:mod:`lyapcert.analysis.alignment`) and the share of radial-contradiction witness pairs the
energy resolves; it then runs a small falsification audit
(:func:`lyapcert.verify.falsify.audit.audit`) and, when asked, the interval proof
(:func:`lyapcert.verify.boxproof.proof.certify`). Its result is one row of :data:`COLUMNS` and
a dict of per-demonstration details.

:func:`run_cell` is a top-level function of a plain dict returning a plain dict, so any
:class:`concurrent.futures.Executor` can run it.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
import time
import traceback
from collections.abc import Iterator
from typing import Any

import numpy as np
import torch

from ..analysis import demo_contradictions, dtw_distance, energy_alignment, final_distance, resolves, swept_error_area
from ..data import Demonstrations
from ..errors import MissingCapabilityError
from ..fit import FittedModel, RolloutSettings, TrainSettings, check_fit_method, fit_model
from ..verify import audit, certify, certify_global
from ..verify.falsify.conditions import CONDITIONS
from .shapes import load_shape

#: Columns of a cell's row (and of ``cells.csv`` / ``cells.json``), in order.
COLUMNS: tuple[str, ...] = (
    "energy",
    "shape",
    "seed",
    "fit",
    "epochs",
    "status",
    "error",
    "dim",
    "n_demos",
    "sea_mean",
    "sea_median",
    "v_rmse",
    "v_rmse_coord",
    "v_rmse_rel",
    "dtw_mean",
    "final_distance_max",
    "all_converged",
    "n_converged",
    "train_loss",
    "adam_epochs",
    "polish_iterations",
    "reach_time_ratio_max",
    "e1",
    "e2",
    "radial_witnesses",
    "radial_resolved_share",
    "audit_verdict",
    "audit_found",
    *(f"audit_{c}" for c in CONDITIONS),
    "cert_verdict",
    "cert_proved",
    "cert_boxes",
    "global_verdict",
    "train_s",
    "eval_s",
    "audit_s",
    "cert_s",
    "global_s",
    "total_s",
)

#: Columns that hold floats (NaN when not computed).
FLOAT_COLUMNS: tuple[str, ...] = (
    "sea_mean",
    "sea_median",
    "v_rmse",
    "v_rmse_coord",
    "v_rmse_rel",
    "dtw_mean",
    "final_distance_max",
    "reach_time_ratio_max",
    "e1",
    "e2",
    "radial_resolved_share",
    "train_loss",
    "cert_proved",
    "train_s",
    "eval_s",
    "audit_s",
    "cert_s",
    "global_s",
    "total_s",
)

#: Columns that hold integers (or ``None`` when not computed).
INT_COLUMNS: tuple[str, ...] = (
    "seed",
    "epochs",
    "dim",
    "n_demos",
    "n_converged",
    "adam_epochs",
    "polish_iterations",
    "radial_witnesses",
    "cert_boxes",
    *(f"audit_{c}" for c in CONDITIONS),
)

#: Columns that hold booleans (or ``None``), and those that hold text (or ``None``).
BOOL_COLUMNS: tuple[str, ...] = ("all_converged", "audit_found")
STR_COLUMNS: tuple[str, ...] = (
    "energy",
    "shape",
    "fit",
    "status",
    "error",
    "audit_verdict",
    "cert_verdict",
    "global_verdict",
)

#: ``status`` values: the cell ran; it raised (``error`` says what); its (energy, fit) pair is not supported.
STATUSES: tuple[str, ...] = ("ok", "error", "skipped")

#: ``cert_verdict`` values: every box proved; a counterexample found; budget spent first.
CERT_VERDICTS: tuple[str, ...] = ("certified", "refuted", "undecided")

#: Settings that do not change a cell's result, and so may differ between the runs of one sweep.
RESULT_NEUTRAL_SETTINGS: tuple[str, ...] = ("threads",)

#: How :func:`settings_diff` shows a setting one side does not record (an older sweep.json).
NOT_RECORDED = "(not recorded)"


@dataclasses.dataclass
class SweepSettings:
    """Everything a cell needs besides (energy, shape, seed). Plain data: it travels in a dict."""

    fit: str = "joint"
    epochs: int | None = None  # None: the trainer's default (600 converged, 1000 adam)
    lr: float = 0.01
    trainer: str = "converged"
    polish_iterations: int = 150
    restarts: int = 1
    energy_iterations: int = 500
    downsample: int = 5
    curated_downsample: int = 1
    hidden: list[int] = dataclasses.field(default_factory=lambda: [200, 200])
    energy_options: dict[str, dict[str, Any]] = dataclasses.field(default_factory=dict)  # per energy name
    horizon_factor: float = 20.0
    audit: bool = True
    audit_budget: int = 20_000
    audit_top_k: int = 3
    audit_random_starts: int = 3
    audit_max_iter: int = 50
    certify: bool = False
    certify_global: bool = False  # also prove global asymptotic stability (certify_global)
    certify_time_limit: float = 30.0
    certify_max_boxes: int = 200_000
    threads: int | None = None  # torch threads inside the cell (None: leave as is)

    @classmethod
    def small(cls, **overrides: Any) -> SweepSettings:
        """CI-sized settings: 30 epochs, o = [32, 32], downsample 20, a tiny audit."""
        base: dict[str, Any] = dict(
            epochs=30,
            polish_iterations=10,
            downsample=20,
            curated_downsample=4,
            hidden=[32, 32],
            energy_iterations=30,
            horizon_factor=1.5,
            audit_budget=400,
            audit_top_k=1,
            audit_random_starts=1,
            audit_max_iter=20,
        )
        base.update(overrides)
        return cls(**base)

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def settings_diff(recorded: dict[str, Any], wanted: dict[str, Any]) -> list[tuple[str, Any, Any]]:
    """``[(name, recorded value, wanted value)]`` for every setting, but the
    :data:`RESULT_NEUTRAL_SETTINGS`, on which two settings dicts (:meth:`SweepSettings.as_dict`)
    differ; a setting one of them lacks shows as :data:`NOT_RECORDED` (never assumed to be a
    default that may have changed since)."""

    def norm(v: Any) -> Any:
        if isinstance(v, tuple):
            return [norm(x) for x in v]
        if isinstance(v, list):
            return [norm(x) for x in v]
        if isinstance(v, dict):
            return {str(k): norm(x) for k, x in v.items()}
        return v

    diffs = []
    for name in dict.fromkeys([*recorded, *wanted]):
        if name in RESULT_NEUTRAL_SETTINGS:
            continue
        a, b = norm(recorded.get(name, NOT_RECORDED)), norm(wanted.get(name, NOT_RECORDED))
        if a != b or type(a) is bool and type(b) is not bool or type(b) is bool and type(a) is not bool:
            diffs.append((name, a, b))
    return diffs


def row_settings_diff(row: dict[str, Any], wanted: dict[str, Any]) -> list[tuple[str, Any, Any]]:
    """For a cell file that does not record its settings (written before they were), what its
    row shows of them against ``wanted``: the fit method, and the epochs when ``wanted`` fixes
    them and the cell ran."""
    diffs = []
    if row.get("fit") != wanted.get("fit"):
        diffs.append(("fit", row.get("fit"), wanted.get("fit")))
    if wanted.get("epochs") is not None and row.get("status") == "ok" and row.get("epochs") != wanted["epochs"]:
        diffs.append(("epochs", row.get("epochs"), wanted["epochs"]))
    return diffs


def empty_row(spec: dict[str, Any]) -> dict[str, Any]:
    """The row of cell ``spec`` before it runs: its key, ``status = "ok"``, NaN floats and
    ``None`` elsewhere."""
    s = spec["settings"]
    row: dict[str, Any] = {c: None for c in COLUMNS}
    row.update(
        energy=spec["energy"],
        shape=spec["shape"],
        seed=int(spec["seed"]),
        fit=s["fit"],
        epochs=None if s["epochs"] is None else int(s["epochs"]),
        status="ok",
        error="",
    )
    for c in FLOAT_COLUMNS:
        row[c] = math.nan
    return row


def run_cell(spec: dict[str, Any]) -> dict[str, Any]:
    """Run one cell. ``spec = {"energy", "shape", "seed", "settings": SweepSettings.as_dict()}``.

    Returns ``{"row": {column: value}, "details": {per-demo lists, traceback}}``; never raises
    for an error inside the cell (the row then has ``status = "error"``).
    """
    start = time.perf_counter()
    row = empty_row(spec)
    details: dict[str, Any] = {"host": os.uname().nodename, "pid": os.getpid()}
    try:
        with _torch_threads(spec["settings"]["threads"]):
            _evaluate_cell(spec, row, details)
    except Exception as exc:  # noqa: BLE001 -- a failing cell is recorded, the sweep goes on
        row["status"] = "error"
        row["error"] = f"{type(exc).__name__}: {exc}"
        details["traceback"] = traceback.format_exc()
    row["total_s"] = time.perf_counter() - start
    return {"row": row, "details": details}


@contextlib.contextmanager
def _torch_threads(threads: int | None) -> Iterator[None]:
    """Run the block with ``threads`` torch threads (``None`` or 0: as they are)."""
    previous = torch.get_num_threads() if threads else None
    try:
        if threads:
            torch.set_num_threads(int(threads))
        yield
    finally:
        if previous is not None:
            torch.set_num_threads(previous)


def _evaluate_cell(spec: dict[str, Any], row: dict[str, Any], details: dict[str, Any]) -> None:
    s = spec["settings"]
    if not _fit_supported(spec["energy"], s["fit"], row):
        return
    demos = load_shape(spec["shape"], s["downsample"], s["curated_downsample"])
    row["dim"], row["n_demos"] = demos.dim, demos.n_demos
    run, train_s = _train(demos, spec)
    _measure(run, demos, row, details)
    row["train_s"] = train_s
    if s["audit"]:
        _audit(run, demos, int(spec["seed"]), s, row)
    if s["certify"]:
        _certify(run, demos, int(spec["seed"]), s, row, details)
    if s.get("certify_global"):
        _certify_global(run, int(spec["seed"]), s, row, details)


def _fit_supported(energy: str, fit: str, row: dict[str, Any]) -> bool:
    """Whether ``energy`` can be learned with ``fit``; if not, the row is marked skipped.

    Raises:
        UnknownNameError: an unknown energy family or fit method.
    """
    try:
        check_fit_method(energy, fit)
    except MissingCapabilityError as exc:
        row["status"] = "skipped"
        row["error"] = str(exc)
        return False
    return True


def _train(demos: Demonstrations, spec: dict[str, Any]) -> tuple[FittedModel, float]:
    """The fitted model and the seconds spent fitting (the energy-first step included)."""
    s, energy = spec["settings"], spec["energy"]
    t0 = time.perf_counter()
    run = fit_model(
        demos,
        energy,
        fit=s["fit"],
        energy_options=dict(s["energy_options"].get(energy, {})),
        field_options={"hidden": list(s["hidden"])},
        epochs=None if s["epochs"] is None else int(s["epochs"]),
        lr=float(s["lr"]),
        energy_iterations=int(s["energy_iterations"]),
        trainer=s.get("trainer", "adam"),
        train_settings=TrainSettings(
            polish_iterations=int(s.get("polish_iterations", 150)), restarts=int(s.get("restarts", 1))
        ),
        seed=int(spec["seed"]),
        progress=False,
        rollout_settings=RolloutSettings(horizon_factor=float(s["horizon_factor"])),
    )
    train_s = run.fit.seconds if run.fit is not None else time.perf_counter() - t0
    train_s += float(run.info.get("energy_fit_seconds", 0.0) or 0.0)
    return run, float(train_s)


def _float_or_nan(x: Any) -> float:
    try:
        return float(x)
    except (TypeError, ValueError):
        return math.nan


def _measure(run: FittedModel, demos: Demonstrations, row: dict[str, Any], details: dict[str, Any]) -> None:
    """The reproduction metrics of the row (in data units) and the per-demonstration details;
    ``eval_s`` includes the rollouts' time."""
    t0 = time.perf_counter()
    paths = [demos.from_scaled(p) for p in run.rollouts.paths]
    sea = [swept_error_area(r, d) for r, d in zip(paths, demos.positions)] if demos.dim == 2 else []
    dtw = [dtw_distance(r, d) for r, d in zip(paths, demos.positions)]
    fd = [final_distance(r, demos.target) for r in paths]
    X, Xdot = demos.stacked(scaled=True)
    al = energy_alignment(run.model.energy, X, Xdot)
    witnesses = [w for r in demo_contradictions(demos).results for w in r.witnesses]
    res = resolves(run.model.energy, witnesses, scale=demos.scale) if witnesses else np.zeros(0, bool)
    eval_s = time.perf_counter() - t0 + float(run.info.get("evaluate_seconds", 0.0))

    conv = np.asarray(run.rollouts.converged, dtype=bool)
    conv_rec = run.fit.convergence if run.fit is not None else None
    speed = np.sqrt(np.mean(np.sum(demos.velocity_from_scaled(Xdot) ** 2, axis=1)))
    row.update(
        sea_mean=float(np.mean(sea)) if sea else math.nan,
        sea_median=float(np.median(sea)) if sea else math.nan,
        v_rmse=float(run.v_rmse),
        v_rmse_coord=float(run.v_rmse) / math.sqrt(demos.dim),
        v_rmse_rel=float(run.v_rmse) / float(speed),
        train_loss=float(run.fit.best_loss) if run.fit is not None else math.nan,
        adam_epochs=int(conv_rec["adam"]["epochs"]) if conv_rec else int(run.info.get("epochs", 0)),
        polish_iterations=int(conv_rec["polish"]["iterations"]) if conv_rec else 0,
        epochs=int(run.info.get("epochs", 0)),
        dtw_mean=float(np.mean(dtw)),
        final_distance_max=float(np.max(fd)),
        all_converged=bool(conv.all()),
        n_converged=int(conv.sum()),
        reach_time_ratio_max=float(np.max(run.reach_time_ratio)) if conv.all() else math.nan,
        e1=_float_or_nan(al.e1),
        e2=_float_or_nan(al.e2),
        radial_witnesses=len(witnesses),
        radial_resolved_share=float(np.mean(res)) if len(witnesses) else math.nan,
        eval_s=float(eval_s),
    )
    details.update(
        sea=[float(v) for v in sea],
        dtw=[float(v) for v in dtw],
        final_distance=[float(v) for v in fd],
        converged=conv.tolist(),
        final_loss=run.fit.final_loss if run.fit else None,
        convergence=conv_rec,
    )


def _audit(run: FittedModel, demos: Demonstrations, seed: int, s: dict[str, Any], row: dict[str, Any]) -> None:
    """The audit columns: verdict, whether anything was found, counterexamples per condition
    (``None`` for a condition the audit did not search)."""
    t0 = time.perf_counter()
    rep = audit(
        run.model.energy,
        run.model,
        domain=demos,
        budget=int(s["audit_budget"]),
        top_k=int(s["audit_top_k"]),
        random_starts=int(s["audit_random_starts"]),
        max_iter=int(s["audit_max_iter"]),
        seed=seed,
    )
    row["audit_s"] = time.perf_counter() - t0
    row["audit_verdict"] = rep.verdict
    row["audit_found"] = rep.found
    for c in CONDITIONS:
        row[f"audit_{c}"] = int(rep.results[c].n_counterexamples) if c in rep.results else None


def _certify(
    run: FittedModel, demos: Demonstrations, seed: int, s: dict[str, Any], row: dict[str, Any], details: dict[str, Any]
) -> None:
    """The certificate columns: one of :data:`CERT_VERDICTS`, the proved volume fraction of the
    decrease condition, the boxes evaluated; the certificate's text goes into the details."""
    t0 = time.perf_counter()
    cert = certify(
        run.model.energy,
        run.model,
        domain=demos,
        time_limit=float(s["certify_time_limit"]),
        max_boxes=int(s["certify_max_boxes"]),
        seed=seed,
        keep_leaves=False,
        global_route=False,  # the engine's verdict; the global proof has columns of its own
    )
    row["cert_s"] = time.perf_counter() - t0
    certified, refuted, undecided = CERT_VERDICTS
    row["cert_verdict"] = certified if cert.certified else (refuted if cert.n_counterexamples else undecided)
    row["cert_proved"] = float(cert.proved_fraction.get("decrease", cert.proved_fraction["positivity"]))
    row["cert_boxes"] = int(cert.boxes["evaluated"])
    details["certificate"] = cert.to_text()


def _certify_global(
    run: FittedModel, seed: int, s: dict[str, Any], row: dict[str, Any], details: dict[str, Any]
) -> None:
    """``global_verdict``: ``proved``, ``refuted`` or ``open`` (the worst obligation), its seconds."""
    t0 = time.perf_counter()
    cert = certify_global(run.model, time_limit=float(s["certify_time_limit"]), seed=seed)
    row["global_s"] = time.perf_counter() - t0
    statuses = [o.status for o in cert.obligations]
    row["global_verdict"] = "proved" if cert.proved else ("refuted" if "refuted" in statuses else "open")
    details["global_certificate"] = cert.to_text()
