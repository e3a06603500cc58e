"""The command line: ``lyapcert fit`` end to end on bundled data, help, errors."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from lyapcert.cli import build_parser, main


def test_fit_writes_model_summary_and_figure(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["fit", "--shape", "Angle", "--energy", "ref", "--epochs", "80", "--downsample", "10",
                 "--hidden", "64,64", "--out", str(out), "--quiet"])
    text = capsys.readouterr().out
    assert "V_rmse = " in text and "all rollouts converged" in text
    summary = json.loads((out / "summary.json").read_text())
    assert summary["energy"] == "ref" and summary["epochs"] == 80 and len(summary["converged"]) == 7
    assert code == (0 if summary["all_converged"] else 1)
    assert (out / "model.pt").exists() and (out / "field.png").stat().st_size > 10_000
    from lyapcert.dynamics import load_model

    model, info = load_model(out)
    assert info["data"] == "Angle" and model.energy.family == "ref"


def test_main_audit_without_argv_reads_the_command_line(monkeypatch, capsys):
    # main_audit(argv=None) handed None to join_number_lists (TypeError) instead of reading sys.argv[1:]
    from lyapcert.cli.audit import main_audit

    monkeypatch.setattr(sys, "argv", ["lyapcert-audit", "--help"])
    with pytest.raises(SystemExit) as exited:
        main_audit()
    assert exited.value.code == 0 and "usage: lyapcert audit" in capsys.readouterr().out


def test_help_documents_every_option():
    help_text = build_parser()._subparsers._group_actions[0].choices["fit"].format_help()
    for option in ("--shape", "--data", "--energy", "--energy-option", "--epochs", "--lr", "--seed",
                   "--hidden", "--rho", "--rho-scale", "--out", "--downsample", "--threads", "--quiet"):
        assert option in help_text


@pytest.mark.parametrize("command", ["fit", "diagnose"])
def test_help_documents_the_data_formats_and_the_example_file_exists(command):
    from pathlib import Path

    help_text = build_parser()._subparsers._group_actions[0].choices[command].format_help()
    for fragment in ("data formats for --data", "'positions' (L, T, n)", "demo,t,x,y[,z]", "--dt is required"):
        assert fragment in help_text, help_text
    example = help_text.split("Example: ")[1].split(" and ")[0]
    assert (Path(__file__).parents[2] / example).is_file()


def test_a_typo_in_the_shape_lists_the_valid_names(tmp_path, capsys):
    code = main(["fit", "--shape", "Snak", "--epochs", "1", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 2 and "Snake" in err


def test_console_script_runs_without_the_lasa_banner():
    res = subprocess.run([sys.executable, "-m", "lyapcert.cli", "--help"], capture_output=True, text=True)
    assert res.returncode == 0 and "fit" in res.stdout and "Using LASA" not in res.stdout


def test_diagnose_prints_the_summary_and_writes_figures(tmp_path, capsys):
    assert main(["diagnose", "--shape", "Leaf_1", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "radial contradictions: 5/7" in out and "E1 = " in out and "E2 = " in out
    assert (tmp_path / "radial_contradiction.png").stat().st_size > 10_000
    assert (tmp_path / "alignment_map.png").stat().st_size > 10_000


@pytest.mark.parametrize("argv", [
    ["fit", "--shape", "NoSuchShape", "--epochs", "1"],                        # UnknownNameError
    ["fit", "--data", "demos.txt", "--epochs", "1"],                           # InvalidInputError (was SystemExit)
    ["diagnose", "--data", "missing.npz"],                                     # InvalidInputError
    ["audit", "RUN", "--box", "0,1,2,3,4,5"],                                  # InvalidInputError: 6 numbers in 2-D
    ["audit", "nowhere"],                                                      # ModelFileError
    ["audit", "RUN", "--certify", "--certify-r-min", "0"],                     # InvalidInputError
    ["audit", "RUN", "--global"],                                              # InvalidInputError: needs --certify
    ["fit", "--shape", "Snake", "--gamma", "0", "--epochs", "1"],               # InvalidInputError
    ["tables", "compare", "a"],                                                # InvalidInputError: two directories
    ["bench", "--certify-time-limit", "0", "--quiet"],                         # InvalidInputError
    ["tables", "paper", "nowhere"],                                            # InvalidInputError: no cells/
    ["fit", "--energy-option", "terms=abc", "--epochs", "1"],                  # checked before training
    ["fit", "--dt", "0.1", "--epochs", "1"],                                   # --dt is for --data only
    ["fit", "--threads", "0"],                                                 # a usage error: one line too
    ["fit", "--downsample", "0"],
    ["bench", "--energies", "foo", "--quiet"],                                 # refused before any cell
    ["bench", "--shapes", "Snak", "--quiet"],
    ["audit", "RUN", "--budget", "0"],
])
def test_a_lyapcert_error_is_one_line_on_stderr_and_exit_2(argv, tmp_path, monkeypatch, capsys):
    from lyapcert.dynamics import StableDynamics
    from lyapcert.energies import make

    monkeypatch.chdir(tmp_path)
    StableDynamics(make("qf", 2), hidden=(4,)).save(tmp_path / "RUN" / "model.pt", extra={"data": "Line"})
    code = main([*argv, "--out", str(tmp_path / "out")] if argv[0] not in ("audit", "tables") else argv)
    err = capsys.readouterr().err
    assert code == 2
    assert err.endswith("\n") and err.count("\n") == 1, err
    assert err.startswith(f"lyapcert {argv[0]}: error: "), err
    assert not (tmp_path / "out").exists()  # the error came before any output was written


def test_an_output_location_that_is_a_file_is_refused_before_training(tmp_path, capsys):
    taken = tmp_path / "taken"
    taken.write_text("not a directory")
    assert main(["fit", "--shape", "Snake", "--epochs", "1", "--out", str(taken)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "is an existing file" in err and taken.read_text() == "not a directory"


def test_the_console_command_exits_2_with_one_line(tmp_path):
    res = subprocess.run([sys.executable, "-m", "lyapcert.cli", "tables", "table-one", str(tmp_path)],
                         capture_output=True, text=True)
    assert res.returncode == 2 and res.stdout == ""
    assert res.stderr == f"lyapcert tables: error: {tmp_path} has no cells/ directory (expected a lyapcert bench output directory)\n"


def test_ctrl_c_while_the_command_starts_is_one_line_and_status_130(monkeypatch, capsys):
    import lyapcert.cli as cli

    def interrupted():
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "command_modules", interrupted)  # Ctrl-C while torch is imported
    assert main(["fit", "--help"]) == 130
    assert capsys.readouterr().err == "lyapcert: interrupted\n"


def test_ctrl_c_at_any_moment_of_a_real_run_is_one_line(tmp_path):
    """SIGINT to ``python -m lyapcert.cli fit`` early (while torch and CasADi are imported: the
    bare package imports neither) and while it trains: one line, status 130, nothing written."""
    import signal
    import time

    code = "import sys, lyapcert; assert 'torch' not in sys.modules and 'casadi' not in sys.modules"
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0
    # several moments of the start-up: a KeyboardInterrupt inside numpy's C import became an
    # ImportError there (a traceback, status 1). The child starts with Ctrl-C at its default
    # whatever this process inherited (a background job ignores SIGINT, and so would the child).
    for when in ("start-up 0.3", "start-up 0.6", "start-up 1.0", "training"):
        out = tmp_path / when.replace(" ", "_")
        proc = subprocess.Popen([sys.executable, "-m", "lyapcert.cli", "fit", "--shape", "Snake", "--out", str(out),
                                 "--no-figure"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
        if when.startswith("start-up"):
            time.sleep(float(when.split()[1]))
        else:  # wait for the first progress line of the training loop
            while not (line := proc.stdout.readline()).startswith("fit "):
                assert line, "the fit ended before it printed its progress"
        proc.send_signal(signal.SIGINT)
        rest = proc.communicate(timeout=60)[0]
        expected = "lyapcert: interrupted\n" if when.startswith("start-up") else "lyapcert fit: interrupted\n"
        assert proc.returncode == 130 and rest.endswith(expected), rest
        assert "Traceback" not in rest and not out.exists()  # nothing half-written


def test_an_inherited_ignored_ctrl_c_stays_ignored(tmp_path):
    """A process started with SIGINT ignored (a shell's background job) is not ended by it,
    neither during start-up nor after: lyapcert's start-up handler respects the inheritance."""
    import signal
    import time

    proc = subprocess.Popen([sys.executable, "-m", "lyapcert.cli", "fit", "--shape", "Snake", "--out",
                             str(tmp_path / "run"), "--no-figure"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    time.sleep(1.5)
    alive = proc.poll() is None
    proc.terminate()
    proc.communicate(timeout=60)
    assert alive, "SIGINT ended a process that inherited it as ignored"


def test_audit_certify_global_writes_the_global_certificate(tmp_path, capsys):
    from lyapcert.dynamics import StableDynamics
    from lyapcert.energies import make

    StableDynamics(make("qf", 2), hidden=(4,)).save(tmp_path / "RUN" / "model.pt", extra={"data": "Line"})
    code = main(["audit", str(tmp_path / "RUN"), "--budget", "400", "--no-figure", "--certify", "--global"])
    out = capsys.readouterr().out
    assert code == 0, out
    assert "globally asymptotically stable (proved)" in out
    saved = json.loads((tmp_path / "RUN" / "global_certificate.json").read_text())
    assert saved["proved"] is True and [o["name"] for o in saved["obligations"]][:2] == ["binding", "guard"]
