"""Full-size runs, marked slow (``python -m pytest -m slow``; the default run deselects them).

The default suite trains at CI size; these hold the defaults themselves to what the README
and the committed results say: the quick start's fit of LASA Snake reproduces it, below the
paper's Table II velocity error, and its certificate is proved on the box and on all of R^n.
"""

from __future__ import annotations

import math

import pytest

from lyapcert.data import load_lasa
from lyapcert.fit import fit_model
from lyapcert.verify import certify, certify_global, domain_from_demos

pytestmark = pytest.mark.slow

PAPER_SNAKE_VRMSE_PER_COORDINATE = 2.46  # Table II, REF


def test_the_default_fit_of_snake_reproduces_it_and_is_proved():
    demos = load_lasa("Snake")
    run = fit_model(demos, "ref", seed=0, progress=False)
    assert run.rollouts.all_converged
    assert run.v_rmse / math.sqrt(2) < PAPER_SNAKE_VRMSE_PER_COORDINATE
    assert run.fit.convergence["samples"] == 2 * demos.n_samples  # the tube is in the default objective
    box = certify(run.model.energy, run.model, domain=domain_from_demos(demos), time_limit=60)
    assert box.certified, box.verdict
    proof = certify_global(run.model, time_limit=60)
    assert proof.proved, proof.verdict


def test_the_paper_loop_is_still_available_and_stable():
    demos = load_lasa("Leaf_2")
    run = fit_model(demos, "ref", seed=0, progress=False, trainer="adam")
    assert run.fit.convergence is None or "adam" not in (run.fit.convergence or {})
    assert len(run.fit.loss_history) == 1000 and run.rollouts.all_converged
