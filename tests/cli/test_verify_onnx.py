"""``lyapcert verify-onnx MODEL PROPERTY``: VNN-COMP's answer on stdout, its exit status, --result."""

from __future__ import annotations

import pytest

onnx = pytest.importorskip("onnx", reason="the export extra (onnx) is not installed")
pytest.importorskip("onnxruntime", reason="the export extra (onnxruntime) is not installed")

from lyapcert.cli import main  # noqa: E402
from tests.verify.vnnlib.test_proof import FL01, identity  # noqa: E402

HEAD = "(declare-const X_0 Real)\n(declare-const Y_0 Real)\n(assert (>= X_0 10))\n(assert (<= X_0 20))\n"


@pytest.fixture
def files(tmp_path):
    model = tmp_path / "id.onnx"
    onnx.save(identity(), str(model))

    def prop(body, name="p.vnnlib", head=HEAD):
        (tmp_path / name).write_text(head + body)
        return str(tmp_path / name)

    return str(model), prop, tmp_path


def test_each_answer_has_its_exit_status_and_text(files, capsys):
    model, prop, tmp = files
    assert main(["verify-onnx", model, prop("(assert (< Y_0 9.5))"), "--result", str(tmp / "r.txt")]) == 0
    out, err = capsys.readouterr()
    assert out == "unsat\n" and (tmp / "r.txt").read_text() == "unsat\n" and err.startswith("unsat in ")
    assert main(["verify-onnx", model, prop("(assert (<= Y_0 10))")]) == 1
    assert capsys.readouterr().out == "sat\n((X_0 10.0)\n (Y_0 10.0))\n"
    edge = HEAD.replace("10", "0.1").replace("20", "0.2")  # no float >= 0.1 is < fl(0.1), the real 0.1 is
    assert main(["verify-onnx", model, prop(f"(assert (< Y_0 {FL01}))", head=edge), "--max-depth", "3"]) == 3
    assert capsys.readouterr().out == "unknown\n"
    assert main(["verify-onnx", model, prop("(assert (< Y_0 10))"), "--timeout", "1e-9"]) == 4
    assert capsys.readouterr().out == "timeout\n"


def test_a_bad_property_is_one_line_and_exit_two(files, capsys):
    model, prop, _ = files
    assert main(["verify-onnx", model, prop("(assert (= Y_0 1))")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "lyapcert verify-onnx: error: VNN-LIB line 5: the formula '=' is not covered" in err
    assert main(["verify-onnx", model, prop("(assert (< Y_0 0))"), "--timeout", "0"]) == 2
    assert "argument --timeout: expected a finite number > 0, got '0'" in capsys.readouterr().err
