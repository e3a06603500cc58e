"""Certificates for given systems: every energy family, the plain network and the linearisation's
quadratic, on the peers' own benchmark systems, beside the peers' published figures.

    python benchmarks/bench_given_systems.py                  # the real run (resumable, see --out)
    python benchmarks/bench_given_systems.py --quick          # CI size: tiny budgets, coarse truth
    python benchmarks/bench_given_systems.py --systems two_machine --certificates quadratic network

For each system of :mod:`lyapcert.given.systems` and each certificate:

* ``quadratic``: ``V = x^T P x`` of the linearisation (``A^T P + P A = -I``; fossil's ``|x|^2``
  for ``poly_1``), no fitting, then :func:`lyapcert.verify.largest_sublevel`;
* ``network`` and every registered family: :func:`lyapcert.fit_certificate` (fit plus proof),
  when the package has it;

a row: the certified level ``c``, the area (volume) of ``{V <= c}`` with its proved lower and
upper bounds, the fraction of the true region (the registry's area, computed by simulation,
:mod:`lyapcert.given.truth`; for ``hi_ord_4`` the box, as the system is linear and Hurwitz), fit
and proof seconds, and the independent ODE check (:func:`lyapcert.given.truth.check_certified_set`:
points sampled in the certified set integrated to convergence, escaped grid points of a fresh
simulated region never in the set). A certificate that is not certified keeps its row with the
verifier's verdict (or the error) as the stated reason. The peers' rows are theirs, with their
hardware.

Outputs (every file written atomically, :mod:`lyapcert.atomic`): ``OUT/rows/SYSTEM__CERT.json``
(one per row, written when the row is done; ``--resume`` keeps the rows already there that were
made with the same budget), ``OUT/table.md`` and ``OUT/table.json`` (rewritten after every row,
so that a stopped run leaves the rows it finished). The header records the command, the wall
time, the load average and the torch threads.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

import lyapcert
from lyapcert.atomic import write_json, write_text
from lyapcert.errors import LyapcertError
from lyapcert.given import systems, truth
from lyapcert.verify import largest_sublevel

ROOT = Path(__file__).resolve().parents[1]
#: The families' budgets against the network's (the fit's defaults): a family has far fewer
#: weights than the 2 x 30 network, and its stage 1 flattens within a few thousand steps.
BUDGETS: dict[str, dict[str, Any]] = {
    "full": {
        "network": {},
        "family": {"samples": 30_000, "boundary_samples": 20_000, "steps": 2500, "shape_steps": 800},
        "proof": {"time_limit": 120.0},
        "truth_m": 201,
        "check_n": 2000,
        "check_n_stiff": 64,
    },
    "quick": {
        "network": {"samples": 2000, "boundary_samples": 1000, "steps": 150, "shape_steps": 50, "hidden": [8, 8]},
        "family": {"samples": 2000, "boundary_samples": 1000, "steps": 150, "shape_steps": 50},
        "proof": {"time_limit": 8.0, "max_boxes": 300_000, "volume_boxes": 5000},
        "truth_m": 41,
        "check_n": 100,
        "check_n_stiff": 4,
    },
}


def certificates() -> list[str]:
    return ["quadratic", "network", *lyapcert.energies.names()]


# ------------------------------------------------------------------ one row
def fit_row(system: systems.GivenSystem, cert: str, budget: dict[str, Any]) -> tuple[Any, Any, float, float]:
    """``(V, report, fit seconds, proof seconds)`` of one certificate."""
    if cert == "quadratic":
        t0 = time.perf_counter()
        V = system.quadratic_energy()
        t_fit = time.perf_counter() - t0
        t1 = time.perf_counter()
        rep = largest_sublevel(V, system.field_casadi, system.domain, r_min=system.r_min, **budget["proof"])
        return V, rep, t_fit, time.perf_counter() - t1
    if not hasattr(lyapcert, "fit_certificate"):
        raise LyapcertError("lyapcert.fit_certificate is not in this checkout yet")
    opts = {**fit_options(system, cert), **budget["network" if cert == "network" else "family"]}
    proof = {**opts.pop("proof", {}), **budget["proof"]}
    res = lyapcert.fit_certificate(system.name, energy=cert, proof=proof, threads=1, **opts)
    proof_s = float(res.timings["proof"])
    return res.energy, res.report, float(res.timings["total"]) - proof_s, proof_s


def fit_options(system: systems.GivenSystem, cert: str) -> dict[str, Any]:
    """The system's measured options (``GivenSystem.fit_options``), for the plain network only
    (what the budget sets wins: ``--quick`` keeps its small network; their ``proof`` entry
    joins the budget's proof options, the budget's winning there too)."""
    return dict(system.fit_options) if cert == "network" else {}


def run_row(system: systems.GivenSystem, cert: str, budget: dict[str, Any], region: Any) -> dict[str, Any]:
    row: dict[str, Any] = {"system": system.name, "certificate": cert, "budget": budget_key(budget)}
    measured = fit_options(system, cert)
    if measured:
        row["fit_options"] = measured
    row.update(code=code_version(), load_start=" ".join(f"{x:.2f}" for x in os.getloadavg()))
    try:
        V, rep, t_fit, t_proof = fit_row(system, cert, budget)
    except LyapcertError as exc:
        return {**row, "certified": False, "reason": f"{type(exc).__name__}: {exc}"}
    row.update(certified=bool(rep.certified), verdict=rep.verdict, c=float(rep.c), fit_s=t_fit, proof_s=t_proof)
    row["c_refuted"] = float(rep.c_refuted)
    if not rep.certified:
        return {**row, "reason": rep.verdict}
    row["area"] = {k: float(rep.volume[k]) for k in ("estimate", "lower", "upper")}
    true = true_volume(system)
    if true is not None:
        row["fraction"] = {k: row["area"][k] / true for k in ("estimate", "lower")}
    stiff = system.stiff
    n = budget["check_n_stiff" if stiff else "check_n"]
    chk = truth.check_certified_set(system, V, rep, region, n=n, rtol=1e-8 if stiff else 1e-9)
    row["check"] = {"ok": chk.ok, "text": chk.text(), "sampled": chk.sampled, "seconds": chk.seconds}
    row["check"]["escaped_checked"] = chk.escaped_checked
    for name, level in system.known.sublevel.items():
        if cert == "quadratic":
            row["analytic_level"] = {"energy": name, "c": level}
    return row


def code_version() -> str:
    """The commit of the code that made a row (``+dirty`` with uncommitted changes; ``unknown``
    outside a git checkout): rows kept by ``--resume`` may come from older code."""
    import subprocess

    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True)
        dirty = subprocess.run(["git", "status", "--porcelain", "lyapcert"], cwd=ROOT, capture_output=True, text=True)
    except OSError:
        return "unknown"
    if head.returncode != 0:
        return "unknown"
    return head.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")


def true_volume(system: systems.GivenSystem) -> float | None:
    if system.known.true_area is not None:
        return float(system.known.true_area)
    if system.name == "hi_ord_4":  # linear and Hurwitz: the whole box is in the region
        return system.box_volume
    return None


def json_safe(obj: Any) -> Any:
    """nan -> None, +/-inf -> "inf" / "-inf" (strict JSON), recursively."""
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(v) for v in obj]
    if isinstance(obj, float) and not np.isfinite(obj):
        return None if np.isnan(obj) else ("inf" if obj > 0 else "-inf")
    return obj


def budget_key(budget: dict[str, Any]) -> str:
    return json.dumps(budget, sort_keys=True)


# ------------------------------------------------------------------ the table
def fmt(x: float | str | None, digits: int = 4) -> str:
    return "-" if not isinstance(x, float | int) or not np.isfinite(x) else f"{x:.{digits}g}"


def row_line(r: dict[str, Any]) -> str:
    if not r.get("certified"):
        reason = r.get("reason", "").replace("|", "/")
        secs = f"{fmt(r.get('fit_s'), 3)} | {fmt(r.get('proof_s'), 3)}"
        return f"| {r['certificate']} | not certified | - | - | {secs} | {reason[:160]} |"
    a, f = r["area"], r.get("fraction")
    area = f"{a['estimate']:.4f} [{a['lower']:.4f}, {a['upper']:.4f}]"
    frac = "-" if f is None else f"{100 * f['estimate']:.2f}% (>= {100 * f['lower']:.2f}%)"
    level = fmt(r["c"], 6)
    if "analytic_level" in r:
        level += f" (analytic {r['analytic_level']['c']:.6g})"
    check = r["check"]["text"].replace("|", "/")
    name = r["certificate"] + "".join(f" ({k} = {v})" for k, v in r.get("fit_options", {}).items())
    return f"| {name} | {level} | {area} | {frac} | {r['fit_s']:.1f} | {r['proof_s']:.1f} | {check} |"


def peer_line(p: systems.PeerFigure) -> str:
    area = "-" if p.area is None else f"{p.area:.4f}" + ("" if p.area_error is None else f" +/- {p.area_error}")
    secs = "-" if p.seconds is None else f"{p.seconds:.0f} in all"
    return f"| {p.tool} | {fmt(p.level, 3)} | {area} | - | {secs} ({p.hardware}) | | {p.note} |"


def table(rows: list[dict[str, Any]], header: dict[str, Any]) -> str:
    out = [
        "# Certificates for given systems",
        "",
        f"Command: `{header['command']}`; wall time {header['wall_s']:.0f} s; load average "
        f"{header['load_start']} at the start, {header['load_end']} at the end; {header['cpus']} CPUs, "
        f"torch threads {header['threads']}; budget `{header['budget']}`.",
        "",
    ]
    versions: dict[str, int] = {}
    for r in rows:
        versions[r.get("code", "not recorded")] = versions.get(r.get("code", "not recorded"), 0) + 1
    out += ["Rows by the commit that made them: " + ", ".join(f"{k} ({n})" for k, n in versions.items()) + ".", ""]
    for name in header["systems"]:
        s = systems.get(name)
        true = s.known.true_area
        out += [f"## {s.title} (`{name}`)", "", f"`{s.equation}` on {list(s.lo)} x {list(s.hi)}.", ""]
        if true is not None:
            out += [f"True region: {true} +/- {s.known.true_area_error} ({s.known.true_area_method}).", ""]
        for k, v in s.known.sublevel.items():
            out += [f"Analytic largest level of `{k}`: {v:.6g} ({s.known.sublevel_method[k]}).", ""]
        out += [
            "| certificate | level c | area [proved lower, upper] | of the true region | fit s | proof s | ODE check |",
            "|---|---|---|---|---|---|---|",
        ]
        out += [row_line(r) for r in rows if r["system"] == name]
        out += [peer_line(p) for p in s.known.peers]
        out.append("")
    return "\n".join(out)


# ------------------------------------------------------------------ the run
def parse(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="CI size: tiny budgets and a coarse truth")
    ap.add_argument("--systems", nargs="+", default=list(systems.NAMES), choices=systems.NAMES)
    ap.add_argument("--certificates", nargs="+", default=None, help="quadratic, network, family names")
    ap.add_argument("--out", default=str(ROOT / "results" / "given_systems"), help="output folder")
    ap.add_argument("--resume", action="store_true", help="keep the rows of OUT/rows made with the same budget")
    ap.add_argument("--workers", type=int, default=1, help="rows computed at once (processes, one torch thread each)")
    args = ap.parse_args(argv)
    known = certificates()
    args.certificates = args.certificates or known
    bad = [c for c in args.certificates if c not in known]
    if bad:
        ap.error(f"unknown certificates {bad}; expected some of {known}")
    return args


def region_for(system: systems.GivenSystem, m: int) -> Any:
    """A fresh simulated region for the check's escaped points (2-D systems with an escape set)."""
    if system.dim != 2 or system.escape is None:
        return None
    return truth.true_region(system, m)


def main(argv: list[str] | None = None) -> Path:
    args = parse(argv)
    torch.set_num_threads(1)
    budget = BUDGETS["quick" if args.quick else "full"]
    out = Path(args.out)
    t0, load0 = time.perf_counter(), os.getloadavg()
    header = {
        "command": " ".join(["python", *sys.argv]) if argv is None else "main(" + " ".join(argv) + ")",
        "budget": "quick" if args.quick else "full",
        "systems": args.systems,
        "cpus": os.cpu_count(),
        "threads": 1,
        "load_start": " ".join(f"{x:.2f}" for x in load0),
    }
    header["workers"] = args.workers
    rows: list[dict[str, Any]] = []
    todo: list[tuple[str, str]] = []
    for name in args.systems:
        for cert in args.certificates:
            path = out / "rows" / f"{name}__{cert}.json"
            old = json.loads(path.read_text()) if args.resume and path.exists() else None
            if old is not None and old.get("budget") == budget_key(budget):
                rows.append(old)
                print("   ", row_line(old), flush=True)
            else:
                todo.append((name, cert))
    order = {(n, c): i for i, (n, c) in enumerate((n, c) for n in args.systems for c in args.certificates)}

    def done(row: dict[str, Any]) -> None:
        write_json(out / "rows" / f"{row['system']}__{row['certificate']}.json", row, indent=1)
        rows.append(row)
        rows.sort(key=lambda r: order.get((r["system"], r["certificate"]), len(order)))
        print(f"{row['system']} / {row['certificate']}:", row_line(row), flush=True)
        write_outputs(out, rows, header, t0)

    if args.workers <= 1:
        for name, cert in todo:
            print(f"{name} / {cert} ...", flush=True)
            done(row_task(name, cert, args.quick))
    else:
        import concurrent.futures as cf
        import multiprocessing as mp

        with cf.ProcessPoolExecutor(args.workers, mp_context=mp.get_context("spawn")) as pool:
            futures = [pool.submit(row_task, name, cert, args.quick) for name, cert in todo]
            for fut in cf.as_completed(futures):
                done(fut.result())
    return write_outputs(out, rows, header, t0)


_REGIONS: dict[str, Any] = {}


def row_task(name: str, cert: str, quick: bool) -> dict[str, Any]:
    """One row, in this process or a worker's (the simulated region is made once per process)."""
    torch.set_num_threads(1)
    budget = BUDGETS["quick" if quick else "full"]
    system = systems.get(name)
    if name not in _REGIONS:
        _REGIONS[name] = region_for(system, budget["truth_m"])
    return json_safe(run_row(system, cert, budget, _REGIONS[name]))


def write_outputs(out: Path, rows: list[dict[str, Any]], header: dict[str, Any], t0: float) -> Path:
    header = {**header, "wall_s": time.perf_counter() - t0, "load_end": " ".join(f"{x:.2f}" for x in os.getloadavg())}
    write_json(out / "table.json", {"header": header, "rows": rows}, indent=1)
    write_text(out / "table.md", table(rows, header) + "\n")
    return out


if __name__ == "__main__":
    main()
