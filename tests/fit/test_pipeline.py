"""The fit-method checks of lyapcert.fit.pipeline: an unsupported method lists the supported
ones, and every family learns with every method it supports."""

from __future__ import annotations

import numpy as np
import pytest

from lyapcert.cli import main
from lyapcert.data import load_lasa
from lyapcert.energies import family, names
from lyapcert.errors import MissingCapabilityError, UnknownNameError
from lyapcert.fit.pipeline import check_fit_method, fit_model


def test_unsupported_fit_method_lists_the_supported_ones(tmp_path, capsys):
    with pytest.raises(MissingCapabilityError, match=r"supports \['joint', 'energy-first'\]"):
        check_fit_method("ref", "convex")
    with pytest.raises(UnknownNameError, match=r"unknown fit method 'sdp'; expected one of \['joint', 'energy-first', 'convex'\]"):
        check_fit_method("qf", "sdp")
    assert main(["fit", "--energy", "ref", "--fit", "convex", "--out", str(tmp_path)]) == 2
    assert "supports ['joint', 'energy-first']" in capsys.readouterr().err


@pytest.mark.parametrize("name", [n for n in names() if n != "ref_paper"])
def test_every_family_learns_with_every_method_it_supports(name):
    demos = load_lasa("Line", downsample=25)
    X, Xdot = demos.stacked()
    for method in family(name).fit_methods:
        run = fit_model(demos, name, fit=method, energy_iterations=15, epochs=10,
                        field_options={"hidden": [16, 16]}, progress=False)
        history = run.fit.loss_history
        assert np.isfinite(history).all() and history[-1] < history[0], (name, method)
        assert np.isfinite(run.v_rmse) and len(run.rollouts.paths) == demos.n_demos
