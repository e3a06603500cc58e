"""Benchmark of the exports (issue #16): the time of one call, one state, ``f, V, gradV, Vdot``.

    python benchmarks/bench_export.py             # 2-D and 3-D, Markdown table on stdout
    python benchmarks/bench_export.py --quick     # fewer repeats

The model is the default REF + DS field (DS of 2 x 200, ``tanh``) with fresh weights,
``StableDynamics(make("ref", n))``: the cost of a call does not depend on training. Rows:

* **C, C-side loop**: the C export compiled with the system compiler, linked with a small C
  driver that calls ``<name>_eval`` ``--calls`` times and times the loop with
  ``clock_gettime`` (thread CPU time, so that time-slicing by other processes on a shared machine
  is not counted; the wall time is printed too). This is the number of a C control loop. With
  ``-O2``, ``-O3`` and ``-O3 -march=native``, and with CasADi's own dense kernel (the export
  before :func:`lyapcert.export.c_code.reorder_dense_kernel`) at ``-O3`` for comparison;
* **C through ctypes**: the same library called from Python, one state a call (mostly the
  ``ctypes`` call overhead);
* **ONNX Runtime**: ``session.run`` on one state (``intra_op_num_threads = 1``);
* **torch**: ``model.terms`` on one state in scaled coordinates (1 thread; with several threads
  a single state only pays their synchronisation, catastrophically on a busy machine);
* **CasADi Function**: the data-units MX Function called from Python on one state.

Each figure is the best of ``--repeats`` timings (of many calls each). The goal of the issue:
the C export at or below 20 us a call and at least 10x faster than a torch call.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np
import torch

from lyapcert.dynamics import StableDynamics
from lyapcert.energies import make
from lyapcert.export import CExport, compile_shared, data_units_function, export_model, onnx_evaluator
from lyapcert.export.c_code import restore_dense_kernel
from lyapcert.export.onnx_export import require

DRIVER = r"""
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "NAME.h"

static double now(clockid_t c) { struct timespec t; clock_gettime(c, &t); return t.tv_sec * 1e6 + t.tv_nsec * 1e-3; }

int main(int argc, char **argv) {
  long calls = argc > 1 ? atol(argv[1]) : 10000, i, r, repeats = argc > 2 ? atol(argv[2]) : 5;
  double x[NAME_DIM], f[NAME_DIM], V, g[NAME_DIM], Vdot, acc = 0, best_cpu = 1e300, best_wall = 1e300;
  for (i = 0; i < NAME_DIM; ++i) x[i] = 0.3 * (i + 1);
  for (i = 0; i < 200; ++i) NAME_eval(x, f, &V, g, &Vdot);
  for (r = 0; r < repeats; ++r) {
    double w0 = now(CLOCK_MONOTONIC), c0 = now(CLOCK_THREAD_CPUTIME_ID);
    for (i = 0; i < calls; ++i) { x[0] = 0.3 + 1e-9 * (i & 7); NAME_eval(x, f, &V, g, &Vdot); acc += f[0] + Vdot; }
    double c1 = now(CLOCK_THREAD_CPUTIME_ID), w1 = now(CLOCK_MONOTONIC);
    if ((c1 - c0) / calls < best_cpu) best_cpu = (c1 - c0) / calls;
    if ((w1 - w0) / calls < best_wall) best_wall = (w1 - w0) / calls;
  }
  printf("%.4f %.4f %g\n", best_cpu, best_wall, acc);
  return 0;
}
"""


def best_per_call(fn, calls: int, repeats: int) -> float:
    """The best over ``repeats`` of the mean time of ``calls`` calls of ``fn``, in microseconds."""
    for _ in range(min(calls, 50)):
        fn()
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(calls):
            fn()
        best = min(best, (time.perf_counter() - t) / calls * 1e6)
    return best


def c_loop(source: Path, name: str, flags: list[str], tmp: Path, calls: int, repeats: int) -> tuple[float, float]:
    """(CPU us, wall us) per call of the C export compiled with ``flags``, timed by the C driver."""
    driver = tmp / f"driver_{name}.c"
    driver.write_text(DRIVER.replace("NAME", name))
    exe = compile_shared([driver, source], tmp / f"driver_{name}_{abs(hash(tuple(flags)))}", flags, shared=False)
    out = subprocess.run(
        [str(exe), str(calls), str(repeats)], capture_output=True, text=True, check=True
    ).stdout.split()
    return float(out[0]), float(out[1])


def reference_kernel_copy(paths: dict, tmp: Path, name: str) -> Path:
    """The export's C file with CasADi's own dense kernel put back (for the comparison row)."""
    plain = restore_dense_kernel(paths["source"].read_text())
    assert "LYAPCERT_RESTRICT zi" not in plain
    (tmp / f"{name}_ref").mkdir(exist_ok=True)
    out = tmp / f"{name}_ref" / f"{name}.c"
    out.write_text(plain)
    (tmp / f"{name}_ref" / f"{name}.h").write_text(paths["header"].read_text())
    return out


def bench_dim(n: int, calls: int, repeats: int, tmp: Path) -> dict[str, float]:
    torch.manual_seed(0)
    model = StableDynamics(make("ref", n))
    info = {"target": [0.0] * n, "scale": 50.0}
    name = f"ref{n}d"
    rows: dict[str, float] = {}
    result = export_model(model, "c", tmp, info=info, name=name, check=False)
    for flags in (["-O2"], ["-O3"], ["-O3", "-march=native"]):
        cpu, wall = c_loop(result.paths["source"], name, flags, tmp, calls, repeats)
        rows[f"C export, C-side loop, {' '.join(flags)}"] = cpu
        rows[f"  (wall clock, {' '.join(flags)})"] = wall
    ref_source = reference_kernel_copy(result.paths, tmp, name)
    rows["C export with CasADi's own dense kernel, C-side loop, -O3"] = c_loop(
        ref_source, name, ["-O3"], ref_source.parent, calls, repeats
    )[0]
    lib = CExport(compile_shared([result.paths["source"]], tmp / f"lib{name}.so", ["-O3"]), name)
    x = np.full(n, 0.3)
    out = {"f": np.zeros(n), "V": np.zeros(1), "gradV": np.zeros(n), "Vdot": np.zeros(1)}
    rows["C export through ctypes (-O3)"] = best_per_call(lambda: lib.eval_one(x, out), calls // 4, repeats)
    try:
        require("onnx", "onnxruntime", purpose="the ONNX rows")
        import onnxruntime as ort

        onnx_path = export_model(model, "onnx", tmp, info=info, name=name, check=False).paths["model"]
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = 1
        session = ort.InferenceSession(str(onnx_path), opts, providers=["CPUExecutionProvider"])
        feed = {"x": x[None].copy()}
        rows["ONNX Runtime (1 thread)"] = best_per_call(lambda: session.run(None, feed), calls // 10, repeats)
        assert onnx_evaluator(onnx_path)(x[None])["f"].shape == (1, n)
    except ImportError as exc:
        print(f"(ONNX rows skipped: {exc})")
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    xs = torch.as_tensor(x[None] / 50.0)
    with torch.no_grad():
        rows["torch, model.terms (1 thread)"] = best_per_call(lambda: model.terms(xs), max(calls // 50, 20), repeats)
    torch.set_num_threads(threads)
    function = data_units_function(model, info["target"], info["scale"], name)
    dm = ca.DM(x)
    rows["CasADi Function (MX) from Python"] = best_per_call(lambda: function(dm), calls // 20, repeats)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer calls and repeats")
    parser.add_argument("--calls", type=int, default=20000, help="calls a timing (C loop; the others take fewer)")
    parser.add_argument("--repeats", type=int, default=7, help="timings a row (the best is kept)")
    args = parser.parse_args()
    calls, repeats = (4000, 3) if args.quick else (args.calls, args.repeats)
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="bench-export-") as tmp:
        results = {n: bench_dim(n, calls, repeats, Path(tmp)) for n in (2, 3)}
    load_after = os.getloadavg()
    print(f"\nREF + DS (2 x 200, tanh), one state a call, f + V + gradV + Vdot; us per call (best of {repeats})")
    print(f"load average before {load_before[0]:.2f}, after {load_after[0]:.2f} ({os.cpu_count()} CPUs)\n")
    print("| | 2-D | 3-D |")
    print("|---|---:|---:|")
    for row in results[2]:
        print(f"| {row} | {results[2][row]:.2f} | {results[3][row]:.2f} |")
    for n in (2, 3):
        r = results[n]
        print(
            f"\n{n}-D: torch / C (-O3, C-side loop) = "
            f"{r['torch, model.terms (1 thread)'] / r['C export, C-side loop, -O3']:.0f}x; "
            "torch / C (-O3 -march=native) = "
            f"{r['torch, model.terms (1 thread)'] / r['C export, C-side loop, -O3 -march=native']:.0f}x"
        )


if __name__ == "__main__":
    main()
