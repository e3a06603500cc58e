"""``lyapcert roa``: a given system by name or by a CasADi file, the folder it writes, its refusals."""

from __future__ import annotations

import json

import casadi as ca
import pytest

from lyapcert.cli import build_parser, main
from lyapcert.given.fit import FIT_OPTIONS
from lyapcert.given.result import GivenFit

TINY = ["--samples", "600", "--boundary-samples", "300", "--horizon", "10", "--steps", "40", "--shape-steps", "10",
        "--batch", "256", "--time-limit", "3", "--max-boxes", "20000"]  # fmt: skip


def test_every_declared_option_is_a_flag():
    text = build_parser()._subparsers._group_actions[0].choices["roa"].format_help()
    for opt in FIT_OPTIONS:
        flag = "--energy-option" if opt.name == "energy_options" else "--" + opt.name.replace("_", "-")
        assert opt.name == "proof" or flag in text
    assert "--time-limit" in text and "--max-boxes" in text


def test_each_choice_flag_takes_its_own_choices():
    """``--target`` takes log / zubov and ``--energy`` the candidates (every Choice flag had been
    given the energies' choices: ``--target zubov`` was refused, ``--target qf`` taken)."""
    from lyapcert.options import Choice

    sub = build_parser()._subparsers._group_actions[0].choices["roa"]
    actions = {a.dest: a for a in sub._actions}
    choices = [o for o in FIT_OPTIONS if isinstance(o, Choice)]
    assert {o.name for o in choices} >= {"energy", "target"}
    for opt in choices:
        assert list(actions[opt.name].choices) == list(opt.choices)


def test_a_system_by_name_writes_a_loadable_folder(tmp_path, capsys):
    out = tmp_path / "roa"
    code = main(["roa", "van_der_pol_mu_1", "--energy", "qf", "--out", str(out), *TINY])
    text = capsys.readouterr().out
    summary = json.loads((out / "fit.json").read_text())
    assert code == (0 if summary["certified"] else 1)
    assert "energy qf" in text and f"wrote {out}" in text
    back = GivenFit.load(out)
    assert back.energy.family == "qf" and back.options["steps"] == 40 and back.system == "van_der_pol_mu_1"


def test_a_field_file_with_its_box(tmp_path, capsys):
    x = ca.SX.sym("x", 2)
    ca.Function("lin", [x], [ca.vertcat(-x[0] + x[1], -x[1])]).save(str(tmp_path / "f.casadi"))
    code = main(["roa", "--field", str(tmp_path / "f.casadi"), "--box", "-1,-1,1,1", "--energy", "qf",
                 "--out", str(tmp_path / "o"), *TINY])  # fmt: skip
    assert code in (0, 1) and GivenFit.load(tmp_path / "o").source == "casadi"


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["roa", "--out", "X"], "exactly one of SYSTEM and --field"),
        (["roa", "van_der_pol_mu_1", "--field", "F", "--out", "X"], "exactly one of SYSTEM and --field"),
        (["roa", "--field", "F", "--out", "X"], "needs its box"),
        (["roa", "--field", "NOFILE", "--box", "-1,-1,1,1", "--out", "X"], "not a casadi.Function file"),
        (["roa", "van_der_pol_mu_1", "--box", "0.5,-1,1,1", "--out", "X"], "strictly inside"),
        (["roa", "van_der_pol_mu_1", "--box", "-1,-1,-1,1,1,1", "--out", "X"], "coordinates"),
        (["roa", "nope", "--out", "X"], "nope"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(argv, words, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert words in err and "\n" not in err and err.startswith("lyapcert roa: error:")
