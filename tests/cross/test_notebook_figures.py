"""Figures in Jupyter (issue #25): every cell that makes a figure shows it, whichever figure of
the session comes first.

The bug: the first figure of a kernel session loads Matplotlib's backend. Made by lyapcert,
that happened inside its style block, and ``matplotlib.rc_context`` put every rcParam back on
leaving it, among them ``interactive``, which the inline backend sets to True as it loads.
The inline backend then never flushed a figure again (lyapcert's or anyone's), and the
committed notebook 01 had no figure at all. The tests: the style block in isolation, a real
ipykernel with the inline backend, the committed notebooks' outputs, and (slow) every
notebook run fresh at its small size.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import matplotlib
import pytest

from lyapcert.plotting import STYLE, figure_style

ROOT = Path(__file__).resolve().parents[2]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))

#: A call that makes (or draws on) a figure: pyplot's figures, any ``.plot(``
#: (``report.plot()``, ``ax.plot``), lyapcert's ``plot_*`` and ``*_figure`` functions.
FIGURE_CALL = re.compile(r"\bplt\.(?:subplots|subplot|figure)\(|\.plot\(|\bplot_\w+\(|\b\w+_figure\(")


def makes_figure(source: str) -> bool:
    """Whether a cell's source makes a figure (comments left out)."""
    code = "\n".join(line.split("#", 1)[0] for line in source.splitlines())
    return bool(FIGURE_CALL.search(code))


def images(cell: dict) -> int:
    """The number of PNG images among a code cell's outputs."""
    return sum("image/png" in out.get("data", {}) for out in cell.get("outputs", []))


def code_cells(nb: dict) -> list[tuple[int, dict]]:
    return [(i, c) for i, c in enumerate(nb["cells"]) if c["cell_type"] == "code"]


def source_of(cell: dict) -> str:
    src = cell["source"]
    return src if isinstance(src, str) else "".join(src)


def test_the_figure_cell_detector():
    assert makes_figure("ax = report.plot()")
    assert makes_figure("fig, axes = plt.subplots(1, 2)")
    assert makes_figure("fig = audit_figure(rep, demos=demos)")
    assert makes_figure("ax = plot_loss(run.fit.loss_history)")
    assert not makes_figure("print(report.to_text())  # report.plot() later")
    assert not makes_figure("plt.rcParams['figure.dpi'] = 72")


# ----------------------------------------------------------------------------- the style block alone

def test_the_style_block_puts_back_its_own_keys_and_keeps_what_others_set_inside():
    """What a backend does as it loads inside the block (the inline backend's
    ``matplotlib.interactive(True)``, its own rc) outlives the block; the style's own keys
    are put back. ``rc_context`` (the old code) reset ``interactive`` to False."""
    rc = matplotlib.rcParams
    others = [k for k in STYLE if k != "lines.linewidth"]
    with matplotlib.rc_context():  # the test's own isolation
        rc["interactive"] = False
        rc["font.size"] = 11.0
        before = {k: rc[k] for k in STYLE}
        with figure_style():
            assert rc["font.size"] == STYLE["font.size"] and rc["savefig.dpi"] == STYLE["savefig.dpi"]
            rc["interactive"] = True  # as a backend loaded here does
            rc["figure.dpi"] = 55.0  # a key the style does not set
            rc["lines.linewidth"] = 3.0  # a style key someone else set inside the block
        assert rc["interactive"] is True
        assert rc["figure.dpi"] == 55.0
        assert rc["lines.linewidth"] == 3.0
        assert {k: rc[k] for k in others} == {k: before[k] for k in others}
        assert rc["font.size"] == 11.0


def test_nested_style_blocks_restore_the_outer_state():
    rc = matplotlib.rcParams
    with matplotlib.rc_context():
        rc["font.size"] = 12.0
        with figure_style():
            with figure_style():
                assert rc["font.size"] == STYLE["font.size"]
            assert rc["font.size"] == STYLE["font.size"]  # still inside the outer block
        assert rc["font.size"] == 12.0


# ----------------------------------------------------------------------------- a real kernel

#: A tiny audit whose report draws a map in a second (a CasADi V and field, no training).
AUDIT_CELL = """\
import casadi as ca
from lyapcert.verify import audit
x = ca.SX.sym('x', 2)
V = ca.Function('V', [x], [ca.dot(x, x)])
f = ca.Function('f', [x], [-x])
report = audit(V, f, domain=([-1.0, -1.0], [1.0, 1.0]), budget=121, local=False)"""

#: The source of each figure cell: lyapcert's figures (report map,
#: figure function, axes function, on a given axes) and plain pyplot figures.
FIGURE_CELLS = {
    "report": "ax = report.plot()",
    "loss_figure": "fig = loss_figure([3.0, 2.0, 1.0])",
    "plot_loss": "ax = plot_loss([3.0, 1.0, 0.5], title='second')",
    "plain": "fig, ax = plt.subplots(figsize=(3, 2)); ax.plot([0, 1], [1, 0])",
    "mixed": "fig, axes = plt.subplots(1, 2, figsize=(5, 2)); plot_loss([2.0, 1.0], ax=axes[0]); axes[1].plot([0, 1])",
}


def run_in_kernel(cells: list[str], cwd: Path) -> dict:
    """Execute ``cells`` as a notebook in a fresh ipykernel (the inline backend, as Jupyter)."""
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(c) for c in cells])
    client = nbclient.NotebookClient(nb, timeout=120, kernel_name="python3",
                                     resources={"metadata": {"path": str(cwd)}})
    client.execute()
    return nb


@pytest.mark.parametrize("order", [
    pytest.param(["report", "loss_figure", "plot_loss", "plain", "mixed"], id="lyapcert-first"),  # the bug
    # a plain figure first (which hid the bug); slow only to spare CI a second kernel (~10 s)
    pytest.param(["plain", "report", "mixed", "loss_figure"], id="pyplot-first", marks=pytest.mark.slow),
])
def test_every_figure_cell_shows_its_figure_in_a_real_kernel(order, tmp_path, monkeypatch):
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    monkeypatch.delenv("MPLBACKEND", raising=False)  # the kernel's own backend: inline, as in Jupyter
    setup = ["import matplotlib\nimport matplotlib.pyplot as plt\nfrom lyapcert.plotting import loss_figure, plot_loss\n"
             "font_size = matplotlib.rcParams['font.size']", AUDIT_CELL]
    probe = "print(plt.isinteractive(), plt.get_fignums(), matplotlib.rcParams['font.size'] == font_size)"
    nb = run_in_kernel(setup + [FIGURE_CELLS[name] for name in order] + [probe], tmp_path)
    cells = [c for _, c in code_cells(nb)]
    shown = {name: images(cell) for name, cell in zip(order, cells[len(setup):])}
    assert shown == {name: 1 for name in order}, f"image outputs per figure cell: {shown}"
    assert all(images(c) == 0 for c in cells[:len(setup)])
    printed = "".join(out.get("text", "") for out in cells[-1]["outputs"])
    # still interactive, every figure flushed and closed, the style left nothing behind
    assert printed.split() == ["True", "[]", "True"], printed


# ----------------------------------------------------------------------------- the committed notebooks

@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_every_figure_cell_of_a_committed_notebook_holds_its_image(path):
    """The committed outputs (what the docs site renders): each cell that makes a figure has
    its PNG, and no cell holds an error."""
    nb = json.loads(path.read_text())
    cells = code_cells(nb)
    figure_cells = [i for i, c in cells if makes_figure(source_of(c))]
    assert figure_cells, f"{path.name}: no cell makes a figure (the detector is broken?)"
    missing = [i for i in figure_cells if images(nb["cells"][i]) == 0]
    assert not missing, (f"{path.name}: cells {missing} make a figure but hold no image output; "
                         "re-render: LYAPCERT_SMOKE=0 python -m pytest --nbmake --overwrite notebooks/")
    errors = [i for i, c in cells if any(out.get("output_type") == "error" for out in c.get("outputs", []))]
    assert not errors, f"{path.name}: cells {errors} hold an error output"
    unrun = [i for i, c in cells if source_of(c).strip() and c.get("execution_count") is None]
    assert not unrun, f"{path.name}: cells {unrun} were not run (rendered only in part)"


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_every_figure_cell_of_a_notebook_run_fresh_shows_its_image(path, tmp_path, monkeypatch):
    """Each notebook run fresh at its small size in a real kernel (as nbmake does, but with
    the outputs checked): every cell that makes a figure shows it."""
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    monkeypatch.setenv("LYAPCERT_SMOKE", "1")
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    monkeypatch.delenv("MPLBACKEND", raising=False)
    nb = nbformat.read(path, as_version=4)
    for cell in nb.cells:
        if cell.cell_type == "code":
            cell.outputs = []
    nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                            resources={"metadata": {"path": str(path.parent)}}).execute()
    missing = [i for i, c in enumerate(nb.cells)
               if c.cell_type == "code" and makes_figure(c.source) and images(c) == 0]
    assert not missing, f"{path.name}: cells {missing} make a figure but show none"

