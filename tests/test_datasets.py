"""lyapcert.load_dataset: one loader for a LASA shape, a curated set, a stacked LASA set or a file
(issues #26, #27)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import lyapcert
from lyapcert.analysis.curated import SETS, curated
from lyapcert.bench.shapes import load_shape
from lyapcert.data import LASA_NAMES, load_lasa, save_npz
from lyapcert.datasets import KINDS, STACKED_PRESETS, dataset_names, load_dataset, resolve_kind
from lyapcert.errors import InvalidInputError, UnknownNameError


def same(a, b) -> bool:
    return (
        a.name == b.name
        and a.n_demos == b.n_demos
        and all(np.array_equal(p, q) for p, q in zip(a.positions, b.positions))
    )


def test_names_of_every_kind_resolve_to_their_loader():
    assert dataset_names() == {"curated": tuple(SETS), "lasa": tuple(LASA_NAMES), "stacked": tuple(STACKED_PRESETS)}
    assert same(lyapcert.load_dataset("Snake"), load_lasa("Snake"))  # LASA's own default step (5)
    assert same(load_dataset("snake", downsample=1), load_lasa("Snake", downsample=1))  # case-insensitive, as LASA
    assert same(load_dataset("hook"), curated("hook"))  # the curated sets' own step (1)
    assert same(load_dataset("lines", downsample=3), curated("lines").downsample(3))
    assert resolve_kind("lifted_lasa") == "curated" and resolve_kind("Angle") == "lasa"


def test_bench_and_cli_load_through_it(tmp_path):
    from lyapcert.cli import main

    assert same(load_shape("Snake"), load_dataset("Snake")) and same(
        load_shape("hook", curated_downsample=2), load_dataset("hook", downsample=2)
    )
    with pytest.raises(UnknownNameError, match="curated sets: .*hook.*LASA shapes: .*Snake"):
        load_shape("hooks")  # was: load_lasa's error, naming the LASA shapes only
    assert same(
        load_shape("stacked4"), load_dataset("stacked4")
    )  # bench's loader (its --shapes check does not list them yet)
    assert main(["diagnose", "--curated", "lines", "--out", str(tmp_path / "d")]) == 0


def test_an_unknown_name_lists_every_valid_name():
    with pytest.raises(UnknownNameError) as info:
        load_dataset("hooks")
    msg = str(info.value)
    assert "did you mean 'hook'" in msg and "\n" not in msg
    assert all(n in msg for names in dataset_names().values() for n in names) and ".npz / .csv file" in msg
    with pytest.raises(UnknownNameError, match="unknown LASA shape 'hook'"):  # one kind: that kind's own error
        load_dataset("hook", kind="lasa")
    with pytest.raises(UnknownNameError, match="unknown kind of dataset 'stacks'"):
        load_dataset("Snake", kind="stacks")
    with pytest.raises(UnknownNameError, match="unknown stacked LASA set 'Snake'; expected one of .*stacked4"):
        load_dataset("Snake", kind="stacked")


def test_a_path_is_read_as_a_file(tmp_path):
    demos = load_lasa("Angle")
    path = save_npz(demos, tmp_path / "angle.npz")
    assert same(load_dataset(path), demos) and same(load_dataset(str(path)), demos)
    assert load_dataset(path, downsample=2).n_samples < demos.n_samples
    with pytest.raises(InvalidInputError, match="apply to files only"):
        load_dataset("Angle", units="cm")
    with pytest.raises(InvalidInputError, match="expected a .npz or .csv"):
        load_dataset(tmp_path / "angle.txt")


def test_every_kind_declares_names_and_a_loader():
    for kind in KINDS.values():
        assert kind.names() and kind.default_downsample >= 1
        assert kind.load(kind.names()[0], kind.default_downsample).n_demos >= 1


# -- stacked LASA (issue #27) ------------------------------------------------------------------


def check_stack(demos, shapes, step):
    """Every 2-D block of ``demos`` is its LASA shape's demo on the stack's time grid: the time
    stamps of the longest of the shapes' demo i (that block unchanged), the others linearly
    interpolated there and at rest on the origin after they end; then 1 sample in ``step``."""
    full = [load_lasa(s, downsample=1) for s in shapes]
    thinned = [load_lasa(s, downsample=step) for s in shapes]
    assert demos.name == "+".join(shapes) and demos.units == "mm" and demos.dim == 2 * len(shapes)
    assert np.array_equal(demos.target, np.zeros(2 * len(shapes))) and demos.n_demos == 7
    for i in range(7):
        ends = [d.times[i][-1] for d in full]
        longest = int(np.argmax(ends))
        assert np.array_equal(demos.times[i], thinned[longest].times[i])
        for j, d in enumerate(full):
            block = slice(2 * j, 2 * j + 2)
            for got, arrays in ((demos.positions[i], d.positions), (demos.velocities[i], d.velocities)):
                if j == longest:
                    assert np.array_equal(got[:, block], arrays[i][::step])
                else:  # the block at its own time stamps is its own data, a straight line between them
                    want = np.stack([np.interp(demos.times[i], d.times[i], arrays[i][:, c]) for c in (0, 1)], 1)
                    assert np.allclose(got[:, block], want, rtol=0, atol=1e-12)
            after = demos.times[i] > d.times[i][-1]
            assert not np.any(demos.positions[i][after, block]) and not np.any(demos.velocities[i][after, block])


@pytest.mark.parametrize("preset", ["stacked4", "stacked6", "stacked8"])
def test_each_preset_stacks_its_lasa_shapes(preset):
    demos = load_dataset(preset)
    shapes = STACKED_PRESETS[preset]
    assert demos.n_samples == load_lasa("Snake").n_samples  # every demo on one grid of 1000 / 5 samples
    check_stack(demos, shapes, 5)
    assert resolve_kind(preset) == "stacked" and resolve_kind("stacked:" + "+".join(shapes)) == "stacked"
    assert same(load_dataset("stacked:" + "+".join(s.lower() for s in shapes)), demos)  # shapes case-insensitively


def test_the_2d_preset_is_snake_itself():
    assert same(load_dataset("stacked2"), load_lasa("Snake")) and load_dataset("stacked2").dim == 2


def test_a_stack_of_shapes_whose_durations_differ_is_resampled_onto_the_longest():
    demos = load_dataset("stacked:JShape_2+Snake", downsample=1)  # JShape_2 lasts ~3 s, Snake ~8 s
    check_stack(demos, ("JShape_2", "Snake"), 1)
    d = load_lasa("JShape_2", downsample=1)
    on_own = np.isin(demos.times[0], d.times[0])  # no time stamp in common: all interpolated
    assert not on_own[1:].any() and demos.times[0][-1] > 2 * d.times[0][-1]


@settings(max_examples=8, deadline=None)
@given(st.lists(st.sampled_from(LASA_NAMES), min_size=2, max_size=4, unique=True), st.sampled_from([1, 5, 7]))
def test_any_stack_of_distinct_shapes_is_their_blocks(shapes, step):
    check_stack(load_dataset("stacked:" + "+".join(shapes), downsample=step), tuple(shapes), step)


def test_a_stack_refuses_unknown_repeated_or_single_shapes():
    with pytest.raises(
        UnknownNameError, match="unknown LASA shape 'Snak' in 'stacked:Leaf_1\\+Snak'; valid shapes: Angle"
    ):
        load_dataset("stacked:Leaf_1+Snak")
    with pytest.raises(UnknownNameError, match="unknown LASA shape '' in"):
        load_dataset("stacked:Leaf_1+")
    with pytest.raises(InvalidInputError, match="stacks Snake more than once; expected distinct shapes"):
        load_dataset("stacked:Snake+Leaf_1+snake")
    with pytest.raises(InvalidInputError, match="stacks 1 shape; expected 2 or more .* its LASA name \\('Snake'\\)"):
        load_dataset("stacked:snake")
    with pytest.raises(UnknownNameError, match="did you mean 'stacked8'.*stacked LASA: stacked2, .*stacked:SHAPE"):
        load_dataset("stacked9")


def test_the_cli_fits_a_stacked_set(tmp_path, capsys):
    from lyapcert.cli import main

    out = tmp_path / "run"
    argv = ["fit", "--shape", "stacked4", "--epochs", "1", "--polish-iterations", "1", "--hidden", "4,4"]
    assert main([*argv, "--downsample", "25", "--out", str(out), "--no-figure", "--quiet"]) == 0
    run = lyapcert.Run.load(out)
    assert run.info.data == "Snake+Leaf_1" and run.demonstrations().dim == 4
    assert main(["fit", "--shape", "stacked:Snake+Snak", "--epochs", "1", "--out", str(tmp_path / "x")]) == 2
    assert "unknown LASA shape 'Snak' in 'stacked:Snake+Snak'" in capsys.readouterr().err
