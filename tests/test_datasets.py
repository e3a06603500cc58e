"""lyapcert.load_dataset: one loader for a LASA shape, a curated set or a file (issue #26)."""

from __future__ import annotations

import numpy as np
import pytest

import lyapcert
from lyapcert.analysis.curated import SETS, curated
from lyapcert.bench.shapes import load_shape
from lyapcert.data import LASA_NAMES, load_lasa, save_npz
from lyapcert.datasets import KINDS, dataset_names, load_dataset, resolve_kind
from lyapcert.errors import InvalidInputError, UnknownNameError


def same(a, b) -> bool:
    return a.name == b.name and a.n_demos == b.n_demos and all(np.array_equal(p, q) for p, q in zip(a.positions, b.positions))


def test_names_of_every_kind_resolve_to_their_loader():
    assert dataset_names() == {"curated": tuple(SETS), "lasa": tuple(LASA_NAMES)}
    assert same(lyapcert.load_dataset("Snake"), load_lasa("Snake"))  # LASA's own default step (5)
    assert same(load_dataset("snake", downsample=1), load_lasa("Snake", downsample=1))  # case-insensitive, as LASA
    assert same(load_dataset("hook"), curated("hook"))  # the curated sets' own step (1)
    assert same(load_dataset("lines", downsample=3), curated("lines").downsample(3))
    assert resolve_kind("lifted_lasa") == "curated" and resolve_kind("Angle") == "lasa"


def test_bench_and_cli_load_through_it(tmp_path):
    from lyapcert.cli import main

    assert same(load_shape("Snake"), load_dataset("Snake")) and same(load_shape("hook", curated_downsample=2),
                                                                     load_dataset("hook", downsample=2))
    with pytest.raises(UnknownNameError, match="curated sets: .*hook.*LASA shapes: .*Snake"):
        load_shape("hooks")  # was: load_lasa's error, naming the LASA shapes only
    assert main(["diagnose", "--curated", "lines", "--out", str(tmp_path / "d")]) == 0


def test_an_unknown_name_lists_every_valid_name():
    with pytest.raises(UnknownNameError) as info:
        load_dataset("hooks")
    msg = str(info.value)
    assert "did you mean 'hook'" in msg and "\n" not in msg
    assert all(n in msg for names in dataset_names().values() for n in names) and ".npz / .csv file" in msg
    with pytest.raises(UnknownNameError, match="unknown LASA shape 'hook'"):  # one kind: that kind's own error
        load_dataset("hook", kind="lasa")
    with pytest.raises(UnknownNameError, match="unknown kind of dataset 'stacked'"):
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
