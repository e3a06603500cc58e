"""``lyapcert bench``: a sweep over (energy, shape, seed) cells, resumable and parallel.

::

    lyapcert bench --energies ref,neum,wsaqf,qf,sos,icnn --shapes hardest6 --seeds 3 --out results/hardest6

Python::

    from lyapcert.bench.sweep import SweepSettings, run_sweep, summarise
    rows = run_sweep(["qf", "ref"], ["Line"], 1, "results/demo", settings=SweepSettings.small())
    print(summarise("results/demo"))

A *cell* is one (energy, shape, seed): train with :func:`~lyapcert.fit.pipeline.fit_model`,
roll out from every demonstration start, measure (SEA in 2-D, DTW, final distance,
convergence, V_rmse, E1/E2, share of radial-contradiction witness pairs resolved by the
energy), run a small falsification audit and record wall times. :func:`run_cell` does it for
one cell; it is a top-level function of a plain dict returning a plain dict, so any
:class:`concurrent.futures.Executor` can run it (a ``ProcessPoolExecutor``, or a Dask
``Client.get_executor()``).

Output directory layout (``out``):

* ``cells/<energy>__<shape>__<seed>.json`` -- one file per finished cell, written atomically
  as soon as the cell finishes (in the process that runs the sweep, so Dask workers need no
  shared file system). A rerun skips every cell whose file exists (``retry_errors=True``
  reruns the cells that failed);
* ``cells.csv`` / ``cells.json`` -- the tidy table, one row per cell (:data:`COLUMNS`);
* ``sweep.json`` -- the command and settings of the last run, and ``runs``: one record per
  run (command, start time, wall seconds, cells run and already done, errors, executor);
* ``summary.md`` -- :func:`summarise`: Table II (shapes x energies, SEA and V_rmse, mean (std)
  over seeds) and Table III (per energy, mean [min-max] over shapes).

A cell that raises is recorded with ``status = "error"`` and its message; the sweep goes on.
An (energy, fit) pair the energy does not support is recorded with ``status = "skipped"``.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import csv
import dataclasses
import json
import math
import os
import sys
import time
import traceback
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from ..cli.formatting import HelpFormatter
from ..errors import InvalidInputError, LyapcertError, UnknownNameError

#: The audit's conditions (kept literal so that the column list needs no casadi import).
AUDIT_CONDITIONS: tuple[str, ...] = (
    "positivity", "decrease", "critical_point", "guard", "equilibrium", "local_positivity", "growth", "finite",
)

#: Columns of ``cells.csv`` / ``cells.json``, in order.
COLUMNS: tuple[str, ...] = (
    "energy", "shape", "seed", "fit", "epochs", "status", "error",
    "dim", "n_demos",
    "sea_mean", "v_rmse", "dtw_mean", "final_distance_max", "all_converged", "n_converged",
    "reach_time_ratio_max", "e1", "e2", "radial_witnesses", "radial_resolved_share",
    "audit_verdict", "audit_found",
    *(f"audit_{c}" for c in AUDIT_CONDITIONS),
    "cert_verdict", "cert_proved", "cert_boxes",
    "train_s", "eval_s", "audit_s", "cert_s", "total_s",
)

#: Metric columns that hold floats (NaN when not computed).
FLOAT_COLUMNS: tuple[str, ...] = (
    "sea_mean", "v_rmse", "dtw_mean", "final_distance_max", "reach_time_ratio_max", "e1", "e2", "radial_resolved_share",
    "cert_proved", "train_s", "eval_s", "audit_s", "cert_s", "total_s",
)

#: ``cert_verdict`` values: every box proved; a counterexample found; budget spent first.
CERT_VERDICTS: tuple[str, ...] = ("certified", "refuted", "undecided")


# ----------------------------------------------------------------------------- shapes

def lasa_single() -> tuple[str, ...]:
    from ..data import LASA_NAMES

    return tuple(n for n in LASA_NAMES if not n.startswith("Multi_Models"))


def shape_groups() -> dict[str, tuple[str, ...]]:
    """The named shape groups of ``--shapes``."""
    from ..analysis.curated import SETS
    from ..data import LASA_HARDEST6, LASA_NAMES

    return {
        "hardest6": tuple(LASA_HARDEST6),
        "all26": lasa_single(),
        "multi": tuple(n for n in LASA_NAMES if n.startswith("Multi_Models")),
        "curated": tuple(SETS),
    }


def resolve_shapes(spec: str | Sequence[str]) -> list[str]:
    """Expand group names (``hardest6``, ``all26``, ``multi``, ``curated``) in a comma-separated
    string or a list; other names are kept as given (checked when the cell loads them), and
    duplicates are dropped keeping the first."""
    items = [s.strip() for s in spec.split(",")] if isinstance(spec, str) else [str(s).strip() for s in spec]
    groups = shape_groups()
    out: list[str] = []
    for item in items:
        if not item:
            continue
        for name in groups.get(item, (item,)):
            if name not in out:
                out.append(name)
    return out


def resolve_seeds(seeds: int | Iterable[int]) -> list[int]:
    """``3`` -> ``[0, 1, 2]``; a list is kept."""
    if isinstance(seeds, (int, np.integer)):
        return list(range(int(seeds)))
    return [int(s) for s in seeds]


def load_shape(name: str, downsample: int = 5, curated_downsample: int = 1):
    """Demonstrations of a LASA shape or a curated set (:mod:`lyapcert.analysis.curated`)."""
    from ..analysis.curated import SETS, curated
    from ..data import load_lasa

    if name in SETS:
        demos = curated(name)
        return demos.downsample(curated_downsample) if curated_downsample > 1 else demos
    return load_lasa(name, downsample=downsample)


# ----------------------------------------------------------------------------- settings

@dataclasses.dataclass
class SweepSettings:
    """Everything a cell needs besides (energy, shape, seed). Plain data: it travels in a dict."""

    fit: str = "joint"
    epochs: int = 1000
    lr: float = 0.01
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
    certify_time_limit: float = 30.0
    certify_max_boxes: int = 200_000
    threads: int | None = None  # torch threads inside the cell (None: leave as is)

    @classmethod
    def small(cls, **overrides: Any) -> "SweepSettings":
        """CI-sized settings: 30 epochs, o = [32, 32], downsample 20, a tiny audit."""
        base = dict(epochs=30, downsample=20, curated_downsample=4, hidden=[32, 32], energy_iterations=30,
                    horizon_factor=1.5, audit_budget=400, audit_top_k=1, audit_random_starts=1, audit_max_iter=20)
        base.update(overrides)
        return cls(**base)

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def cell_key(energy: str, shape: str, seed: int) -> str:
    return f"{energy}__{shape}__{int(seed)}"


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)


def cell_path(out: str | Path, energy: str, shape: str, seed: int) -> Path:
    return Path(out) / "cells" / f"{_safe(energy)}__{_safe(shape)}__{int(seed)}.json"


# ----------------------------------------------------------------------------- one cell

def _nan() -> float:
    return float("nan")


def _empty_row(spec: dict[str, Any]) -> dict[str, Any]:
    s = spec["settings"]
    row: dict[str, Any] = {c: None for c in COLUMNS}
    row.update(energy=spec["energy"], shape=spec["shape"], seed=int(spec["seed"]), fit=s["fit"], epochs=int(s["epochs"]),
               status="ok", error="")
    for c in FLOAT_COLUMNS:
        row[c] = _nan()
    return row


def _finite_or_nan(x: Any) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return _nan()
    return v


def _evaluate_cell(spec: dict[str, Any], row: dict[str, Any], details: dict[str, Any]) -> None:
    from ..analysis import demo_contradictions, dtw_distance, energy_alignment, final_distance, resolves, swept_error_area
    from ..energies import family, names
    from ..fit.pipeline import FIT_METHODS, RolloutSettings, fit_model

    s = spec["settings"]
    energy, shape, seed, fit = spec["energy"], spec["shape"], int(spec["seed"]), s["fit"]
    if energy not in names():
        raise UnknownNameError(f"unknown energy {energy!r}; expected one of {list(names())}")
    if fit not in FIT_METHODS:
        raise UnknownNameError(f"unknown fit method {fit!r}; expected one of {list(FIT_METHODS)}")
    supported = family(energy).fit_methods
    if fit not in supported:
        row["status"] = "skipped"
        row["error"] = f"energy {energy!r} cannot be learned with fit {fit!r}; it supports {list(supported)}"
        return

    demos = load_shape(shape, s["downsample"], s["curated_downsample"])
    row["dim"], row["n_demos"] = demos.dim, demos.n_demos

    t0 = time.perf_counter()
    run = fit_model(
        demos, energy, fit=fit,
        energy_options=dict(s["energy_options"].get(energy, {})),
        field_options={"hidden": list(s["hidden"])},
        epochs=int(s["epochs"]), lr=float(s["lr"]), energy_iterations=int(s["energy_iterations"]),
        seed=seed, progress=False, rollout_settings=RolloutSettings(horizon_factor=float(s["horizon_factor"])),
    )
    t1 = time.perf_counter()
    train_s = run.fit.seconds if run.fit is not None else t1 - t0
    train_s += float(run.info.get("energy_fit_seconds", 0.0) or 0.0)
    rollout_s = float(run.info.get("evaluate_seconds", 0.0))

    # ---------------------------------------------------------------- evaluation
    t2 = time.perf_counter()
    paths = [demos.from_scaled(p) for p in run.rollouts.paths]
    sea = [swept_error_area(r, d) for r, d in zip(paths, demos.positions)] if demos.dim == 2 else []
    dtw = [dtw_distance(r, d) for r, d in zip(paths, demos.positions)]
    fd = [final_distance(r, demos.target) for r in paths]
    X, Xdot = demos.stacked(scaled=True)
    al = energy_alignment(run.model.energy, X, Xdot)
    witnesses = [w for r in demo_contradictions(demos).results for w in r.witnesses]
    res = resolves(run.model.energy, witnesses, scale=demos.scale) if witnesses else np.zeros(0, bool)
    eval_s = time.perf_counter() - t2 + rollout_s

    conv = np.asarray(run.rollouts.converged, dtype=bool)
    row.update(
        sea_mean=float(np.mean(sea)) if sea else _nan(),
        v_rmse=float(run.v_rmse),
        dtw_mean=float(np.mean(dtw)),
        final_distance_max=float(np.max(fd)),
        all_converged=bool(conv.all()),
        n_converged=int(conv.sum()),
        reach_time_ratio_max=float(np.max(run.reach_time_ratio)) if conv.all() else _nan(),
        e1=_finite_or_nan(al.e1), e2=_finite_or_nan(al.e2),
        radial_witnesses=len(witnesses),
        radial_resolved_share=float(np.mean(res)) if len(witnesses) else _nan(),
        train_s=float(train_s), eval_s=float(eval_s),
    )
    details.update(sea=[float(v) for v in sea], dtw=[float(v) for v in dtw], final_distance=[float(v) for v in fd],
                   converged=conv.tolist(), final_loss=run.fit.final_loss if run.fit else None)

    # ---------------------------------------------------------------- audit
    if s["audit"]:
        from ..verify import audit

        t3 = time.perf_counter()
        rep = audit(run.model.energy, run.model, domain=demos, budget=int(s["audit_budget"]), top_k=int(s["audit_top_k"]),
                    random_starts=int(s["audit_random_starts"]), max_iter=int(s["audit_max_iter"]), seed=seed)
        row["audit_s"] = time.perf_counter() - t3
        row["audit_verdict"] = rep.verdict
        row["audit_found"] = bool(getattr(rep, "found", any(r.n_counterexamples for r in rep.results.values())))
        for c in AUDIT_CONDITIONS:
            row[f"audit_{c}"] = int(rep.results[c].n_counterexamples) if c in rep.results else None

    # ---------------------------------------------------------------- certify
    if s.get("certify"):
        from ..verify import certify

        t4 = time.perf_counter()
        cert = certify(run.model.energy, run.model, domain=demos, time_limit=float(s["certify_time_limit"]),
                       max_boxes=int(s["certify_max_boxes"]), seed=seed, keep_leaves=False)
        row["cert_s"] = time.perf_counter() - t4
        row["cert_verdict"] = "certified" if cert.certified else ("refuted" if cert.n_counterexamples else "undecided")
        row["cert_proved"] = float(cert.proved_fraction.get("decrease", cert.proved_fraction["positivity"]))
        row["cert_boxes"] = int(cert.boxes["evaluated"])
        details["certificate"] = cert.to_text()


def run_cell(spec: dict[str, Any]) -> dict[str, Any]:
    """Run one cell. ``spec = {"energy", "shape", "seed", "settings": SweepSettings.as_dict()}``.

    Returns ``{"row": {column: value}, "details": {per-demo lists, traceback}}``; never raises
    for an error inside the cell (the row then has ``status = "error"``).
    """
    start = time.perf_counter()
    row = _empty_row(spec)
    details: dict[str, Any] = {"host": os.uname().nodename, "pid": os.getpid()}
    threads = spec["settings"].get("threads")
    prev_threads = None
    try:
        import torch

        if threads:
            prev_threads = torch.get_num_threads()
            torch.set_num_threads(int(threads))
        _evaluate_cell(spec, row, details)
    except Exception as exc:  # noqa: BLE001 -- a failing cell is recorded, the sweep goes on
        row["status"] = "error"
        row["error"] = f"{type(exc).__name__}: {exc}"
        details["traceback"] = traceback.format_exc()
    finally:
        if prev_threads is not None:
            import torch

            torch.set_num_threads(prev_threads)
    row["total_s"] = time.perf_counter() - start
    return {"row": row, "details": details}


# ----------------------------------------------------------------------------- files

def _jsonable(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None if math.isnan(v) else ("inf" if v > 0 else "-inf")
    if isinstance(v, (np.floating,)):
        return _jsonable(float(v))
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, np.bool_):
        return bool(v)
    if isinstance(v, dict):
        return {k: _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    return v


def _from_json_row(row: dict[str, Any]) -> dict[str, Any]:
    out = {c: row.get(c) for c in COLUMNS}
    for c in FLOAT_COLUMNS:
        v = out[c]
        out[c] = _nan() if v is None else float(v)
    return out


def atomic_write_text(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "w") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    return path


def write_cell(out: str | Path, result: dict[str, Any]) -> Path:
    row = result["row"]
    path = cell_path(out, row["energy"], row["shape"], row["seed"])
    return atomic_write_text(path, json.dumps(_jsonable(result), indent=1))


def read_cell(path: str | Path) -> dict[str, Any]:
    data = json.loads(Path(path).read_text())
    return {"row": _from_json_row(data["row"]), "details": data.get("details", {})}


def load_rows(out: str | Path) -> list[dict[str, Any]]:
    """Every cell row found in ``out/cells``, sorted by (energy, shape, seed)."""
    rows = []
    for p in sorted((Path(out) / "cells").glob("*.json")):
        try:
            rows.append(read_cell(p)["row"])
        except (OSError, ValueError, KeyError):
            continue  # a foreign or damaged file: ignored (its cell is rerun)
    return sorted(rows, key=lambda r: (str(r["energy"]), str(r["shape"]), int(r["seed"])))


def load_result_dirs(dirs: Sequence[str | Path]) -> list[dict[str, Any]]:
    """The rows of several ``lyapcert bench`` output directories, concatenated.

    Raises:
        InvalidInputError: a directory has no ``cells/`` (it is not a bench output).
    """
    rows: list[dict[str, Any]] = []
    for d in dirs:
        if not (Path(d) / "cells").is_dir():
            raise InvalidInputError(f"{d} has no cells/ directory (expected a lyapcert bench output directory)")
        rows += load_rows(d)
    return rows


def result_rows_from_argv(argv: Sequence[str] | None, prog: str, doc: str) -> tuple[list[dict[str, Any]] | None, int]:
    """The front end of ``python -m PROG RESULTS_DIR [RESULTS_DIR ...]`` (the table modules):
    ``(rows, 0)``, or ``(None, status)`` after printing the usage (``-h``: 0, no argument: 2)
    or the error (a directory that is not a bench output: 2)."""
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or any(a in ("-h", "--help") for a in args):
        print(f"usage: python -m {prog} RESULTS_DIR [RESULTS_DIR ...]\n\n" + (doc or "").strip())
        return None, 0 if args else 2
    try:
        return load_result_dirs(args), 0
    except InvalidInputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return None, 2


def write_tables(out: str | Path, rows: list[dict[str, Any]]) -> dict[str, Path]:
    """``cells.csv`` and ``cells.json`` (one row per cell, :data:`COLUMNS`)."""
    import io

    out = Path(out)
    sio = io.StringIO()
    w = csv.DictWriter(sio, fieldnames=list(COLUMNS), lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({c: ("" if r.get(c) is None else r.get(c)) for c in COLUMNS})
    return {
        "csv": atomic_write_text(out / "cells.csv", sio.getvalue()),
        "json": atomic_write_text(out / "cells.json", json.dumps([_jsonable({c: r.get(c) for c in COLUMNS}) for r in rows], indent=1)),
    }


# ----------------------------------------------------------------------------- the sweep

def run_sweep(
    energies: str | Sequence[str],
    shapes: str | Sequence[str],
    seeds: int | Iterable[int],
    out: str | Path,
    *,
    executor: cf.Executor | None = None,
    settings: SweepSettings | dict[str, Any] | None = None,
    workers: int = 1,
    retry_errors: bool = False,
    progress: bool = True,
    command: str | None = None,
) -> list[dict[str, Any]]:
    """Run every (energy, shape, seed) cell not yet in ``out/cells`` and return all rows.

    ``executor``: any :class:`concurrent.futures.Executor` (e.g. ``Client.get_executor()`` of
    Dask); ``None`` runs inline when ``workers <= 1`` and in a ``ProcessPoolExecutor(workers)``
    (spawned processes) otherwise. With an executor, cells use one torch thread unless
    ``settings.threads`` says otherwise. Cell files, ``cells.csv``/``cells.json`` and
    ``summary.md`` are written into ``out``.
    """
    out = Path(out)
    if isinstance(settings, dict):
        settings = SweepSettings(**settings)
    settings = settings or SweepSettings()
    energy_list = [e.strip() for e in energies.split(",")] if isinstance(energies, str) else list(energies)
    energy_list = [e for e in energy_list if e]
    shape_list = resolve_shapes(shapes)
    seed_list = resolve_seeds(seeds)
    parallel = executor is not None or workers > 1
    sdict = settings.as_dict()
    if parallel and sdict["threads"] is None:
        sdict["threads"] = 1
    (out / "cells").mkdir(parents=True, exist_ok=True)
    if command is None:  # a Python rerun keeps the command recorded by an earlier run
        try:
            command = json.loads((out / "sweep.json").read_text()).get("command")
        except (OSError, ValueError, AttributeError):
            command = None
    try:
        history = list(json.loads((out / "sweep.json").read_text()).get("runs", []))
    except (OSError, ValueError, AttributeError):
        history = []
    sweep_record = {"command": command, "energies": energy_list, "shapes": shape_list, "seeds": seed_list,
                    "settings": sdict, "runs": history}
    atomic_write_text(out / "sweep.json", json.dumps(_jsonable(sweep_record), indent=1))
    started, t_start = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), time.perf_counter()

    specs, done, uncertified = [], 0, 0
    for e in energy_list:
        for sh in shape_list:
            for sd in seed_list:
                p = cell_path(out, e, sh, sd)
                if p.exists():
                    if sdict.get("certify"):
                        try:
                            row = read_cell(p)["row"]
                            uncertified += row["status"] == "ok" and not row.get("cert_verdict")
                        except (OSError, ValueError, KeyError):
                            pass
                    if not retry_errors:
                        done += 1
                        continue
                    try:
                        if read_cell(p)["row"]["status"] != "error":
                            done += 1
                            continue
                    except (OSError, ValueError, KeyError):
                        pass
                specs.append({"energy": e, "shape": sh, "seed": sd, "settings": sdict})

    if uncertified:
        print(f"lyapcert bench: note: {uncertified} finished cell(s) in {out} were run without --certify and are "
              "skipped, so they stay uncertified; use a new --out (or delete their files in cells/) to certify them",
              file=sys.stderr)
    from ..progress import Progress

    total = done + len(specs)
    n_err = 0
    with Progress(total, label="bench", enabled=progress) as bar:
        bar.update(done, postfix=f"{done} already done")

        def finish(result: dict[str, Any]) -> None:
            nonlocal n_err
            write_cell(out, result)
            r = result["row"]
            n_err += r["status"] == "error"
            bar.update(1, postfix=f"{r['energy']} {r['shape']} s{r['seed']}: {r['status']}" + (f" ({n_err} errors)" if n_err else ""))

        if not parallel:
            for spec in specs:
                finish(run_cell(spec))
        else:
            own = executor is None
            if own:
                import multiprocessing as mp

                executor = cf.ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"))
            try:
                futures = {executor.submit(run_cell, spec): spec for spec in specs}
                for fut in cf.as_completed(futures):
                    spec = futures[fut]
                    try:
                        result = fut.result()
                    except Exception as exc:  # noqa: BLE001 -- the worker itself failed (died, pickling, ...)
                        row = _empty_row(spec)
                        row.update(status="error", error=f"{type(exc).__name__}: {exc}")
                        result = {"row": row, "details": {"traceback": traceback.format_exc()}}
                    finish(result)
            finally:
                if own:
                    executor.shutdown(wait=True)

    history.append({
        "command": command, "started": started, "wall_s": round(time.perf_counter() - t_start, 1),
        "cells_run": len(specs), "cells_already_done": done, "errors": n_err,
        "executor": type(executor).__name__ if executor is not None else "inline", "workers": workers,
        "cpu_count": os.cpu_count(),
    })
    atomic_write_text(out / "sweep.json", json.dumps(_jsonable(sweep_record), indent=1))

    wanted = {(e, sh, sd) for e in energy_list for sh in shape_list for sd in seed_list}
    all_rows = load_rows(out)
    write_tables(out, all_rows)
    summarise(out)
    return [r for r in all_rows if (r["energy"], r["shape"], int(r["seed"])) in wanted]


# ----------------------------------------------------------------------------- summary

def _fmt(v: float) -> str:
    if v is None or not math.isfinite(v):
        return "–"
    a = abs(v)
    if a != 0 and (a >= 1e4 or a < 1e-2):
        return f"{v:.2e}"
    return f"{v:.3g}" if a >= 100 else f"{v:.2f}" if a >= 1 else f"{v:.3f}"


def finite_values(vals: Iterable[Any]) -> np.ndarray:
    """The finite numbers among ``vals`` (``None``, NaN and inf dropped), as an array."""
    a = np.array([float(v) for v in vals if v is not None], dtype=float)
    return a[np.isfinite(a)]


def finite_mean(vals: Iterable[Any]) -> float:
    """Mean of :func:`finite_values` (NaN when there are none)."""
    a = finite_values(vals)
    return float(a.mean()) if a.size else float("nan")


def _mean_std(vals: Iterable[Any]) -> str:
    a = finite_values(vals)
    if not a.size:
        return "–"
    if a.size == 1:
        return _fmt(float(a[0]))
    return f"{_fmt(float(a.mean()))} ({_fmt(float(a.std(ddof=1)))})"


def summary_markdown(rows: list[dict[str, Any]], command: str | None = None) -> str:
    """Table II (rows shapes; SEA and V_rmse per energy, mean (std) over seeds) and Table III
    (per energy: mean [min-max] over shapes of the per-shape means), as Markdown."""
    energies = list(dict.fromkeys(r["energy"] for r in rows))
    shapes = list(dict.fromkeys(r["shape"] for r in rows))
    ok = [r for r in rows if r["status"] == "ok"]
    by: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in ok:
        by.setdefault((r["energy"], r["shape"]), []).append(r)

    lines = ["# lyapcert bench summary", ""]
    if command:
        lines += ["Generated by:", "", "```", command, "```", ""]
    n_err = sum(r["status"] == "error" for r in rows)
    n_skip = sum(r["status"] == "skipped" for r in rows)
    fits = sorted({str(r["fit"]) for r in rows})
    epochs = sorted({int(r["epochs"]) for r in rows if r["epochs"] is not None})
    lines += [f"{len(rows)} cells: {len(ok)} ok, {n_err} error, {n_skip} skipped; fit {', '.join(fits)}; "
              f"epochs {', '.join(map(str, epochs))}. SEA in data units² (2-D shapes only), V_rmse in data units/s.", ""]

    lines += ["## Table II: SEA and V_rmse per shape, mean (std) over seeds", ""]
    head = ["Shape"] + [f"{e} {m}" for e in energies for m in ("SEA", "V_rmse")]
    lines += ["| " + " | ".join(head) + " |", "|" + "|".join(["---"] + ["---:"] * (len(head) - 1)) + "|"]
    for sh in shapes:
        cells = [sh]
        for e in energies:
            rs = by.get((e, sh), [])
            cells += [_mean_std(r["sea_mean"] for r in rs), _mean_std(r["v_rmse"] for r in rs)]
        lines.append("| " + " | ".join(cells) + " |")
    lines.append("")

    lines += ["## Table III: per energy, mean [min-max] over shapes", ""]
    certified = any(r.get("cert_verdict") for r in ok)
    lines += ["| Energy | SEA | V_rmse | shapes | all converged |" + (" certified / refuted / undecided |" if certified else ""),
              "|---|---:|---:|---:|---:|" + ("---:|" if certified else "")]
    for e in energies:
        stats = []
        for key in ("sea_mean", "v_rmse"):
            per_shape = finite_values(finite_mean(r[key] for r in by[(e, sh)]) for sh in shapes if (e, sh) in by)
            stats.append(f"{_fmt(float(per_shape.mean()))} [{_fmt(float(per_shape.min()))}-{_fmt(float(per_shape.max()))}]"
                         if per_shape.size else "–")
        er = [r for r in ok if r["energy"] == e]
        conv = sum(bool(r["all_converged"]) for r in er)
        cert = ""
        if certified:
            cert = " " + " / ".join(str(sum(r.get("cert_verdict") == v for r in er)) for v in CERT_VERDICTS) + " |"
        lines.append(f"| {e} | {stats[0]} | {stats[1]} | {len({r['shape'] for r in er})} | {conv}/{len(er)} |" + cert)
    lines.append("")

    bad = [r for r in rows if r["status"] != "ok"]
    if bad:
        lines += ["## Cells not run", "", "| Energy | Shape | Seed | Status | Reason |", "|---|---|---:|---|---|"]
        for r in bad:
            msg = str(r["error"] or "").replace("|", "\\|").replace("\n", " ")
            lines.append(f"| {r['energy']} | {r['shape']} | {r['seed']} | {r['status']} | {msg[:200]} |")
        lines.append("")
    return "\n".join(lines)


def summarise(out: str | Path, command: str | None = None) -> str:
    """Write ``out/summary.md`` from the cell files and return its text. The command is taken
    from ``out/sweep.json`` when not given."""
    out = Path(out)
    if command is None:
        try:
            command = json.loads((out / "sweep.json").read_text()).get("command")
        except (OSError, ValueError):
            command = None
    text = summary_markdown(load_rows(out), command)
    atomic_write_text(out / "summary.md", text)
    return text


# ----------------------------------------------------------------------------- CLI

def _int_list(text: str) -> list[int]:
    try:
        vals = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from None
    if not vals or min(vals) < 1:
        raise argparse.ArgumentTypeError(f"expected positive integers, got {text!r}")
    return vals


def _seeds(text: str) -> int | list[int]:
    """``3`` -> seeds 0, 1, 2; ``0,5,7`` -> those seeds."""
    try:
        if "," in text:
            return [int(v) for v in text.split(",") if v.strip()]
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--seeds takes a count (3) or a list (0,5,7), got {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError("--seeds must be at least 1")
    return n


def add_bench_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``bench`` subcommand to an ``argparse`` subparsers object; returns its parser."""
    p = subparsers.add_parser(
        "bench",
        help="sweep energies x shapes x seeds: train, measure, audit; resumable, parallel",
        description="Train and evaluate every (energy, shape, seed) cell, write one JSON file per cell as it "
        "finishes (a rerun skips finished cells), the tidy tables cells.csv/cells.json and summary.md "
        "(Tables II and III of the paper). Shape groups: hardest6, all26, multi, curated.",
        formatter_class=HelpFormatter,
    )
    return configure_parser(p)


def configure_parser(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    p.add_argument("--energies", default="ref,neum,wsaqf,qf,sos,icnn", help="comma-separated energy families")
    p.add_argument("--shapes", default="hardest6",
                   help="comma-separated shape names and/or groups (hardest6, all26, multi, curated)")
    p.add_argument("--seeds", type=_seeds, default=3, help="number of seeds (0..N-1) or a comma-separated list")
    p.add_argument("--out", type=Path, default=Path("results/bench"), help="output directory")
    p.add_argument("--fit", default="joint", choices=["joint", "energy-first", "convex"], help="fit method")
    p.add_argument("--epochs", type=int, default=None, help="training epochs (default 1000; 30 with --small)")
    p.add_argument("--lr", type=float, default=0.01, help="Adam learning rate")
    p.add_argument("--energy-iterations", type=int, default=None, help="iterations of the energy-first step (default 500; 30 with --small)")
    p.add_argument("--downsample", type=int, default=None, help="keep every k-th LASA sample (default 5; 20 with --small)")
    p.add_argument("--hidden", type=_int_list, default=None, help="hidden widths of o (default 200,200; 32,32 with --small)")
    p.add_argument("--audit-budget", type=int, default=None, help="audit grid points (default 20000; 400 with --small)")
    p.add_argument("--no-audit", action="store_true", help="skip the falsification audit")
    p.add_argument("--certify", action="store_true",
                   help="also try to prove each model (lyapcert.verify.certify on the audit box minus a 1%% ball)")
    p.add_argument("--certify-time-limit", type=float, default=None, help="seconds per cell for --certify (default 30)")
    p.add_argument("--small", action="store_true", help="CI-sized settings (30 epochs, o = [32, 32], downsample 20, tiny audit)")
    p.add_argument("--workers", type=int, default=1, help="local worker processes (1: inline)")
    p.add_argument("--dask", default=None, metavar="ADDRESS", help="run the cells on a Dask scheduler, e.g. tcp://host:8786")
    p.add_argument("--retry-errors", action="store_true", help="rerun cells whose recorded status is error")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.set_defaults(handler=run_bench_command)
    return p


def settings_from_args(args: argparse.Namespace) -> SweepSettings:
    s = SweepSettings.small() if args.small else SweepSettings()
    s.fit, s.lr, s.audit, s.certify = args.fit, args.lr, not args.no_audit, bool(args.certify)
    if args.certify_time_limit is not None:
        if not args.certify_time_limit > 0:
            raise InvalidInputError(f"--certify-time-limit must be > 0 seconds, got {args.certify_time_limit}")
        s.certify_time_limit = float(args.certify_time_limit)
    for attr in ("epochs", "energy_iterations", "downsample", "hidden", "audit_budget"):
        v = getattr(args, attr)
        if v is not None:
            setattr(s, attr, v)
    return s


def run_bench_command(args: argparse.Namespace, argv: Sequence[str] | None = None) -> int:
    """Handler of ``lyapcert bench``; exit status 0 when every cell is ok or skipped, 1 otherwise."""
    settings = settings_from_args(args)
    command = "lyapcert bench " + " ".join(sys.argv[2:] if argv is None else argv)
    client = executor = None
    try:
        if args.dask:
            try:
                from distributed import Client
            except ImportError:
                raise LyapcertError('--dask needs dask.distributed: pip install "dask[distributed]"') from None
            client = Client(args.dask)
            executor = client.get_executor()
        rows = run_sweep(args.energies, args.shapes, args.seeds, args.out, executor=executor, settings=settings,
                         workers=args.workers, retry_errors=args.retry_errors, progress=not args.quiet, command=command)
    finally:
        if client is not None:
            client.close()
    n_err = sum(r["status"] == "error" for r in rows)
    print(f"{len(rows)} cells ({n_err} errors); wrote {args.out / 'cells.csv'}, {args.out / 'cells.json'}, {args.out / 'summary.md'}")
    return 1 if n_err else 0


def main_bench(argv: Sequence[str] | None = None) -> int:
    """``lyapcert bench`` as a standalone entry point."""
    parser = configure_parser(argparse.ArgumentParser(prog="lyapcert bench", formatter_class=HelpFormatter))
    args = parser.parse_args(argv)
    try:
        return run_bench_command(args, argv=list(argv) if argv is not None else sys.argv[1:])
    except LyapcertError as exc:
        print(f"lyapcert bench: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main_bench())
