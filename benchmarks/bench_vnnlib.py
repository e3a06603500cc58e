"""``lyapcert verify-onnx`` on the issue's target: a 6-D closed-loop ONNX network with VNN-LIB sub-box properties.

    python benchmarks/bench_vnnlib.py                  # every property, float64 and float32 networks
    python benchmarks/bench_vnnlib.py --out DIR        # also keep the .onnx and .vnnlib files in DIR
    python benchmarks/bench_vnnlib.py --timeout 200    # the issue's bound (the default)

The network (``tests/verify/vnnlib/closed_loop.py``): a ReLU controller, ``p' = v``,
``v' = -sin(p) + u``, one Euler step (dt = 0.05), ``V = x^T P x`` from the discrete Lyapunov
equation of the linearisation; outputs ``Y_0 = V(x+) - V(x)`` and ``Y_1 = V(x)``. Each property
is the unsafe set of VNN-COMP's convention (``sat``: a counterexample exists): the decrease
``V(x+) - V(x) <= -0.001`` fails somewhere on a box away from the origin (expected ``unsat``), or
on boxes where it does fail (expected ``sat``). The table gives the answer and the wall time of
each (reading the files included), with the load average of this shared 2-core machine.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

DECREASE = "(assert (>= Y_0 -0.001))"
#: name -> (lo, hi, unsafe output condition, expected answer)
PROPERTIES = {
    "p1 in [0.5, 1], rest [-1, 1]": ([0.5] + [-1] * 5, [1] * 6, DECREASE, "unsat"),
    "v1 in [-1, -0.5], rest [-1, 1]": ([-1] * 6, [1] * 3 + [-0.5, 1, 1], DECREASE, "unsat"),
    "p3 in [0.25, 0.5], rest [-0.5, 0.5]": ([-0.5, -0.5, 0.25, -0.5, -0.5, -0.5], [0.5] * 6, DECREASE, "unsat"),
    "[0.3, 0.6]^3 x [-0.3, 0.3]^3, or V <= 0": (
        [0.3] * 3 + [-0.3] * 3,
        [0.6] * 3 + [0.3] * 3,
        "(assert (or (and (>= Y_0 -0.001)) (and (<= Y_1 0.0))))",
        "unsat",
    ),
    "[-1, 1]^6 (holds the origin)": ([-1] * 6, [1] * 6, DECREASE, "sat"),
    "p1 in [0.1, 0.2], rest [-0.05, 0.05]": ([0.1] + [-0.05] * 5, [0.2] + [0.05] * 5, DECREASE, "sat"),
    "p1 in [0.5, 1], decrease by 0.2": ([0.5] + [-1] * 5, [1] * 6, "(assert (>= Y_0 -0.2))", "sat"),
}


def main() -> int:
    import torch

    from lyapcert.verify.vnnlib.proof import verify_onnx
    from tests.verify.vnnlib.closed_loop import box_property, closed_loop_onnx

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--timeout", type=float, default=200.0)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    out = args.out or Path(tempfile.mkdtemp(prefix="bench_vnnlib_"))
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(1)
    print(f"load average at the start: {os.getloadavg()[0]:.1f}; timeout {args.timeout:g} s\n")
    print("| network | property | expected | answer | seconds | boxes | load |")
    print("|---|---|---|---|---|---|---|")
    wrong = 0
    for dtype in (torch.float64, torch.float32):
        model = out / f"closed_loop_{str(dtype)[6:]}.onnx"
        model.write_bytes(closed_loop_onnx(dtype))
        for k, (name, (lo, hi, unsafe, expected)) in enumerate(PROPERTIES.items()):
            prop = out / f"prop_{k}.vnnlib"
            prop.write_text(box_property(lo, hi, unsafe))
            t = time.monotonic()
            res = verify_onnx(model, prop, timeout=args.timeout)
            seconds = time.monotonic() - t
            wrong += res.status in ("sat", "unsat") and res.status != expected
            print(
                f"| {str(dtype)[6:]} | {name} | {expected} | {res.status} | {seconds:.1f} | {res.boxes} | "
                f"{os.getloadavg()[0]:.1f} |",
                flush=True,
            )
    print(f"\nfiles in {out}")
    return 1 if wrong else 0


if __name__ == "__main__":
    raise SystemExit(main())
