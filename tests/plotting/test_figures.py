"""The figures (issue #18): every figure function returns a Figure; axes carry the data's units;
legends sit off the data; audit and certificate maps are drawn in the data's coordinates with
the demonstrations; the 3-D figure shows the energy; one style everywhere; PNG, PDF and SVG
from Python and from the command line, an unknown format refused."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.contour import ContourSet  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.patches import Ellipse  # noqa: E402

from lyapcert.cli import main  # noqa: E402
from lyapcert.data import from_arrays, load_lasa, load_npz, save_npz  # noqa: E402
from lyapcert.errors import DimensionError, InvalidInputError, UnknownNameError  # noqa: E402
from lyapcert.fit.pipeline import RolloutSettings, fit_model  # noqa: E402
from lyapcert.plotting import (STYLE, alignment_figure, audit_figure, certificate_figure, field_figure,  # noqa: E402
                               figure_formats, loss_figure, radial_contradiction_figure, save_figure)
from lyapcert.verify import audit, certify  # noqa: E402

pytestmark = pytest.mark.usefixtures("one_torch_thread")

TINY = {"field_options": {"hidden": [16, 16]}, "epochs": 15, "trainer": "adam", "progress": False,
        "rollout_settings": RolloutSettings(horizon_factor=1.5)}
SMALL_AUDIT = {"budget": 400, "top_k": 1, "random_starts": 1, "max_iter": 10}


@pytest.fixture(autouse=True)
def close_figures():
    yield
    plt.close("all")


@pytest.fixture(scope="module")
def run2d(one_torch_thread):
    """A barely trained QF model on LASA Angle (what the figures draw need not be good)."""
    return fit_model(load_lasa("Angle", downsample=20), "qf", **TINY)


@pytest.fixture(scope="module")
def run3d(one_torch_thread):
    t = np.linspace(0.0, 1.0, 40)
    paths = [(1 - t)[:, None] * np.array([1.0 + 0.2 * k, 0.6 - 0.1 * k, 0.8]) for k in range(3)]
    demos = from_arrays(paths, dt=t[1] - t[0], name="three", units="m")
    return fit_model(demos, "qf", **TINY)


@pytest.fixture(scope="module")
def reports(run2d):
    """The audit and the certificate of ``run2d``, on its demonstrations' box."""
    model = run2d.model
    rep = audit(model.energy, model, domain=run2d.demos, **SMALL_AUDIT)
    cert = certify(model.energy, model, domain=run2d.demos, time_limit=10, max_boxes=3000)
    return rep, cert


def main_axes(fig: Figure):
    """The figure's data axes (not colour bars): those with a title."""
    return [ax for ax in fig.axes if ax.get_title()]


def every_axes(fig: Figure):
    """The figure's axes with their children (the energy's colour bar is an inset)."""
    return [a for ax in fig.axes for a in (ax, *ax.child_axes)]


def all_figures(run2d, reports):
    rep, cert = reports
    demos = run2d.demos
    return {
        "field": field_figure(run2d.model, demos, run2d.rollouts),
        "alignment": alignment_figure(demos),
        "radial": radial_contradiction_figure(load_lasa("Leaf_1", downsample=20)),
        "audit": audit_figure(rep, demos),
        "certificate": certificate_figure(cert, demos),
        "loss": loss_figure(run2d.fit),
    }


# ----------------------------------------------------------------------------- figures

def test_every_figure_function_returns_a_figure_with_labelled_axes_in_mm(run2d, reports):
    for name, fig in all_figures(run2d, reports).items():
        assert isinstance(fig, Figure), name
        (ax,) = main_axes(fig) if name != "loss" else fig.axes
        if name == "loss":
            assert "loss" in ax.get_ylabel() and ax.get_yscale() == "log"
            continue
        assert ax.get_xlabel() == "$x_{1}$ (mm)" and ax.get_ylabel() == "$x_{2}$ (mm)", name


def test_the_energy_colour_bar_is_labelled(run2d, reports):
    figs = all_figures(run2d, reports)
    for name in ("field", "audit"):
        labels = [ax.get_ylabel() for ax in every_axes(figs[name])]
        assert any(label.startswith("energy V") and "equal area" in label for label in labels), (name, labels)


def legend_and_data(fig: Figure):
    fig.canvas.draw()
    (ax,) = main_axes(fig)
    return ax, ax.get_legend()


@pytest.mark.parametrize("name", ["field", "alignment", "radial", "audit", "certificate"])
def test_the_legend_lies_below_the_axes_and_covers_no_demonstration_sample(run2d, reports, name):
    fig = all_figures(run2d, reports)[name]
    ax, legend = legend_and_data(fig)
    assert legend is not None
    box, data_area = legend.get_window_extent(), ax.get_window_extent()
    assert box.y1 <= data_area.y0 + 0.5, (box, data_area)  # below the axes: no overlap with the data area
    demos = run2d.demos if name != "radial" else load_lasa("Leaf_1", downsample=20)
    P = ax.transData.transform(np.concatenate(demos.positions))
    inside = (P[:, 0] >= box.x0) & (P[:, 0] <= box.x1) & (P[:, 1] >= box.y0) & (P[:, 1] <= box.y1)
    assert not inside.any()


def test_the_legend_check_would_fail_for_a_legend_on_the_data(run2d):
    fig = field_figure(run2d.model, run2d.demos, run2d.rollouts)
    ax = main_axes(fig)[0]
    ax.legend(loc="center")
    ax, legend = legend_and_data(fig)
    assert legend.get_window_extent().y1 > ax.get_window_extent().y0


def lines_drawn(ax) -> list[np.ndarray]:
    return [np.column_stack(line.get_data()) for line in ax.get_lines()]


def holds_demonstrations(ax, demos) -> bool:
    drawn = lines_drawn(ax)
    return all(any(d.shape == p.shape and np.allclose(d, p) for d in drawn) for p in demos.positions)


@pytest.mark.parametrize("which", ["audit", "certificate"])
def test_reports_with_demos_are_drawn_in_data_coordinates_with_the_demonstrations(run2d, reports, which):
    demos = run2d.demos
    rep = reports[0] if which == "audit" else reports[1]
    fig = audit_figure(rep, demos) if which == "audit" else certificate_figure(rep, demos)
    (ax,) = main_axes(fig)
    lo, hi = demos.bounding_box(scaled=False, margin=0.0)
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    assert x0 <= lo[0] and x1 >= hi[0] and y0 <= lo[1] and y1 >= hi[1]
    assert holds_demonstrations(ax, demos)
    # the excluded ball: centred on the target, radius r_min * scale
    (ball,) = [p for p in ax.patches if isinstance(p, Ellipse)]
    np.testing.assert_allclose(ball.center, demos.target, atol=1e-9)
    np.testing.assert_allclose([ball.width, ball.height], 2 * rep.r_min * demos.scale, rtol=1e-12)
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any(t.startswith("excluded ball: radius") and "mm" in t for t in labels)


def test_reports_without_demos_stay_in_training_coordinates_and_say_so(run2d, reports):
    rep, cert = reports
    for fig in (audit_figure(rep), certificate_figure(cert)):
        (ax,) = main_axes(fig)
        assert "training coordinates" in ax.get_xlabel() and "mm" not in ax.get_xlabel()
        assert ax.get_xlim()[0] < rep.lo[0] < ax.get_xlim()[1] < rep.hi[0] + 0.1 * (rep.hi[0] - rep.lo[0])
        assert not holds_demonstrations(ax, run2d.demos)
    axes = rep.plot()  # the axes-level method, as before
    assert any(t.get_text().startswith("excluded ball r_min") for t in axes.get_legend().get_texts())


def test_a_report_refuses_demonstrations_of_another_dimension(reports, run3d):
    with pytest.raises(DimensionError, match="dimension 3"):
        audit_figure(reports[0], run3d.demos)


def test_the_3d_figure_shows_the_energy_on_three_planes_beside_the_paths(run3d):
    demos = run3d.demos
    fig = field_figure(run3d.model, demos, run3d.rollouts)
    (ax,) = [a for a in fig.axes if a.name == "3d"]
    contours = [c for c in ax.collections if isinstance(c, ContourSet)]
    assert len(contours) == 3  # one filled contour set per plane through the target
    assert [ax.get_xlabel(), ax.get_ylabel(), ax.get_zlabel()] == ["$x_{1}$ (m)", "$x_{2}$ (m)", "$x_{3}$ (m)"]
    assert sum(len(line.get_data_3d()[0]) == len(p) for line in ax.get_lines() for p in demos.positions[:1]) >= 1
    assert any(a.get_ylabel().startswith("energy V") for a in every_axes(fig) if a is not ax)
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels[:3] == ["demonstrations", "rollouts", "target"]


def test_one_style_for_every_figure_and_global_rcparams_untouched(run2d, reports, run3d):
    before = dict(matplotlib.rcParams)
    figs = {**all_figures(run2d, reports), "3d": field_figure(run3d.model, run3d.demos, run3d.rollouts)}
    assert dict(matplotlib.rcParams) == before
    for name, fig in figs.items():
        fig.canvas.draw()  # outside the style: the figure keeps it
        for ax in main_axes(fig) or fig.axes:
            if ax.get_title():
                assert ax.title.get_fontsize() == STYLE["axes.titlesize"], name
            assert ax.xaxis.label.get_fontsize() == STYLE["axes.labelsize"], name
            assert ax.xaxis.label.get_fontfamily() == [STYLE["font.family"]], name
            ticks = [t for t in ax.get_xticklabels() if t.get_text()]
            assert ticks and all(t.get_fontfamily() == [STYLE["font.family"]] for t in ticks), name
            legend = ax.get_legend()
            if legend is not None:
                assert {t.get_fontsize() for t in legend.get_texts()} == {STYLE["legend.fontsize"]}, name


def test_loss_figure_marks_the_polish_of_the_converged_trainer():
    from lyapcert.fit.joint import FitResult

    history = list(np.geomspace(1.0, 1e-3, 50))
    fit = FitResult(history, 1.0, {"adam": {"epochs": 40}, "polish": {"evaluations": 10}})
    (ax,) = loss_figure(fit).axes
    assert [line.get_xdata()[0] for line in ax.get_lines()[1:]] == [40.5]
    assert len(loss_figure(history).axes[0].get_lines()) == 1


# ----------------------------------------------------------------------------- files

def test_save_figure_writes_each_format(tmp_path, run2d):
    fig = alignment_figure(run2d.demos)
    paths = save_figure(fig, tmp_path / "a.png", "png,pdf,svg,pdf")
    assert [p.name for p in paths] == ["a.png", "a.pdf", "a.svg"]
    assert paths[0].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and paths[1].read_bytes()[:4] == b"%PDF"
    assert "<svg" in paths[2].read_text()[:1000]
    assert save_figure(alignment_figure(run2d.demos), tmp_path / "b")[0].name == "b.png"
    assert save_figure(alignment_figure(run2d.demos), tmp_path / "c.svg")[0].name == "c.svg"


def test_unknown_figure_formats_are_refused(tmp_path, run2d):
    assert figure_formats(None) == ("png",) and figure_formats("PDF, svg") == ("pdf", "svg")
    with pytest.raises(UnknownNameError, match="unknown figure format 'jpg'; expected one of png, pdf, svg"):
        figure_formats("png,jpg")
    with pytest.raises(InvalidInputError, match="no figure format"):
        figure_formats(" , ")
    with pytest.raises(UnknownNameError, match="'jpeg'"):
        save_figure(alignment_figure(run2d.demos), tmp_path / "a.jpeg")
    assert not list(tmp_path.iterdir())


def test_diagnose_writes_pdf_and_svg(tmp_path, capsys):
    assert main(["diagnose", "--shape", "Leaf_1", "--downsample", "20", "--out", str(tmp_path),
                 "--figure-format", "pdf,svg"]) == 0
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["alignment_map.pdf", "alignment_map.svg", "radial_contradiction.pdf", "radial_contradiction.svg"]
    assert (tmp_path / "alignment_map.pdf").read_bytes()[:4] == b"%PDF"
    assert "<svg" in (tmp_path / "radial_contradiction.svg").read_text()[:1000]


@pytest.mark.parametrize("command", [
    ["fit", "--shape", "Angle", "--epochs", "1"],
    ["diagnose", "--shape", "Angle"],
    ["audit", "RUN"],
])
def test_the_command_line_refuses_an_unknown_figure_format(tmp_path, capsys, command):
    out = tmp_path / "out"
    argv = [str(tmp_path / a) if a == "RUN" else a for a in command] + ["--figure-format", "png,gif", "--out", str(out)]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "unknown figure format 'gif'" in err and "png, pdf, svg" in err
    assert not out.exists()


def test_fit_and_audit_write_their_figures_in_the_formats_asked(tmp_path, capsys):
    run = tmp_path / "run"
    code = main(["fit", "--shape", "Angle", "--energy", "qf", "--trainer", "adam", "--epochs", "5", "--downsample", "20",
                 "--hidden", "8", "--out", str(run), "--quiet", "--figure-format", "svg,pdf"])
    assert code in (0, 1)
    assert not (run / "field.png").exists() and (run / "field.pdf").read_bytes()[:4] == b"%PDF"
    assert "<svg" in (run / "field.svg").read_text()[:1000]
    assert load_npz(run / "demonstrations.npz", target_tol=None).units == "mm"
    code = main(["audit", str(run), "--budget", "300", "--top-k", "1", "--random-starts", "1", "--max-iter", "5",
                 "--figure-format", "pdf"])
    out = capsys.readouterr().out
    assert code in (0, 1) and "figures: in the data's units with the demonstrations of 'Angle'" in out
    assert (run / "audit.pdf").read_bytes()[:4] == b"%PDF" and not (run / "audit.png").exists()


# ----------------------------------------------------------------------------- units

def test_units_travel_with_the_demonstrations(tmp_path):
    demos = load_lasa("Angle", downsample=20)
    assert demos.units == "mm" and demos.downsample(2).units == "mm" and demos.subset([0, 1]).units == "mm"
    assert "units='mm'" in repr(demos)
    save_npz(demos, tmp_path / "d.npz")
    assert load_npz(tmp_path / "d.npz", target_tol=None).units == "mm"
    assert load_npz(tmp_path / "d.npz", target_tol=None, units="cm").units == "cm"
    t = np.linspace(0, 1, 20)
    plain = from_arrays([(1 - t)[:, None] * np.array([1.0, 0.5])], dt=t[1])
    assert plain.units is None
    fig = alignment_figure(plain)
    assert fig.axes[0].get_xlabel() == "$x_{1}$"  # no unit known: none shown
    with pytest.raises(InvalidInputError, match="units"):
        from_arrays([(1 - t)[:, None] * np.array([1.0, 0.5])], dt=t[1], units=3)
    np.savez(tmp_path / "u.npz", positions=np.stack([(1 - t)[:, None] * np.array([1.0, 0.5])]), times=t,
             units=np.array(["m"]))
    with pytest.raises(Exception, match="'units' must be a 0-d string"):
        load_npz(tmp_path / "u.npz")


def test_the_units_option_names_the_unit_of_user_data_and_is_refused_for_bundled_sets(tmp_path, capsys):
    t = np.linspace(0, 1, 30)
    np.savez(tmp_path / "d.npz", positions=np.stack([(1 - t)[:, None] * np.array([1.0, 0.5 + k]) for k in range(2)]),
             times=t)
    from lyapcert.cli import build_parser
    from lyapcert.cli.common import load_demos

    args = build_parser().parse_args(["diagnose", "--data", str(tmp_path / "d.npz"), "--units", "cm"])
    assert load_demos(args).units == "cm"
    assert main(["diagnose", "--shape", "Angle", "--units", "cm", "--out", str(tmp_path / "o")]) == 2
    assert "--units applies to your own data" in capsys.readouterr().err


def test_audit_finds_the_demonstrations_of_a_run_for_its_figures(tmp_path, run2d):
    from lyapcert.cli.audit import demos_for_run
    from lyapcert.dynamics import StableDynamics
    from lyapcert.energies import make

    run2d.save(tmp_path / "saved", figure=False)  # writes demonstrations.npz
    found = demos_for_run(tmp_path / "saved", run2d.info, 2)
    assert found.units == "mm" and holds_same_samples(found, run2d.demos)
    assert found.scale == run2d.demos.scale and np.array_equal(found.target, run2d.demos.target)
    for data, expected in (("Line", "Line"), ("my_paths", None)):  # a run without demonstrations.npz
        run_dir = tmp_path / data
        StableDynamics(make("qf", 2), hidden=(4,)).save(run_dir / "model.pt", extra={"data": data, "scale": 2.0})
        found = demos_for_run(run_dir, {"data": data, "scale": 2.0, "target": [0.0, 0.0]}, 2)
        assert (found.name if found is not None else None) == expected
        if found is not None:
            assert found.scale == 2.0  # the run's own scale, so the figure maps its coordinates exactly


def holds_same_samples(a, b) -> bool:
    return a.n_demos == b.n_demos and all(np.array_equal(p, q) for p, q in zip(a.positions, b.positions))
