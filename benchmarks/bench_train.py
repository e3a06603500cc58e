"""Benchmark: 1000 epochs of REF + stable DS training on one LASA shape, variants side by side.

    python benchmarks/bench_train.py                 # Snake, 1000 epochs, 3 interleaved repeats
    python benchmarks/bench_train.py --epochs 200 --repeats 5

Each variant trains the same model from the same seed for ``--epochs`` epochs (full batch,
7 demos at 1:5 downsampling = 1400 points, float64). Variants are run interleaved, ``repeats``
times, and the *minimum* and median wall times are reported, since this machine is noisy.

Variants:
* ``plain``     -- gradV by autograd with ``create_graph=True`` (double backward), plain Adam.
* ``closed``    -- gradV in closed form (``grad_method="auto"``), plain Adam.
* ``lyapcert``  -- what ``fit_joint`` does by default: closed-form gradV and fused Adam, with
                   denormals flushed to zero during training.
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

from lyapcert.data import load_lasa
from lyapcert.energies import make
from lyapcert.dynamics import StableDynamics
from lyapcert.train import fit_joint


def plain_fit(model, X, V, epochs):
    x = torch.as_tensor(X)
    v = torch.as_tensor(V)
    opt = torch.optim.Adam(model.parameters(), lr=0.01)
    for _ in range(epochs):
        opt.zero_grad()
        loss = torch.mean((model(x, create_graph=True) - v) ** 2)
        loss.backward()
        opt.step()
    return float(loss)


def run(variant: str, X, V, epochs: int, energy: str, seed: int = 0) -> tuple[float, float]:
    torch.manual_seed(seed)
    grad_method = "autograd" if variant == "plain" else "auto"
    model = StableDynamics(make(energy, X.shape[1]), grad_method=grad_method)
    start = time.perf_counter()
    if variant == "lyapcert":
        loss = fit_joint(model, X, V, epochs=epochs, progress=False).final_loss
    else:
        loss = plain_fit(model, X, V, epochs)
    return time.perf_counter() - start, loss


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--shape", default="Snake")
    parser.add_argument("--energy", default="ref")
    parser.add_argument("--epochs", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--variants", default="plain,closed,lyapcert")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    demos = load_lasa(args.shape, downsample=5)
    X, V = demos.stacked(scaled=True)
    variants = args.variants.split(",")
    times: dict[str, list[float]] = {v: [] for v in variants}
    losses: dict[str, float] = {}
    print(f"{args.shape}: {X.shape[0]} points, dim {X.shape[1]}, energy {args.energy}, {args.epochs} epochs, "
          f"float64, torch {torch.__version__}, {torch.get_num_threads()} threads")
    for rep in range(args.repeats):
        for v in variants:
            t, loss = run(v, X, V, args.epochs, args.energy)
            times[v].append(t)
            losses[v] = loss
            print(f"  repeat {rep}: {v:9s} {t:7.2f} s  (final loss {loss:.6g})", flush=True)
    print(f"\n{'variant':10s} {'min s':>8s} {'median s':>9s} {'s / 1000 epochs (min)':>22s}  final loss")
    for v in variants:
        mn, md = min(times[v]), statistics.median(times[v])
        print(f"{v:10s} {mn:8.2f} {md:9.2f} {mn * 1000 / args.epochs:22.2f}  {losses[v]:.6g}")


if __name__ == "__main__":
    main()
