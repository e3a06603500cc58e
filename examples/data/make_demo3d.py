"""Write ``demo3d.npz`` and its CSV twin ``demo3d.csv`` next to this script.

Three short demonstrations of a 3-D motion to the origin: a decaying spiral about the
z axis while z decays, sampled every 0.1 s for 3 s (31 samples), from three starts::

    p(t) = R(w t) exp(-a t) p0,  with z decaying at rate b instead of a,
    x(t) = p(t) - (t / T) p(T)      (a linear correction, so that x(T) = 0 exactly)

Units: metres and seconds. Values are rounded to 6 significant digits, and the CSV holds
their shortest round-trip decimal form, so both files load to the same numbers.

Run: ``python examples/data/make_demo3d.py``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
STARTS = np.array([[1.0, 0.5, 0.3], [-0.6, 0.9, 0.5], [0.2, -1.0, -0.4]])
DT, T_END = 0.1, 3.0
W, A, B = 1.2, 0.8, 1.1  # turn rate (rad/s), decay rates of (x, y) and z (1/s)


def motion(p0: np.ndarray, t: np.ndarray) -> np.ndarray:
    """``(T, 3)`` positions of the demo starting at ``p0`` at times ``t``."""
    c, s = np.cos(W * t), np.sin(W * t)
    x = np.exp(-A * t) * (c * p0[0] - s * p0[1])
    y = np.exp(-A * t) * (s * p0[0] + c * p0[1])
    z = np.exp(-B * t) * p0[2]
    p = np.stack([x, y, z], axis=1)
    return p - (t / t[-1])[:, None] * p[-1]


def rounded(a: np.ndarray) -> np.ndarray:
    """``a`` rounded to 6 significant digits (exactly representable as a short decimal)."""
    return np.vectorize(lambda v: float(f"{v:.6g}") + 0.0)(a)


def main() -> None:
    t = rounded(np.linspace(0.0, T_END, round(T_END / DT) + 1))
    positions = np.stack([rounded(motion(p0, t)) for p0 in STARTS])
    times = np.stack([t] * len(STARTS))
    np.savez(HERE / "demo3d.npz", positions=positions, times=times)
    lines = ["demo,t,x,y,z"]
    for k, demo in enumerate(positions):
        lines += [",".join([str(k), repr(float(ti))] + [repr(float(v)) for v in row]) for ti, row in zip(t, demo)]
    (HERE / "demo3d.csv").write_text("\n".join(lines) + "\n")
    print(f"wrote {HERE / 'demo3d.npz'} and {HERE / 'demo3d.csv'}: {positions.shape[0]} demos x {positions.shape[1]} samples")


if __name__ == "__main__":
    main()
