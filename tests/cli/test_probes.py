"""Command-line probes of issue #25: each bad input ends in one line that names the problem
and the fix (exit status 2, before any long work), or the command does the right thing.

Each test plants one probe class: a run file with a wrong ``target`` / ``scale``; an
``r_min`` larger than the box; data too large for memory; data too small for float64; a
directory as ``--data``; unreadable numbers; a 100-demo error; an outlier; a dash-leading
``--box``; an unknown curated set; counts beyond what fits; a high-dimensional audit grid;
control characters in a file's name. Most run in-process (``lyapcert.cli.main``) on a
4-unit model with a tiny audit budget.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from lyapcert.cli import build_parser, main
from lyapcert.cli.audit import demos_for_run, domain_for_run
from lyapcert.dynamics import StableDynamics
from lyapcert.energies import make
from lyapcert.errors import InvalidInputError
from lyapcert.verify import audit

QUICK = ["--budget", "100", "--top-k", "0", "--random-starts", "0", "--no-figure"]
FIT = ["--epochs", "1", "--hidden", "4", "--polish-iterations", "0", "--no-figure", "--quiet"]


def saved_run(folder, **extra):
    """A 2-D run holding a 4-unit QF model and ``extra`` (scale, target, data box by default)."""
    info = {"data": "my_paths", "scale": 2.0, "target": [0.5, -0.5], "data_box": {"lo": [-1.0, -1.0], "hi": [1.0, 1.0]}}
    info.update(extra)
    StableDynamics(make("qf", 2), hidden=(4,)).save(folder / "model.pt", extra=info)
    return folder


def converging(L=2, T=40, n=2, size=1.0):
    """``(L, T, n)`` demos spiralling into the origin, and their times."""
    t = np.linspace(0.0, 1.0, T)[:, None]
    demo = np.hstack([np.cos(3 * t) * (1 - t), np.sin(2 * t) * (1 - t)] + [1 - t] * (n - 2)) * size
    return np.stack([demo * (1 - 0.1 * k) for k in range(L)]), np.linspace(0.0, 1.0, T)


def one_line_error(capsys, command: str) -> str:
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith(f"lyapcert {command}: error: "), err
    return err


# ------------------------------------------------------------------ the run's frame
@pytest.mark.parametrize("extra, fragment", [
    ({"target": [1.0, 2.0, 3.0]}, "'target' must be 2 finite numbers"),
    ({"target": [1.0, 2.0, 3.0], "data": "Snake"}, "'target' must be 2 finite numbers"),  # the LASA path too
    ({"target": [0.0, float("nan")]}, "'target' must be 2 finite numbers"),
    ({"scale": -48.0}, "'scale' must be one finite number > 0"),
    ({"scale": 0.0}, "'scale' must be one finite number > 0"),
    ({"scale": "2"}, "'scale' must be one finite number > 0"),
])
def test_a_run_with_a_wrong_target_or_scale_is_refused_naming_the_file(tmp_path, capsys, extra, fragment):
    """Old: a 3-entry target was replaced by zeros and the audit ran (exit 0); a negative
    scale was blamed on --box ("the audit box needs finite lo < hi")."""
    run = saved_run(tmp_path, **extra)
    assert main(["audit", str(run), *QUICK]) == 2
    err = one_line_error(capsys, "audit")
    assert fragment in err and str(run / "model.pt") in err and "--box" not in err
    assert not (run / "audit.json").exists()


def test_the_figures_read_the_run_frame_by_the_same_rule(tmp_path):
    run = saved_run(tmp_path, target=[1.0, 2.0, 3.0])
    (tmp_path / "demonstrations.npz").write_bytes(b"")  # never read: the frame is refused first
    with pytest.raises(InvalidInputError, match="'target' must be 2"):
        demos_for_run(run, {"data": "Line", "scale": 2.0, "target": [1.0, 2.0, 3.0]}, 2)
    with pytest.raises(InvalidInputError, match="'scale'"):
        domain_for_run({"scale": -1.0}, 2, box=[-1, -1, 1, 1], data_units=True)
    lo, hi, _ = domain_for_run({}, 2, box=[-1, -1, 1, 1], data_units=True)  # no frame: the model's own coordinates
    assert lo.tolist() == [-1, -1] and hi.tolist() == [1, 1]


# ------------------------------------------------------------------ r_min
def test_an_r_min_larger_than_the_box_is_one_line(tmp_path, capsys):
    """Old: CasADi's "Degenerate map operation" traceback from the local searches."""
    run = saved_run(tmp_path)
    assert main(["audit", str(run), "--r-min", "100", "--budget", "100", "--top-k", "1", "--random-starts", "1", "--no-figure"]) == 2
    err = one_line_error(capsys, "audit")
    assert "r-min 100" in err and "radius" in err and "smaller --r-min" in err
    assert main(["audit", str(run), "--certify", "--certify-r-min", "100", *QUICK]) == 2
    err = one_line_error(capsys, "audit")
    assert "--certify-r-min" in err and "radius" in err and not (run / "audit.json").exists()
    box = (np.array([-1.0, -1.0]), np.array([1.0, 1.0]))
    x = ca.SX.sym("x", 2)
    V, f = ca.Function("V", [x], [ca.dot(x, x)]), ca.Function("f", [x], [-x])
    for r_min in (1.5, 1e-300):
        with pytest.raises(InvalidInputError, match="r_min"):
            audit(V, f, domain=box, r_min=r_min, budget=100, top_k=1, random_starts=1)


# ------------------------------------------------------------------ data size and magnitudes
def test_data_larger_than_the_sample_limit_is_refused_before_training(tmp_path, capsys, monkeypatch):
    """Old: no limit; the whole file was read and trained on however large."""
    import lyapcert.cli.common as common

    pos, t = converging(L=3, T=100)
    np.savez(tmp_path / "d.npz", positions=pos, times=t)
    monkeypatch.setattr(common, "MAX_SAMPLES", 50, raising=False)
    trained = []
    monkeypatch.setattr("lyapcert.cli.fit.fit_model", lambda *a, **k: trained.append(1))
    assert main(["fit", "--data", str(tmp_path / "d.npz"), *FIT, "--out", str(tmp_path / "o")]) == 2
    err = one_line_error(capsys, "fit")
    assert "300 samples" in err and "--max-samples 50" in err and "--downsample" in err and not trained
    # the bytes, before the file is read
    assert main(["fit", "--data", str(tmp_path / "d.npz"), "--max-samples", "1", *FIT, "--out", str(tmp_path / "o")]) == 2
    assert "MiB" in one_line_error(capsys, "fit") and not trained


def test_data_too_small_for_float64_names_what_the_cli_user_can_do(tmp_path, capsys):
    """Old: "every sample coincides with the target ... pass scale=" (no such CLI option)."""
    pos, t = converging()
    np.savez(tmp_path / "tiny.npz", positions=pos * 1e-300, times=t)
    assert main(["fit", "--data", str(tmp_path / "tiny.npz"), *FIT, "--out", str(tmp_path / "o")]) == 2
    err = one_line_error(capsys, "fit")
    assert "smaller length unit" in err and "pass scale=" not in err
    np.savez(tmp_path / "zero.npz", positions=pos * 0.0, times=t)
    assert main(["fit", "--data", str(tmp_path / "zero.npz"), *FIT, "--out", str(tmp_path / "o")]) == 2
    assert "'scale' entry in the .npz file" in one_line_error(capsys, "fit")


@pytest.mark.parametrize("where", ["velocities", "positions"])
def test_an_outlier_is_named_up_front(tmp_path, capsys, where):
    """Old: a velocity of 1e149 trained to a loss of 1e295 and exited 1 without a word."""
    pos, t = converging()
    vel = np.gradient(pos, t, axis=1)
    (vel if where == "velocities" else pos)[1, 7, 0] = 1e149
    np.savez(tmp_path / "o.npz", positions=pos, velocities=vel, times=t)
    assert main(["fit", "--data", str(tmp_path / "o.npz"), *FIT, "--out", str(tmp_path / "o")]) == 2
    err = one_line_error(capsys, "fit")
    assert "demo 1 sample 7: 1e+149" in err and "1 sample(s)" in err


def test_a_hundred_demos_off_target_give_a_short_message_with_the_cli_fix(tmp_path, capsys):
    """Old: a 7 KB line listing every demo, whose fix was a Python call."""
    rng = np.random.default_rng(0)
    pos, t = converging(L=1)
    arrays = {f"positions_{k}": pos[0] + rng.normal(size=2) for k in range(100)}
    np.savez(tmp_path / "h.npz", **arrays, **{f"times_{k}": t for k in range(100)})
    assert main(["fit", "--data", str(tmp_path / "h.npz"), *FIT, "--out", str(tmp_path / "o")]) == 2
    err = one_line_error(capsys, "fit")
    assert len(err) < 1000 and "100 of 100" in err and "(97 more)" in err
    tol = float(err.split("--target-tol ")[-1].split()[0])
    assert main(["fit", "--data", str(tmp_path / "h.npz"), "--target-tol", str(tol), "--max-samples", "10",
                 *FIT, "--out", str(tmp_path / "o")]) == 2  # the suggested tolerance is accepted: the next check speaks
    assert "--max-samples 10" in one_line_error(capsys, "fit")


def test_a_directory_as_data_says_it_is_a_directory(tmp_path, capsys):
    for folder in (tmp_path / "runs", tmp_path / "d.npz"):
        folder.mkdir()
        assert main(["fit", "--data", str(folder), "--dt", "0.1", *FIT, "--out", str(tmp_path / "o")]) == 2
        err = one_line_error(capsys, "fit")
        assert "is a directory" in err and ".npz or .csv file" in err and "no such file" not in err


@pytest.mark.parametrize("command", ["fit", "diagnose"])
def test_an_out_under_a_file_is_refused_before_any_work(tmp_path, capsys, command, monkeypatch):
    """Old: diagnose ended in a NotADirectoryError traceback; fit trained, then failed to write."""
    (tmp_path / "f").write_text("x")
    trained = []
    monkeypatch.setattr("lyapcert.cli.fit.fit_model", lambda *a, **k: trained.append(1))
    argv = [command, "--shape", "Line", *(FIT if command == "fit" else []), "--out", str(tmp_path / "f" / "sub")]
    assert main(argv) == 2
    assert "is an existing file, so no directory can be made under it" in one_line_error(capsys, command) and not trained


def test_a_run_written_into_the_current_directory(tmp_path, capsys, monkeypatch):
    """Old: ``lyapcert fit --out .`` trained, then ``ValueError: PosixPath('.') has an empty name``."""
    monkeypatch.chdir(tmp_path)
    assert main(["fit", "--shape", "Line", "--downsample", "50", *FIT, "--out", "."]) in (0, 1)
    assert (tmp_path / "model.pt").is_file() and not list(tmp_path.glob(".*tmp*"))


# ------------------------------------------------------------------ printing
@pytest.mark.parametrize("value, text", [(3.08661234, "3.0866"), (2.18, "2.1800"), (1.234e137, "1.234e+137"),
                                         (4.2e-9, "4.2e-09"), (0.0, "0.0000"), (12345678.9, "1.235e+07")])
def test_values_print_readably(value, text):
    """Old: ``f"{v:.4f}"``: 141 digits for 1e137, ``0.0000`` for 4e-9."""
    from lyapcert.cli.common import readable

    assert readable(value) == text


def test_control_characters_of_a_name_never_reach_the_terminal(tmp_path, capsys):
    pos, t = converging()
    np.savez(tmp_path / "c.npz", positions=pos, times=t, name=np.array("evil\x1b[31mRED\x07\r\nx"))
    assert main(["diagnose", "--data", str(tmp_path / "c.npz"), "--out", str(tmp_path / "o")]) == 0
    out = capsys.readouterr().out
    assert "evil\\x1b[31mRED\\x07\\x0d\\x0ax" in out and "\x1b" not in out and "\x07" not in out
    np.savez(tmp_path / "u.npz", positions=pos, times=t, units=np.array("m\x1b[2J"))
    assert main(["diagnose", "--data", str(tmp_path / "u.npz"), "--out", str(tmp_path / "o")]) == 2
    err = one_line_error(capsys, "diagnose")
    assert "printable" in err and "\x1b" not in err  # the error line is escaped too


# ------------------------------------------------------------------ the parsers
def test_a_box_starting_with_a_minus_sign_is_accepted_and_the_help_says_how(tmp_path, capsys):
    """Old: ``--box -1,-1,1,1`` was "expected one argument"."""
    run = saved_run(tmp_path)
    assert main(["audit", str(run), "--box", "-1,-1,1,1", *QUICK]) == 0
    assert "audit box: --box" in capsys.readouterr().out
    assert "--box=-1,-1,1,1" in build_parser()._subparsers._group_actions[0].choices["audit"].format_help()


def test_data_units_without_a_box_is_refused(tmp_path, capsys):
    """Old: ``--data-units`` without ``--box`` was ignored and the audit ran (exit 0)."""
    assert main(["audit", str(saved_run(tmp_path)), "--data-units", *QUICK]) == 2
    assert "no --box was given" in one_line_error(capsys, "audit") and not (tmp_path / "audit.json").exists()


def test_an_unknown_curated_set_lists_the_curated_names(tmp_path, capsys):
    assert main(["fit", "--curated", "hooks", "--out", str(tmp_path / "o")]) == 2
    err = one_line_error(capsys, "fit")
    assert "'hook'" in err and "'loop_out'" in err and "Snake" not in err


@pytest.mark.parametrize("argv", [
    ["fit", "--epochs", str(10**23)], ["fit", "--threads", str(10**11)], ["fit", "--restarts", str(10**11)],
    ["fit", "--seed", str(10**23)], ["fit", "--hidden", "100000"], ["audit", "RUN", "--seed", "-1"],
    ["audit", "RUN", "--budget", str(10**11)], ["audit", "RUN", "--random-starts", str(10**11)],
    ["audit", "RUN", "--max-iter", str(10**14)], ["bench", "--seeds", str(10**14)], ["bench", "--seeds", "0,-5"],
    ["fit", "--energy-option", "terms=100000000000"], ["fit", "--energy-option", "hidden=[10,100000000]"],
    ["fit", "--hidden", "4000,4000"], ["bench", "--hidden", "1000," * 20], ["bench", "--workers", "100000"],
    ["export", "RUN", "--check-points", str(10**8)],
])
def test_counts_beyond_what_fits_are_usage_errors(argv, capsys):
    """Old: accepted, then a traceback (overflow, MemoryError) or a run without end."""
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "got" in err and "error: argument" in err


def test_every_command_documents_its_exit_statuses():
    sub = build_parser()._subparsers._group_actions[0].choices
    for name, parser in sub.items():
        text = " ".join(parser.format_help().split())
        assert "Exit status: 0" in text and "2 a usage or input error" in text and "130 interrupted" in text, name
    assert "1 a counterexample was found" in " ".join(sub["audit"].format_help().split())


# ------------------------------------------------------------------ high-dimensional audits
def test_a_12d_audit_fills_its_budget_with_sobol_points_and_says_so():
    """Old: 100 000 points in 12-D became the 4096 box corners without a word."""
    n = 12
    x = ca.SX.sym("x", n)
    V, f = ca.Function("V", [x], [ca.dot(x, x)]), ca.Function("f", [x], [-x])
    box = (-np.ones(n), np.ones(n))
    rep = audit(V, f, domain=box, budget=3000, top_k=1, random_starts=1, seed=3, sphere_samples=50, far_directions=50)
    g = rep.grid
    assert g["sampling"] == "sobol" and g["points"] == 3000 and g["seed"] == 3
    rep_points = audit_points(box, 3000, 3)
    assert np.mean(np.isclose(np.abs(rep_points), 1.0).all(axis=1)) == 0  # no box corner among them
    assert len({tuple(p) for p in rep_points.round(12)}) == 3000
    assert "Sobol" in rep.to_text() and any("Sobol" in note for note in rep.notes)
    assert audit_points(box, 3000, 3).tolist() == rep_points.tolist()  # the seed fixes the points
    x = ca.SX.sym("x", 3)
    V, f = ca.Function("V", [x], [ca.dot(x, x)]), ca.Function("f", [x], [-x])
    low = audit(V, f, domain=(-np.ones(3), np.ones(3)), budget=1000, top_k=0, random_starts=0)
    assert low.grid["sampling"] == "grid" and low.grid["resolution"] == [10, 10, 10]


def audit_points(box, budget, seed):
    from lyapcert.verify.falsify.points import grid_points

    return grid_points(box[0], box[1], budget, seed)[0]


# ------------------------------------------------------------------ energy options that size memory
def test_an_energy_option_beyond_memory_is_one_line_naming_the_option_and_its_limit(tmp_path, capsys, monkeypatch):
    """Old: the CLI's generic cap (10 000) let ``degree=1000`` through and the fit hung building
    the monomials; ``degree=28`` (1.1e7 entries) was built and trained."""
    trained = []
    monkeypatch.setattr("lyapcert.cli.fit.fit_model", lambda *a, **k: trained.append(1))
    for degree in (28, 1000):
        argv = ["fit", "--shape", "Line", "--energy", "sos", "--energy-option", f"degree={degree}", *FIT,
                "--out", str(tmp_path / "o")]
        assert main(argv) == 2
        err = one_line_error(capsys, "fit")
        assert f"option 'degree' of 'sos' in 2-D is at most 27 (M = C(n+d, d) - 1 monomials" in err and f"got {degree}" in err
    assert not trained


# ------------------------------------------------------------------ matplotlib's backend
@pytest.fixture
def restore_backend():
    import matplotlib

    before = matplotlib.get_backend()
    yield
    matplotlib.use(before)


def test_main_in_process_keeps_the_callers_backend(tmp_path, restore_backend):
    """Old: ``matplotlib.use("Agg")`` in fit/audit/diagnose switched a Jupyter kernel away from
    its inline backend, and every later figure of the notebook vanished."""
    import matplotlib

    matplotlib.use("svg")
    assert main(["diagnose", "--shape", "Line", "--out", str(tmp_path / "d")]) == 0
    assert matplotlib.get_backend() == "svg" and (tmp_path / "d" / "alignment_map.png").is_file()
    run = saved_run(tmp_path)
    assert main(["audit", str(run), *QUICK, "--out", str(tmp_path / "a")]) in (0, 1)
    assert matplotlib.get_backend() == "svg"


def test_the_lyapcert_program_draws_with_agg(tmp_path, monkeypatch, restore_backend):
    """As the program (``main()`` reading sys.argv: the console script, ``python -m lyapcert.cli``)
    the figures go to files through Agg, whatever backend a matplotlibrc names."""
    import matplotlib

    matplotlib.use("svg")
    monkeypatch.setattr("sys.argv", ["lyapcert", "diagnose", "--shape", "Line", "--out", str(tmp_path / "d")])
    assert main() == 0
    assert matplotlib.get_backend().lower() == "agg" and (tmp_path / "d" / "alignment_map.png").is_file()


# ------------------------------------------------------------------ counts bounded by memory and CPUs
def test_workers_beyond_a_multiple_of_the_cpus_are_a_usage_error(capsys):
    """Old: ``--workers`` took up to 10^9 (a sweep that forks a million torch processes)."""
    import os

    from lyapcert.cli.common import WORKERS_PER_CPU

    most = WORKERS_PER_CPU * (os.cpu_count() or 1)
    assert build_parser().parse_args(["bench", "--workers", str(most)]).workers == most
    with pytest.raises(SystemExit):
        build_parser().parse_args(["bench", "--workers", str(most + 1)])
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and f"[1, {most}]" in err and f"the {os.cpu_count()} CPUs" in err


def test_check_points_beyond_memory_are_refused_before_any_work(tmp_path, capsys, monkeypatch):
    """Old: ``--check-points`` took up to 10^9 (the check's arrays: 10^9 x 2-D states, f, gradV
    of the artefact and the model, ~200 GB) and began exporting."""
    from lyapcert.cli.export import CHECK_BYTES

    exported = []
    monkeypatch.setattr("lyapcert.cli.export.export_run", lambda *a, **k: exported.append(1))
    run = saved_run(tmp_path)
    per_point = (6 * 2 + 4 + 2 * 4) * 8
    assert main(["export", str(run), "--check-points", str(CHECK_BYTES // per_point + 1)]) == 2
    err = one_line_error(capsys, "export")
    assert f"give at most --check-points {CHECK_BYTES // per_point}" in err and "GiB" in err
    with pytest.raises(SystemExit):
        build_parser().parse_args(["export", str(run), "--check-points", str(10**8)])
    assert "(memory)" in capsys.readouterr().err and not exported
