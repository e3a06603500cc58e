"""One learned motion end to end: build, train, reproduce, measure, save.

:func:`fit_model` is what ``lyapcert fit`` runs, and what a notebook calls::

    demos = lyapcert.load_lasa("Snake")
    run = lyapcert.fit_model(demos, energy="ref", epochs=1000, seed=0)
    run.v_rmse, run.rollouts.all_converged
    run.save("runs/snake")
"""

from __future__ import annotations

import contextlib
import dataclasses
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ..analysis.metrics import velocity_rmse
from ..data import Demonstrations
from ..dynamics import StableDynamics, load_model
from ..energies import family, make
from ..errors import InvalidInputError, MissingCapabilityError, UnknownNameError
from ..rollout import Rollouts, rollout
from ..run import Run
from .alignment import fit_energy_alignment
from .converge import TrainSettings, fit_converged
from .convex import fit_convex
from .joint import FitResult, fit_joint


@dataclasses.dataclass(frozen=True)
class RolloutSettings:
    """How reproductions are integrated, in training coordinates (target at 0).

    ``dt = None`` uses the demonstrations' mean sampling interval; the horizon is
    ``horizon_factor`` times the longest demonstration; ``tol`` is relative to the data
    scale (the distance of the farthest sample from the target).

    The default horizon is generous (20x): near the target the learned fields can be slow
    (the guaranteed decrease is only ``Vdot <= -rho = -0.1 V``), and a reproduction that
    takes 10x the demonstration's time to settle still converges; how long each one took is
    reported separately (``Rollouts.time_to_target``, ``reach_time_ratio`` in summaries).
    """

    dt: float | None = None
    horizon_factor: float = 20.0
    tol: float = 1e-2

    def resolve(self, demos: Demonstrations) -> dict[str, float]:
        steps = [np.diff(t).mean() for t in demos.times]
        dt = float(self.dt) if self.dt is not None else float(np.mean(steps))
        return {"dt": dt, "t_max": float(self.horizon_factor * demos.durations.max()), "tol": float(self.tol)}


@dataclasses.dataclass
class FittedModel:
    """A trained model with its data, training history, rollouts and metrics."""

    model: StableDynamics
    demos: Demonstrations
    fit: FitResult | None
    rollouts: Rollouts
    v_rmse: float
    info: dict[str, Any]

    def field_data_units(self, x: np.ndarray) -> np.ndarray:
        """The learned field in the data's units: ``scale * f_s((x - target) / scale)``."""
        xs = torch.as_tensor(self.demos.to_scaled(x), dtype=self.model.dtype)
        return self.demos.velocity_from_scaled(self.model(xs).numpy())

    @property
    def reach_time_ratio(self) -> np.ndarray:
        """``(L,)`` time each reproduction took to reach the target over its demonstration's
        duration (NaN where it did not converge); rollouts start at the demonstrations' starts."""
        return self.rollouts.time_to_target / np.asarray(self.demos.durations, dtype=float)

    def summary(self) -> dict[str, Any]:
        """JSON-ready metrics and settings."""
        return {
            **self.info,
            "v_rmse": self.v_rmse,
            "all_converged": self.rollouts.all_converged,
            "converged": self.rollouts.converged.tolist(),
            "reach_time_ratio": [None if not np.isfinite(v) else float(v) for v in self.reach_time_ratio],
            "final_distance_data_units": (self.rollouts.final_distance * self.demos.scale).tolist(),
            "final_loss": self.fit.final_loss if self.fit else None,
            "best_loss": self.fit.best_loss if self.fit else None,
            "convergence": self.fit.convergence if self.fit else None,
            "train_seconds": self.fit.seconds if self.fit else None,
        }

    def save(
        self, out_dir: str | Path, figure: bool = True, figure_formats: Any = None, *, overwrite: bool = False
    ) -> dict[str, Path]:
        """Write ``model.pt``, ``summary.json`` (with the model's ``model_sha256``), ``loss.json``,
        the demonstrations (``demonstrations.npz``, :func:`~lyapcert.data.save_npz`: ``lyapcert
        audit`` draws them in its figures) and, with ``figure``, ``field.png``
        (:func:`lyapcert.plotting.field_figure`; or each of ``figure_formats``, such as
        ``"png,pdf"``); returns the paths by kind.

        The run is written by :meth:`lyapcert.Run.save`, as one unit
        (:func:`lyapcert.run.directory.write_run`): into a
        temporary sibling folder, then moved into place, so that an interrupted save leaves the
        old run (or none), not half of the new one. A folder that already holds a run is
        refused unless ``overwrite``; then the old run's reports and exports are removed.

        Raises:
            InvalidInputError: ``out_dir`` holds a run and ``overwrite`` is false.
            FileWriteError: a file cannot be written (the previous run is kept).
        """
        if figure:  # an unknown format is refused before anything is written
            from ..plotting import figure_formats as parse_formats

            figure_formats = parse_formats(figure_formats)
        run = Run.from_model(self.model, self.info, self.demos)
        loss = self.fit.loss_history if self.fit is not None else None
        return run.save(
            out_dir,
            summary=self.summary(),
            loss=loss,
            overwrite=overwrite,
            figures=(lambda out: self._write_figures(out, figure_formats)) if figure else None,
        )

    def _write_figures(self, out: Path, figure_formats: Any) -> dict[str, Path]:
        """The run's figure(s) of the learned field, into the (new, temporary) folder ``out``."""
        from ..plotting import field_figure, save_figure
        from ..plotting.save import figure_paths

        fig = field_figure(self.model, self.demos, self.rollouts)
        return figure_paths(save_figure(fig, out / "field.png", figure_formats))


def data_info(demos: Demonstrations) -> dict[str, Any]:
    return {
        "data": demos.name,
        "units": demos.units,
        "dim": demos.dim,
        "n_demos": demos.n_demos,
        "n_samples": demos.n_samples,
        "scale": float(demos.scale),
        "target": demos.target.tolist(),
        # the samples' extent in model coordinates, so that a run on any data can be audited
        "data_box": {k: v.tolist() for k, v in zip(("lo", "hi"), demos.bounding_box(scaled=True, margin=0.0))},
    }


@contextlib.contextmanager
def seeded(seed: int):
    """Run the block with torch's global RNG seeded, restoring the previous state after."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        yield


def build_model(
    dim: int,
    energy: str = "ref",
    *,
    energy_options: dict[str, Any] | None = None,
    field_options: dict[str, Any] | None = None,
    seed: int = 0,
) -> StableDynamics:
    """A freshly initialised model, reproducible from ``seed``."""
    with seeded(seed):
        V = make(energy, dim, **(energy_options or {}))
        return StableDynamics(V, **(field_options or {}))


def evaluate(
    model: StableDynamics, demos: Demonstrations, settings: RolloutSettings = RolloutSettings()
) -> tuple[Rollouts, float]:
    """Rollouts from every demonstration start and the velocity RMSE in data units."""
    X, Xdot = demos.stacked(scaled=True)
    with torch.no_grad():
        pred = model(torch.as_tensor(X, dtype=model.dtype)).numpy()
    v_rmse = velocity_rmse(demos.velocity_from_scaled(Xdot), demos.velocity_from_scaled(pred))
    ro = rollout(model, demos.starts(scaled=True), dtype=model.dtype, **settings.resolve(demos))
    return ro, v_rmse


#: How :func:`fit_model` minimises the joint loss.
TRAINERS = ("converged", "adam")

#: Every way :func:`fit_model` can learn ``V``; each family declares the ones it supports
#: (``Energy.fit_methods``).
FIT_METHODS = ("joint", "energy-first", "convex")


def check_fit_method(energy: str, fit: str) -> None:
    """Check that the family ``energy`` can be learned with the fit method ``fit``.

    Raises :class:`UnknownNameError` if ``energy`` or ``fit`` is not a known name, and
    :class:`MissingCapabilityError`, listing the methods the family supports, if the family
    does not declare ``fit``.
    """
    supported = family(energy).fit_methods
    if fit not in FIT_METHODS:
        raise UnknownNameError(f"unknown fit method {fit!r}; expected one of {list(FIT_METHODS)}")
    if fit not in supported:
        raise MissingCapabilityError(
            f"energy {energy!r} cannot be learned with fit {fit!r}; it supports {list(supported)}"
        )


def _fit_energy_alone(
    model: StableDynamics, X: np.ndarray, Xdot: np.ndarray, fit: str, iterations: int, progress: bool
) -> dict[str, Any]:
    """Step 1 of the two-step routes (``V`` alone); what it reports. Nothing for ``"joint"``."""
    if fit == "energy-first":
        res = fit_energy_alignment(model.energy, X, Xdot, iterations=iterations, progress=progress)
        return {"energy_fit_seconds": res.seconds, "energy_fit_e2": res.e2}
    if fit == "convex":
        sdp = fit_convex(model.energy, X, Xdot)
        return {
            "energy_fit_seconds": sdp.seconds,
            "sdp_total_slack": sdp.total_slack,
            "sdp_min_eigenvalue": sdp.min_eigenvalue,
        }
    return {}


def fit_model(
    demos: Demonstrations,
    energy: str = "ref",
    *,
    fit: str = "joint",
    energy_options: dict[str, Any] | None = None,
    field_options: dict[str, Any] | None = None,
    epochs: int | None = None,
    lr: float = 0.01,
    energy_iterations: int = 500,
    seed: int = 0,
    progress: bool = True,
    rollout_settings: RolloutSettings = RolloutSettings(),
    trainer: str = "converged",
    train_settings: TrainSettings | None = None,
) -> FittedModel:
    """Train a stable field on ``demos`` and evaluate it.

    ``fit`` is ``"joint"`` (V and o together, Eq. 2), ``"energy-first"`` (V by the alignment
    objective for ``energy_iterations`` iterations, then o with V frozen) or ``"convex"``
    (V by an SDP, then o with V frozen; Gram-form families only).

    ``trainer`` is ``"converged"`` (:func:`~lyapcert.fit.converge.fit_converged`: Adam, a
    nominal term against Eq. 5's dead gradient, the best iterate, a plateau stop and an L-BFGS
    polish; ``epochs`` bounds its Adam stage, default :class:`TrainSettings`'s) or ``"adam"``
    (the paper's loop: ``epochs`` of constant-rate Adam, default 1000, the last iterate kept).
    The converged trainer applies to the joint fit; after a two-step energy fit, ``o`` is
    trained by the Adam loop.
    """
    check_fit_method(energy, fit)
    if trainer not in TRAINERS:
        raise UnknownNameError(f"unknown trainer {trainer!r}; expected one of {list(TRAINERS)}")
    if epochs is not None and (isinstance(epochs, bool) or not isinstance(epochs, (int, np.integer)) or epochs < 1):
        raise InvalidInputError(f"epochs must be an integer >= 1, got {epochs!r}")
    model = build_model(demos.dim, energy, energy_options=energy_options, field_options=field_options, seed=seed)
    X, Xdot = demos.stacked(scaled=True)
    with seeded(seed):
        energy_step = _fit_energy_alone(model, X, Xdot, fit, energy_iterations, progress)
        if trainer == "converged" and fit == "joint":
            ts = train_settings or TrainSettings()
            ts = dataclasses.replace(
                ts,
                lr=lr,
                epochs=ts.epochs if epochs is None else int(epochs),
                lr_final=None if ts.lr_final is None else min(ts.lr_final, lr),
            )
            result = fit_converged(model, X, Xdot, ts, progress=progress, seed=seed)
            epochs = ts.epochs
        else:
            epochs = 1000 if epochs is None else int(epochs)
            result = fit_joint(model, X, Xdot, epochs=epochs, lr=lr, progress=progress, train_energy=fit == "joint")
    start = time.perf_counter()
    ro, v_rmse = evaluate(model, demos, rollout_settings)
    info = {
        **data_info(demos),
        "energy": energy,
        "energy_options": model.energy.config,
        "field_options": model.config,
        "epochs": epochs,
        "lr": lr,
        "seed": seed,
        "fit": fit,
        "trainer": trainer if fit == "joint" else "adam",
        **energy_step,
        "rollout": rollout_settings.resolve(demos),
        "evaluate_seconds": time.perf_counter() - start,
    }
    return FittedModel(model, demos, result, ro, v_rmse, info)


def load_run(path: str | Path, demos: Demonstrations) -> FittedModel:
    """Reload a saved model and re-evaluate it on ``demos``."""
    model, info = load_model(path)
    ro, v_rmse = evaluate(model, demos)
    return FittedModel(model, demos, None, ro, v_rmse, info)
