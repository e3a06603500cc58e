"""How lyapcert's proofs scale with dimension: every family on stacked LASA in 2, 4, 6 and 8 D.

    python benchmarks/bench_dimension.py --quick                     # CI size: 2-D and 4-D, QF + REF, seconds
    python benchmarks/bench_dimension.py --dims 2,4 --time-limit 60 --workers 2 --out results/dimension
    python benchmarks/bench_dimension.py --dims 6 --time-limit 300 --workers 2 --out results/dimension

Each cell is one family (``qf wsaqf sos icnn neum ref``) in one dimension ``D``: the default of
``lyapcert fit`` (:func:`lyapcert.fit.pipeline.fit_model`) on ``lyapcert.load_dataset("stackedD")``
(the NCDS protocol: ``D / 2`` LASA shapes side by side, demo ``i`` of each in demo ``i``;
``stacked2`` is Snake alone), then on the demonstrations' box with a 10% margin, in model
coordinates:

* ``audit`` (the falsifying search; never a proof);
* ``certify`` on the box minus the default ball, **with the route through the global obligations
  turned off** (``global_route=False``, where certify declares that option: the column ``engine``
  says whether it was): the box columns measure the engine itself, which is what SOS, user energies,
  the peers' networks and every region of attraction get;
* for SOS also ``largest_sublevel`` on the box, and where that is not certified on the largest cube
  around the target inside it (a proved region of attraction, with its volume bounds);
* ``certify_global`` (the proof on ``R^n`` through each family's declared argument).

Columns: fit s, audit s and verdict, box verdict, proved volume fraction (of the box; the decrease
condition's, which implies positivity's on the same leaves), box seconds and why the search stopped,
the certificate's size on disk (JSON plus the leaves' sidecar), global verdict and seconds.
Where a report carries a trace of proved volume against time (``rep.trace``), the curves of each
dimension are plotted to ``proved_volume.png``; otherwise the plot shows the final fraction against
the box seconds.

Cells run in ``--workers`` processes (one torch thread each) and are written one JSON file each
(atomically, :mod:`lyapcert.atomic`), so an interrupted run resumes where it stopped; ``--reuse DIR``
takes already-fitted runs from ``DIR/D/FAMILY`` (made by ``lyapcert fit --shape stackedD --energy
FAMILY --out DIR/D/FAMILY``, the same defaults) instead of fitting again. ``sweep.json`` records the
command, the wall time and the load average at start and end: this machine has 2 shared cores, and a
busy neighbour changes every time column.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Any

FAMILIES = ("qf", "wsaqf", "sos", "icnn", "neum", "ref")
DIMS = (2, 4, 6, 8)


def certify_options() -> set[str]:
    """The option names certify declares (the global route exists only where it is declared)."""
    from lyapcert.verify.boxproof.options import CERTIFY_OPTIONS

    return {o.name for o in CERTIFY_OPTIONS}


def fitted_model(dim: int, family: str, reuse: str | None, epochs: int | None) -> tuple[Any, Any, float, str]:
    """``(model, domain, fit seconds, source)`` of one cell: a reused run or a fresh default fit."""
    import numpy as np

    from lyapcert import load_dataset
    from lyapcert.fit.pipeline import fit_model
    from lyapcert.run import Run
    from lyapcert.verify import domain_from_demos

    if reuse is not None and (Path(reuse) / str(dim) / family / "model.pt").is_file():
        run = Run.load(Path(reuse) / str(dim) / family)
        lo, hi, _ = run.default_domain()
        summary = run.summary or {}
        fit_s = float(summary.get("train_seconds", summary.get("train_s", float("nan"))))
        return run.model, (np.asarray(lo), np.asarray(hi)), fit_s, f"reused {Path(reuse) / str(dim) / family}"
    demos = load_dataset(f"stacked{dim}")
    t0 = time.perf_counter()
    fitted = fit_model(demos, family, epochs=epochs, progress=False)
    fit_s = time.perf_counter() - t0
    lo, hi = domain_from_demos(fitted.demos)
    return fitted.model, (np.asarray(lo), np.asarray(hi)), fit_s, "fitted"


def stop_reason(rep: Any) -> str | None:
    """Why the box search stopped with boxes open (``"time"``, ``"boxes"``, ``"depth"``, ...), or None."""
    reason = getattr(rep, "stop_reason", None)
    if reason is None and rep.open_boxes:
        reason = rep.open_boxes[0].reason
    return reason


def file_bytes(paths: list[Path]) -> int:
    return sum(p.stat().st_size for p in paths if p.is_file())


def run_cell(dim: int, family: str, args: dict[str, Any], cell_dir: str) -> dict[str, Any]:
    """Fit, audit, certify (engine alone), SOS's sublevel region, global proof: one row."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import torch

    torch.set_num_threads(1)
    from lyapcert.verify import audit, certify, certify_global

    folder = Path(cell_dir)
    folder.mkdir(parents=True, exist_ok=True)
    row: dict[str, Any] = {"dim": dim, "family": family, "load_start": os.getloadavg()[0]}
    model, domain, row["fit_s"], row["source"] = fitted_model(dim, family, args["reuse"], args["epochs"])

    t0 = time.perf_counter()
    aud = audit(model, domain=domain, budget=args["audit_budget"])
    row["audit_s"], row["audit_verdict"] = time.perf_counter() - t0, aud.verdict

    engine = "global_route" in certify_options()
    opts: dict[str, Any] = {"time_limit": args["time_limit"]}
    if engine:
        opts["global_route"] = False
    rep = certify(model, domain=domain, **opts)
    json_path = folder / "certificate.json"
    rep.save_json(json_path)
    row.update(
        engine="global route off" if engine else "engine only (no global route in this version)",
        box_verdict=rep.verdict,
        box_certified=bool(rep.certified),
        box_proved=float(rep.proved_fraction.get("decrease", rep.proved_fraction["positivity"])),
        box_s=float(rep.seconds),
        box_evaluated=int(rep.boxes["evaluated"]),
        box_stop=stop_reason(rep),
        cert_bytes=file_bytes([json_path, json_path.with_suffix(".leaves.npz")]),
        trace=[list(map(float, p)) for p in getattr(rep, "trace", None) or []],
    )
    if family == "sos":
        row.update(sos_region(model, domain, args["time_limit"]))
    t0 = time.perf_counter()
    glob = certify_global(model)
    row["global_verdict"], row["global_s"] = glob.verdict, time.perf_counter() - t0
    row["load_end"] = os.getloadavg()[0]
    return row


def sos_region(model: Any, domain: tuple[Any, Any], time_limit: float) -> dict[str, Any]:
    """SOS's proved sublevel region: on the box, and, where that is not certified, on the largest
    cube around the target inside it (where the guard's sum-of-squares certificate may hold: a
    spurious minimum of V elsewhere in the box refutes every level through it)."""
    import numpy as np

    from lyapcert.verify import largest_sublevel

    lo, hi = (np.asarray(v, dtype=float) for v in domain)
    half = 0.99 * float(np.min(np.minimum(-lo, hi)))
    out: dict[str, Any] = {}
    for name, box in (("box", (lo, hi)), ("cube", (-half * np.ones(lo.size), half * np.ones(lo.size)))):
        t0 = time.perf_counter()
        sub = largest_sublevel(model.energy, model, box, time_limit=time_limit, volume_time=min(60.0, time_limit))
        vol = sub.volume or {}
        out.update(
            sublevel_domain=name if name == "box" else f"cube [-{half:.4g}, {half:.4g}]^{lo.size}",
            sublevel_verdict=sub.verdict,
            sublevel_c=float(sub.c),
            sublevel_volume=[vol.get("lower"), vol.get("upper"), vol.get("box")],
            sublevel_estimate=vol.get("estimate"),
            sublevel_s=time.perf_counter() - t0 + out.get("sublevel_s", 0.0),
            sublevel_routes=dict(sub.route_counts),
        )
        if sub.certified:
            break
    return out


def json_ready(v: Any) -> Any:
    """``v`` with every non-finite float written as the string ``"nan"`` / ``"inf"`` / ``"-inf"`` (JSON has none)."""
    if isinstance(v, float) and not math.isfinite(v):
        return str(v)
    if isinstance(v, dict):
        return {k: json_ready(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [json_ready(x) for x in v]
    return v


def number(v: Any, fmt: str) -> str:
    """``v`` formatted, or ``-`` for what is not a finite number."""
    try:
        x = float(v)
    except (TypeError, ValueError):
        return "-"
    return format(x, fmt) if math.isfinite(x) else str(x)


def table(rows: list[dict[str, Any]]) -> str:
    head = (
        "| D | family | fit s | audit s | box verdict | proved volume of D | box s (stop) / budget s | certificate | "
        "global | global s |\n|---|---|---|---|---|---|---|---|---|---|\n"
    )
    lines = []
    for r in sorted(rows, key=lambda r: (r["dim"], FAMILIES.index(r["family"]))):
        if "error" in r:
            lines.append(f"| {r['dim']} | {r['family']} | error: {r['error']} |||||||| ")
            continue
        verdict = "certified" if r["box_certified"] else r["box_verdict"].split(":")[0]
        if "Krawczyk" in r["box_verdict"]:
            verdict += " (gradV = 0 proved at a point of D, so Vdot = 0 there)"
        extra = ""
        if "sublevel_verdict" in r:
            lower = r["sublevel_volume"][0]
            where = r.get("sublevel_domain", "box")
            extra = f"; sublevel c = {number(r['sublevel_c'], '.4g')} on the {where} (volume >= {number(lower, '.3g')}"
            extra += f", of {number(r['sublevel_volume'][2], '.3g')}), "
            extra += f"{number(r['sublevel_s'], '.0f')} s"
        lines.append(
            f"| {r['dim']} | {r['family']} | {number(r['fit_s'], '.1f')} | {r['audit_s']:.1f} | {verdict}{extra} | "
            f"{r['box_proved']:.6f} | {r['box_s']:.1f} ({r['box_stop'] or 'done'}) "
            f"/ {number(r.get('time_limit'), '.0f')} | "
            f"{r['cert_bytes'] / 1e6:.2f} MB | {r['global_verdict'].split(':')[0]} | {r['global_s']:.1f} |"
        )
    return head + "\n".join(lines) + "\n"


def plot(rows: list[dict[str, Any]], path: Path) -> None:
    import matplotlib
    import numpy as np

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from lyapcert import atomic

    fig, axes = plt.subplots(1, len({r["dim"] for r in rows}) or 1, figsize=(12, 3.2), squeeze=False)
    for ax, dim in zip(axes[0], sorted({r["dim"] for r in rows})):
        for r in (r for r in rows if r["dim"] == dim and "error" not in r):
            t, v = zip(*r["trace"]) if r["trace"] else ([r["box_s"]], [r["box_proved"]])
            open_fraction = np.maximum(1.0 - np.asarray(v, dtype=float), 1e-9)  # the ball's share stays open
            colour = f"C{FAMILIES.index(r['family'])}"  # one colour per family in every panel
            ax.plot(t, open_fraction, "-" if r["trace"] else "o", color=colour, label=r["family"])
        ax.set(title=f"{dim}-D", xlabel="box proof, s (engine alone)", xscale="log", yscale="log", ylim=(5e-10, 1.5))
        ax.grid(True, which="major", alpha=0.3)
    axes[0][0].set_ylabel("volume of D not yet proved\n(floor: the ball B(r_min) left out)", fontsize=8)
    handles = [plt.Line2D([], [], color=f"C{i}", label=f) for i, f in enumerate(FAMILIES)]
    axes[0][-1].legend(handles=handles, fontsize=7, loc="lower left")
    fig.tight_layout()
    with atomic.atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dims", default=None, help="comma-separated dimensions (default 2,4,6,8; --quick 2,4)")
    ap.add_argument("--families", default=None, help="comma-separated families (default all six; --quick qf,ref)")
    ap.add_argument("--time-limit", type=float, default=None, help="certify / sublevel budget per cell, s (default 60)")
    ap.add_argument("--audit-budget", type=int, default=None, help="audit grid/Sobol points (default the audit's)")
    ap.add_argument("--epochs", type=int, default=None, help="Adam epochs of the fit (default the fit's)")
    ap.add_argument("--workers", type=int, default=1, help="cells run in parallel (processes)")
    ap.add_argument("--reuse", default=None, help="take fitted runs from DIR/D/FAMILY where they exist")
    ap.add_argument("--out", default="results/dimension", help="output directory")
    ap.add_argument("--quick", action="store_true", help="CI size: 2-D and 4-D, qf and ref, 5 s budgets, 30 epochs")
    ap.add_argument("--table-only", action="store_true", help="rewrite table and figure from every cell of OUT")
    a = ap.parse_args()
    if a.table_only:
        return write_tables(Path(a.out), all_cells(Path(a.out)))
    dims = [int(d) for d in (a.dims or ("2,4" if a.quick else ",".join(map(str, DIMS)))).split(",")]
    families = (a.families or ("qf,ref" if a.quick else ",".join(FAMILIES))).split(",")
    bad = [f for f in families if f not in FAMILIES] + [str(d) for d in dims if d not in DIMS]
    if bad:
        sys.exit(f"bench_dimension: unknown families/dimensions {bad}; expected {FAMILIES} and {DIMS}")
    settings = {
        "time_limit": a.time_limit or (5.0 if a.quick else 60.0),
        "audit_budget": a.audit_budget or (2000 if a.quick else None),
        "epochs": a.epochs or (30 if a.quick else None),
        "reuse": a.reuse,
    }
    if settings["audit_budget"] is None:
        from lyapcert.verify.falsify.options import DEFAULTS

        settings["audit_budget"] = DEFAULTS["budget"]
    out = Path(a.out)
    (out / "rows").mkdir(parents=True, exist_ok=True)
    run_all(out, dims, families, settings, a.workers, " ".join(["python", *sys.argv]))


def all_cells(out: Path) -> list[dict[str, Any]]:
    """Every finished cell of ``OUT/rows`` (whatever its run's settings), with its time budget."""
    rows = []
    for f in sorted((out / "rows").glob("d*_*.json")):
        cell = json.loads(f.read_text())
        rows.append({**cell["row"], "time_limit": cell.get("settings", {}).get("time_limit")})
    return rows


def write_tables(out: Path, rows: list[dict[str, Any]]) -> None:
    """``table.md``, ``table.json`` and ``proved_volume.png`` of ``rows``, atomically."""
    from lyapcert import atomic

    atomic.write_text(out / "table.md", table(rows))
    atomic.write_json(out / "table.json", rows, indent=1)
    plot(rows, out / "proved_volume.png")


def run_all(out: Path, dims: list[int], families: list[str], settings: dict[str, Any], workers: int, cmd: str) -> None:
    from lyapcert import atomic

    t_start, load0 = time.perf_counter(), os.getloadavg()
    rows: list[dict[str, Any]] = []
    todo = []
    for dim in dims:
        for fam in families:
            f = out / "rows" / f"d{dim}_{fam}.json"
            if f.is_file() and json.loads(f.read_text()).get("settings") == settings:
                rows.append(json.loads(f.read_text())["row"])
            else:
                todo.append((dim, fam))
    print(f"{len(rows)} cells done before, {len(todo)} to run; load {load0[0]:.2f}", flush=True)
    with cf.ProcessPoolExecutor(max_workers=max(1, workers)) as pool:
        futures = {
            pool.submit(run_cell, dim, fam, settings, str(out / "rows" / f"d{dim}_{fam}")): (dim, fam)
            for dim, fam in todo
        }
        for fut in cf.as_completed(futures):
            dim, fam = futures[fut]
            try:
                row = fut.result()
            except Exception as exc:  # a failed cell is a row of the table, not a lost run
                row = {"dim": dim, "family": fam, "error": f"{type(exc).__name__}: {exc}"[:300]}
            row = json_ready(row)
            rows.append(row)
            atomic.write_json(out / "rows" / f"d{dim}_{fam}.json", {"settings": settings, "row": row}, indent=1)
            print(f"  {dim}-D {fam}: {row.get('box_verdict', row.get('error'))}", flush=True)
    wall = time.perf_counter() - t_start
    write_tables(out, all_cells(out))
    record = {
        "command": cmd,
        "settings": settings,
        "dims": dims,
        "families": families,
        "wall_s": wall,
        "load_start": load0,
        "load_end": os.getloadavg(),
        "cpu_count": os.cpu_count(),
        "finished": time.strftime("%Y-%m-%dT%H:%M:%S"),
    }
    sweep = out / "sweep.json"
    runs = json.loads(sweep.read_text()).get("runs", []) if sweep.is_file() else []
    atomic.write_json(sweep, {"runs": [*runs, record]}, indent=1)
    print(table(rows))
    print(f"wall {wall:.0f} s; load {load0[0]:.2f} -> {os.getloadavg()[0]:.2f}; wrote {out}")


if __name__ == "__main__":
    main()
