"""Benchmark: 1000 epochs of REF + stable DS training on one LASA shape, variants side by side.

    python benchmarks/bench_train.py                 # Snake, 1000 epochs, 3 interleaved repeats
    python benchmarks/bench_train.py --epochs 200 --repeats 5

Each variant trains the same model from the same seed for ``--epochs`` epochs (full batch,
7 demos at 1:5 downsampling = 1400 points, float64), each run in a fresh Python process (so
that no process-wide setting of one variant helps another). Variants are run interleaved,
``repeats`` times, and the *minimum* and median wall times are reported, since this machine
is noisy.

Variants:
* ``plain``     -- gradV by autograd with ``create_graph=True`` (double backward), plain Adam.
* ``closed``    -- gradV in closed form (``grad_method="auto"``), plain Adam.
* ``lyapcert``  -- what ``fit_joint`` does by default: closed-form gradV, lyapcert.fit.adam.Adam
                   (PyTorch's fused Adam kernel without torch.optim's ~1 s import),
                   denormals flushed to zero and freed memory kept for reuse.
* ``lyapcert-relu`` -- the same with a ReLU (instead of tanh) hidden activation in ``o``.
* ``converged`` -- the default trainer of ``fit_model`` (``lyapcert.fit.fit_converged`` with
                   its default ``TrainSettings``: 600 Adam epochs in float32 on the samples and
                   their corrective tube, the correction term, the best iterate, 150 L-BFGS
                   iterations in float64); ``--epochs`` does not apply to it.
                   Its "final loss" is the kept (best) iterate's. The issue's budget: at most
                   1.0x the ``plain`` loop of 1000 epochs, measured in the same run.
* ``converged-notube`` -- the same without the corrective tube (``tube_copies=0``): the
                   objective is Eq. 2's on the 1400 demonstration points alone.
* ``converged-float64`` -- the default with its Adam stage in float64 too (``adam_dtype``).
* ``frozen-energy`` -- a lower bound, not a way to train: ``V`` and ``gradV`` are still
                   computed every epoch, but without a graph, and only ``o`` is trained
                   (``fit_joint(train_energy=False)``). No implementation of the joint
                   epoch can be faster than this one plus the cost of REF's backward.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time

import torch

from lyapcert.data import load_lasa
from lyapcert.dynamics import StableDynamics
from lyapcert.energies import make
from lyapcert.fit.converge import TrainSettings, fit_converged
from lyapcert.fit.joint import fit_joint


def plain_fit(model, X, V, epochs):
    """The straightforward loop: autograd through gradV, default Adam, nothing tuned."""
    x = torch.as_tensor(X)
    v = torch.as_tensor(V)
    opt = torch.optim.Adam(model.parameters(), lr=0.01)
    for _ in range(epochs):
        opt.zero_grad()
        loss = torch.mean((model(x, create_graph=True) - v) ** 2)
        loss.backward()
        opt.step()
    return float(loss.detach())


def run(variant: str, X, V, epochs: int, energy: str, seed: int = 0) -> tuple[float, float]:
    torch.manual_seed(seed)
    grad_method = "autograd" if variant == "plain" else "auto"
    activation = "relu" if variant.endswith("-relu") else "tanh"
    model = StableDynamics(make(energy, X.shape[1]), grad_method=grad_method, activation=activation)
    start = time.perf_counter()
    if variant == "converged":
        loss = fit_converged(model, X, V, progress=False, seed=seed).best_loss
    elif variant == "converged-notube":
        loss = fit_converged(model, X, V, TrainSettings(tube_copies=0), progress=False, seed=seed).best_loss
    elif variant == "converged-float64":
        loss = fit_converged(model, X, V, TrainSettings(adam_dtype="float64"), progress=False, seed=seed).best_loss
    elif variant.startswith("lyapcert"):
        loss = fit_joint(model, X, V, epochs=epochs, progress=False).final_loss
    elif variant == "frozen-energy":
        loss = fit_joint(model, X, V, epochs=epochs, progress=False, train_energy=False).final_loss
    else:
        loss = plain_fit(model, X, V, epochs)
    return time.perf_counter() - start, loss


def worker(variant: str, shape: str, energy: str, epochs: int, threads: int | None) -> None:
    if threads:
        torch.set_num_threads(threads)
    X, V = load_lasa(shape, downsample=5).stacked(scaled=True)
    seconds, loss = run(variant, X, V, epochs, energy)
    print(json.dumps({"seconds": seconds, "loss": loss, "points": X.shape[0], "threads": torch.get_num_threads()}))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--shape", default="Snake")
    parser.add_argument("--energy", default="ref")
    parser.add_argument("--epochs", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--variants", default="plain,closed,lyapcert")
    parser.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        worker(args.worker, args.shape, args.energy, args.epochs, args.threads)
        return
    variants = args.variants.split(",")
    times: dict[str, list[float]] = {v: [] for v in variants}
    losses: dict[str, float] = {}
    print(f"{args.shape}, energy {args.energy}, {args.epochs} epochs, float64, torch {torch.__version__}")
    for rep in range(args.repeats):
        for v in variants:
            cmd = [
                sys.executable,
                __file__,
                "--worker",
                v,
                "--shape",
                args.shape,
                "--energy",
                args.energy,
                "--epochs",
                str(args.epochs),
            ] + (["--threads", str(args.threads)] if args.threads else [])
            out = json.loads(
                subprocess.run(cmd, check=True, capture_output=True, text=True).stdout.strip().splitlines()[-1]
            )
            times[v].append(out["seconds"])
            losses[v] = out["loss"]
            print(
                f"  repeat {rep}: {v:13s} {out['seconds']:7.2f} s  ({out['points']} points, {out['threads']} threads, "
                f"final loss {out['loss']:.6g})",
                flush=True,
            )
    print("\n| variant | min s | median s | s per 1000 epochs (min) | final loss |\n|---|---|---|---|---|")
    for v in variants:
        mn, md = min(times[v]), statistics.median(times[v])
        print(f"| {v} | {mn:.2f} | {md:.2f} | {mn * 1000 / args.epochs:.2f} | {losses[v]:.6g} |")


if __name__ == "__main__":
    main()
