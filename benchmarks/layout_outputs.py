"""Record what lyapcert outputs, to show that a refactoring changed none of it (issue #26).

    python benchmarks/layout_outputs.py record OUT.json [--quick]   # on the code before the move
    python benchmarks/layout_outputs.py record NEW.json [--quick]   # on the code after it
    python benchmarks/layout_outputs.py compare OUT.json NEW.json   # exit 1 and the first differences

``record`` writes, for a fixed set of cases, every output a user keeps:

* the quick start's ``V_rmse`` (``lyapcert fit --shape Snake --energy ref``, printed digits and
  the float's ``repr``; left out with ``--quick``);
* the verdict and the whole report JSON of ``audit``, ``certify`` (box), ``certify_global`` and
  ``largest_sublevel`` for each of the six families fitted briefly on Snake (2-D) and lifted
  Snake (3-D), plus a few planted models (a field that is not an equilibrium, a QF with a
  singular ``P``): 30 cases or more. Wall times (``seconds``, ``timings``, ``*_s``) are left
  out, and every budget is a count, never a time, so that two runs can agree;
* the SHA-256 of the exported C, header and ONNX files of one model;
* the SHA-256 of ``lyapcert tables paper`` / ``table-one`` output on every ``results/`` directory.

``compare`` prints the cases that differ and the first differing JSON path of each. The
machine's noise does not enter: one torch thread, fixed seeds, count budgets.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import io
import json
import math
import os
import re
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import torch

ROOT = Path(__file__).resolve().parents[1]
FAMILIES = ("qf", "wsaqf", "sos", "icnn", "neum", "ref")
TIME_KEYS = ("seconds", "timings", "time_limit", "wall")
#: A duration inside a report's text ("in 0.23 s", "1.5 ms"): replaced by "<t> s".
DURATION = re.compile(r"\b\d+(?:\.\d+)?(?:e[-+]?\d+)? ?(s|ms)\b")


def _strip_times(obj: Any) -> Any:
    """``obj`` without wall times (keys named in :data:`TIME_KEYS` or ending in ``_s``)."""
    if isinstance(obj, dict):
        return {
            k: _strip_times(v)
            for k, v in obj.items()
            if not (k in TIME_KEYS or k.endswith("_s") or k.endswith("_seconds") or "per_second" in k)
        }
    if isinstance(obj, str):
        return DURATION.sub(r"<t> \1", obj)
    if isinstance(obj, list):
        return [_strip_times(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return repr(obj)
    return obj


def _report(rep: Any) -> dict[str, Any]:
    d = rep.to_json()
    return {"verdict": getattr(rep, "verdict", None), "json": _strip_times(json.loads(json.dumps(d, default=str)))}


def _fitted(energy: str, demos: Any, seed: int = 0) -> Any:
    from lyapcert import fit_model

    return fit_model(
        demos, energy=energy, epochs=25, seed=seed, progress=False, field_options={"hidden": (16, 16)}
    ).model


def _verify_cases(model: Any, label: str, demos: Any) -> dict[str, Any]:
    from lyapcert import verify

    out: dict[str, Any] = {}
    domain = verify.domain_from_demos(demos)
    calls = {
        "audit": lambda: verify.audit(model.energy, model, domain, seed=0),
        "certify": lambda: verify.certify(model.energy, model, domain, max_boxes=20000, time_limit=1e6),
        "global": lambda: verify.certify_global(model, time_limit=1e6, max_cells=20000, seed=0),
        "sublevel": lambda: verify.largest_sublevel(model.energy, model, domain, max_boxes=20000, time_limit=1e6),
    }
    for name, call in calls.items():
        try:
            out[f"{label}/{name}"] = _report(call())
        except Exception as exc:  # the refusal is an output too
            out[f"{label}/{name}"] = {"error": f"{type(exc).__name__}: {exc}"}
    return out


def _planted_cases() -> dict[str, Any]:
    from lyapcert import energies, verify
    from lyapcert.dynamics import StableDynamics

    out: dict[str, Any] = {}
    torch.manual_seed(0)
    off = StableDynamics(energies.make("qf", 2), hidden=(8,), center=False)
    with torch.no_grad():
        off.net.layers[-1].bias.fill_(1.0)  # o(0) = (1, 1): f(0) != 0
    for name, call in {
        "off_target/global": lambda: verify.certify_global(off, time_limit=1e6, max_cells=5000),
        "off_target/certify": lambda: verify.certify(
            off.energy, off, verify.Box([-1, -1], [1, 1]), max_boxes=5000, time_limit=1e6
        ),
    }.items():
        try:
            out[name] = _report(call())
        except Exception as exc:
            out[name] = {"error": f"{type(exc).__name__}: {exc}"}
    return out


@contextlib.contextmanager
def _quiet() -> Iterator[None]:
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        yield


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _export_cases(model: Any) -> dict[str, Any]:
    from lyapcert.export import export_model

    out: dict[str, Any] = {}
    for fmt in ("c", "onnx"):
        with tempfile.TemporaryDirectory() as tmp:
            try:
                export_model(model, fmt, tmp, check=False)
                out[f"export/{fmt}"] = {
                    p.name: _sha(p)
                    for p in sorted(Path(tmp).rglob("*"))
                    if p.is_file() and not p.name.endswith(".json")
                }
            except Exception as exc:
                out[f"export/{fmt}"] = {"error": f"{type(exc).__name__}: {exc}"}
    return out


def _table_cases() -> dict[str, Any]:
    from lyapcert.cli import main

    out: dict[str, Any] = {}
    here = os.getcwd()
    os.chdir(ROOT)  # the tables print their directories: the same relative paths in every checkout
    try:
        rows = [(d, kind) for d in sorted(Path("results").iterdir()) for kind in ("paper", "table-one")]
        for d, kind in rows:
            buf = io.StringIO()
            with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(io.StringIO()):
                rc = main(["tables", kind, str(d)])
            out[f"tables/{d.name}/{kind}"] = {"rc": rc, "sha256": hashlib.sha256(buf.getvalue().encode()).hexdigest()}
    finally:
        os.chdir(here)
    return out


def _quick_start() -> dict[str, Any]:
    import subprocess

    with tempfile.TemporaryDirectory() as tmp:
        res = subprocess.run(
            [
                sys.executable,
                "-m",
                "lyapcert.cli",
                "fit",
                "--shape",
                "Snake",
                "--energy",
                "ref",
                "--out",
                str(Path(tmp) / "snake"),
                "--quiet",
            ],
            capture_output=True,
            text=True,
        )
        lines = [ln for ln in res.stdout.splitlines() if "V_rmse" in ln]
        summary_path = Path(tmp) / "snake" / "summary.json"
        if not summary_path.is_file():
            raise RuntimeError(f"the quick start wrote no summary.json (exit {res.returncode}): {res.stderr[-2000:]}")
        summary = json.loads(summary_path.read_text())
    return {"quick_start": {"rc": res.returncode, "printed": lines, "v_rmse": repr(summary.get("v_rmse"))}}


def record(path: Path, quick: bool) -> None:
    from lyapcert.analysis.curated import lifted_lasa
    from lyapcert.data import load_lasa

    torch.set_num_threads(1)
    t0 = time.perf_counter()
    cases: dict[str, Any] = {}
    snake = load_lasa("Snake")
    with _quiet():
        for energy in FAMILIES:
            cases.update(_verify_cases(_fitted(energy, snake), f"snake/{energy}", snake))
            print(f"{energy}: {time.perf_counter() - t0:.0f} s", file=sys.__stderr__)
        lifted = lifted_lasa("Snake")
        for energy in ("ref", "qf"):
            cases.update(_verify_cases(_fitted(energy, lifted), f"lifted/{energy}", lifted))
        cases.update(_planted_cases())
        cases.update(_export_cases(_fitted("ref", snake)))
        cases.update(_table_cases())
    if not quick:
        cases.update(_quick_start())
    path.write_text(json.dumps(cases, indent=1, sort_keys=True, default=str) + "\n")
    print(f"{len(cases)} cases in {time.perf_counter() - t0:.0f} s -> {path}")


def _first_difference(a: Any, b: Any, where: str = "") -> str | None:
    if type(a) is not type(b):
        return f"{where or '/'}: {str(a)[:80]!r} vs {str(b)[:80]!r}"
    if isinstance(a, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                return f"{where}/{k}: only in {'the second' if k not in a else 'the first'}"
            found = _first_difference(a[k], b[k], f"{where}/{k}")
            if found:
                return found
        return None
    if isinstance(a, list):
        if len(a) != len(b):
            return f"{where}: {len(a)} vs {len(b)} items"
        for i, (x, y) in enumerate(zip(a, b)):
            found = _first_difference(x, y, f"{where}[{i}]")
            if found:
                return found
        return None
    return None if a == b else f"{where}: {str(a)[:80]!r} vs {str(b)[:80]!r}"


def compare(old: Path, new: Path) -> int:
    a, b = _strip_times(json.loads(old.read_text())), _strip_times(json.loads(new.read_text()))
    bad = 0
    for case in sorted(set(a) | set(b)):
        diff = _first_difference(a.get(case), b.get(case))
        if diff:
            bad += 1
            print(f"DIFFERS {case}: {diff}")
    print(f"{len(set(a) | set(b)) - bad} of {len(set(a) | set(b))} cases identical")
    return 1 if bad else 0


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("record")
    r.add_argument("out", type=Path)
    r.add_argument("--quick", action="store_true", help="leave out the quick start's full fit (90 s)")
    c = sub.add_parser("compare")
    c.add_argument("old", type=Path)
    c.add_argument("new", type=Path)
    args = p.parse_args()
    if args.command == "record":
        record(args.out, args.quick)
        return 0
    return compare(args.old, args.new)


if __name__ == "__main__":
    raise SystemExit(main())
