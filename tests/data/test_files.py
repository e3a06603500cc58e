"""Every mistake in a demonstration file raises one lyapcert error with a one-line message
saying what was expected and what was found (issue #15); the 3-D example files agree."""

from __future__ import annotations

import re
import zipfile
from pathlib import Path

import numpy as np
import pytest

import lyapcert.data as D
from lyapcert.errors import DataError, DimensionError, InvalidInputError, LyapcertError

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "data"


def demos(L=2, T=6, n=2):
    """``L`` demos of ``T`` samples decaying linearly to the origin, and their times."""
    w = np.linspace(1.0, 0.0, T)
    starts = np.arange(1.0, 1.0 + L * n).reshape(L, n)
    return np.stack([s[None, :] * w[:, None] for s in starts]), np.linspace(0.0, 1.0, T)


def raises(cls, fragment, load, *args, **kw):
    """``load(*args, **kw)`` raises ``cls`` with ``fragment`` in a one-line message."""
    with pytest.raises(cls) as info:
        load(*args, **kw)
    msg = str(info.value)
    assert fragment in msg, msg
    assert "\n" not in msg and "allow_pickle" not in msg, msg
    return msg


# ---------------------------------------------------------------------------------------
# NPZ: the file itself
# ---------------------------------------------------------------------------------------


def test_npz_missing_file_and_directory(tmp_path):
    msg = raises(DataError, "no such file; expected a .npz archive", D.load_npz, tmp_path / "nope.npz")
    assert msg.startswith(str(tmp_path / "nope.npz"))
    raises(DataError, "is a directory; expected a .npz archive", D.load_npz, tmp_path)


def test_npz_empty_file_random_bytes_and_npy(tmp_path):
    p = tmp_path / "d.npz"
    p.write_bytes(b"")
    raises(DataError, "is not a .npz archive: the file is empty (0 bytes)", D.load_npz, p)
    p.write_bytes(bytes(range(7, 107)))
    raises(DataError, "found 100 bytes starting with b'\\x07\\x08", D.load_npz, p)
    np.save(tmp_path / "single.npy", demos()[0])
    raises(DataError, "holds a single .npy array (write a .npz archive with numpy.savez", D.load_npz, tmp_path / "single.npy")


def test_npz_truncated_and_corrupt_archives(tmp_path):
    pos, t = demos()
    np.savez(tmp_path / "ok.npz", positions=pos, times=t)
    raw = (tmp_path / "ok.npz").read_bytes()
    (tmp_path / "cut.npz").write_bytes(raw[: len(raw) // 2])
    raises(DataError, "starts like a zip archive but its", D.load_npz, tmp_path / "cut.npz")
    bad = bytearray(raw)
    bad[raw.index(b"\x93NUMPY") + 140] ^= 0xFF  # inside the positions data: the CRC fails
    (tmp_path / "crc.npz").write_bytes(bytes(bad))
    raises(DataError, "is a zip archive but not a readable .npz archive (truncated or corrupt?)", D.load_npz, tmp_path / "crc.npz")
    with zipfile.ZipFile(tmp_path / "zip.npz", "w") as z:
        z.writestr("positions", "not an array")
    raises(DataError, "entry 'positions' is not a NumPy array", D.load_npz, tmp_path / "zip.npz")


def test_npz_empty_archive(tmp_path):
    np.savez(tmp_path / "e.npz")
    raises(DataError, "holds no arrays; expected a 'positions' array (L, T, n) or keys 'positions_0'", D.load_npz, tmp_path / "e.npz")


def test_npz_ragged_stacked_demos_are_refused_without_unpickling(tmp_path):
    ragged = np.empty(2, dtype=object)
    ragged[0], ragged[1] = np.zeros((3, 2)), np.zeros((4, 2))
    np.savez(tmp_path / "r.npz", positions=ragged)
    raises(DataError, "entry 'positions' is not a plain numeric array (an object array", D.load_npz, tmp_path / "r.npz")
    msg = raises(DataError, "store demos of different lengths as 'positions_0', 'positions_1'", D.load_npz, tmp_path / "r.npz")
    assert "pickle" not in msg.replace("unpickle", "")


# ---------------------------------------------------------------------------------------
# NPZ: keys, shapes and values
# ---------------------------------------------------------------------------------------


def test_npz_unknown_key_is_refused_with_a_suggestion(tmp_path):
    pos, t = demos()
    np.savez(tmp_path / "k.npz", positions=pos, times=t, velocity=pos)
    raises(DataError, "unexpected key(s) ['velocity'] (did you mean 'velocity' -> 'velocities'?)", D.load_npz, tmp_path / "k.npz")


def test_npz_mixed_layouts_and_stray_per_demo_keys(tmp_path):
    pos, t = demos()
    np.savez(tmp_path / "m.npz", positions=pos, times=t, positions_0=pos[0])
    raises(DataError, "mixes the two layouts: stacked key(s) ['positions', 'times'] and per-demo key(s) ['positions_0']", D.load_npz, tmp_path / "m.npz")
    np.savez(tmp_path / "s.npz", positions_0=pos[0], times_0=t, times_3=t)
    raises(DataError, "['times_3'] belong to no demo; the positions are positions_0..positions_0", D.load_npz, tmp_path / "s.npz")


def test_npz_wrong_shapes_name_the_file(tmp_path):
    pos, t = demos()
    np.savez(tmp_path / "t.npz", positions=pos, times=np.stack([t, t])[:, :-1])
    msg = raises(DimensionError, "times of demo 0 must have shape (6,) to match its positions; got (5,)", D.load_npz, tmp_path / "t.npz")
    assert msg.startswith(str(tmp_path / "t.npz") + ": ")
    np.savez(tmp_path / "g.npz", positions=pos, times=t, target=np.zeros(3))
    raises(DimensionError, "target must have shape (2,); got (3,)", D.load_npz, tmp_path / "g.npz")
    np.savez(tmp_path / "s.npz", positions=pos, times=t, scale=np.ones(2))
    raises(InvalidInputError, "'scale' must be one positive number; got dtype float64, shape (2,)", D.load_npz, tmp_path / "s.npz")
    np.savez(tmp_path / "n.npz", positions=pos, times=t, name=np.array(3))
    raises(DataError, "'name' must be a 0-d string; got dtype int64, shape ()", D.load_npz, tmp_path / "n.npz")


def test_npz_nan_and_inf_name_the_file(tmp_path):
    pos, t = demos()
    pos[1, 2, 0], pos[1, 3, 1] = np.nan, np.inf
    np.savez(tmp_path / "f.npz", positions=pos, times=t)
    msg = raises(InvalidInputError, "positions of demo 1 must be finite; got 1 NaN and 1 infinite entries", D.load_npz, tmp_path / "f.npz")
    assert msg.startswith(str(tmp_path / "f.npz"))


@pytest.mark.parametrize("big", [1e308, 1e200, -1e151])
def test_huge_values_are_refused_instead_of_overflowing(tmp_path, big):
    pos, t = demos()
    pos[0, 0, 0] = big
    np.savez(tmp_path / "h.npz", positions=pos, times=t)
    raises(InvalidInputError, "positions of demo 0 must have entries of magnitude at most 1e+150", D.load_npz, tmp_path / "h.npz")


def test_finite_difference_velocities_that_overflow_are_refused():
    pos, _ = demos()
    times = np.arange(6) * 1e-300
    raises(InvalidInputError, "the finite-difference velocities of demo 0 overflow float64: its smallest time step 1e-300", D.from_arrays, list(pos), times=times)


def test_a_scale_too_small_for_the_data_is_refused():
    pos, t = demos()
    raises(InvalidInputError, "scale 1e-308 is too small for these data", D.from_arrays, list(pos), times=t, scale=1e-308)


def test_npz_without_times_needs_dt(tmp_path):
    pos, t = demos()
    np.savez(tmp_path / "nt.npz", positions=pos)
    raises(DataError, "has no 'times': pass dt= (lyapcert fit: --dt; the sample period, in the file's time unit)", D.load_npz, tmp_path / "nt.npz")
    d = D.load_npz(tmp_path / "nt.npz", dt=0.2)
    np.testing.assert_allclose(d.times[1], np.arange(6) * 0.2)
    np.savez(tmp_path / "pd.npz", positions_0=pos[0], positions_1=pos[1][2:])
    raises(DataError, "has no 'times_k': pass dt=", D.load_npz, tmp_path / "pd.npz")
    assert D.load_npz(tmp_path / "pd.npz", dt=1.0).lengths == (6, 4)


def test_npz_with_times_refuses_dt(tmp_path):
    pos, t = demos()
    np.savez(tmp_path / "wt.npz", positions=pos, times=t)
    raises(InvalidInputError, "stores 'times', so dt= must not be given (got dt=0.1)", D.load_npz, tmp_path / "wt.npz", dt=0.1)


def test_npz_target_and_target_tol_keywords(tmp_path):
    pos, t = demos()
    pos = pos + np.array([1.0, 1.0])
    pos[1, -1] += 0.2  # demo 1 stops short of the target
    np.savez(tmp_path / "tg.npz", positions=pos, times=t, target=np.array([1.0, 1.0]))
    raises(DataError, "do not share a common given target", D.load_npz, tmp_path / "tg.npz")
    d = D.load_npz(tmp_path / "tg.npz", target=None, target_tol=0.2)  # None keeps the stored target
    np.testing.assert_array_equal(d.target, [1.0, 1.0])
    d = D.load_npz(tmp_path / "tg.npz", target=[1.1, 1.1], target_tol=None)
    np.testing.assert_array_equal(d.target, [1.1, 1.1])


# ---------------------------------------------------------------------------------------
# CSV
# ---------------------------------------------------------------------------------------


def write(tmp_path, text, name="d.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_csv_missing_file(tmp_path):
    raises(DataError, "no such file; expected a CSV file", D.load_csv, tmp_path / "nope.csv")


def test_csv_without_header_row_says_a_header_is_expected(tmp_path):
    p = write(tmp_path, "0,0.0,1,1\n0,1.0,0,0\n")
    msg = raises(DataError, "has no header row: its first row ['0', '0.0', '1', '1'] holds numbers; a header row is expected", D.load_csv, p)
    assert "'demo' (demo id), 't' (time), positions 'x1'..'xn'" in msg
    assert "for 4 columns e.g. 'demo,t,x1,x2'" in msg and "duplicate" not in msg


def test_csv_ragged_rows(tmp_path):
    p = write(tmp_path, "demo,t,x,y\n0,0,1,1\n0,1,0\n")
    raises(DataError, "line 3: expected 4 fields as in the header ['demo', 't', 'x', 'y'], got 3", D.load_csv, p)
    p = write(tmp_path, "demo,t,x,y\n0,0,1,1,7\n0,1,0,0\n")
    raises(DataError, "line 2: expected 4 fields as in the header ['demo', 't', 'x', 'y'], got 5", D.load_csv, p)


def test_csv_non_numeric_nan_and_huge_cells(tmp_path):
    raises(InvalidInputError, "line 3, column 'x': expected a number, got 'one'", D.load_csv, write(tmp_path, "demo,t,x,y\n0,0,1,1\n0,1,one,0\n"))
    p = write(tmp_path, "demo,t,x,y\na,0,1,1\na,1,0,0\nb,0,nan,1\nb,1,0,0\n")
    msg = raises(InvalidInputError, "positions of demo 1 must be finite; got 1 NaN", D.load_csv, p)
    assert msg.endswith("(demos are numbered by first appearance of their id: 0='a', 1='b')")
    raises(InvalidInputError, "magnitude at most 1e+150", D.load_csv, write(tmp_path, "demo,t,x,y\n0,0,1e308,1\n0,1,0,0\n"))


def test_csv_binary_file_and_bom(tmp_path):
    p = tmp_path / "b.csv"
    p.write_bytes(b"\xff\xfe\x00demo")
    raises(DataError, "is not UTF-8 CSV text", D.load_csv, p)
    p.write_bytes("\ufeffdemo,t,x,y\n0,0,1,1\n0,1,0,0\n".encode())  # as spreadsheets write it
    assert D.load_csv(p).n_demos == 1


def test_csv_time_column_or_dt(tmp_path):
    p = write(tmp_path, "demo,x,y\n0,1,1\n0,0.5,0.5\n0,0,0\n")
    msg = raises(DataError, "missing required column(s) ['t']", D.load_csv, p)
    assert "(or pass dt=, lyapcert fit: --dt, for samples evenly spaced in time)" in msg
    d = D.load_csv(p, dt=0.5)
    np.testing.assert_allclose(d.times[0], [0.0, 0.5, 1.0])
    np.testing.assert_allclose(d.velocities[0], -np.ones((3, 2)))
    p = write(tmp_path, "demo,t,x,y\n0,0,1,1\n0,1,0,0\n")
    raises(InvalidInputError, "has a 't' column, so dt= must not be given (got dt=0.5)", D.load_csv, p, dt=0.5)


def test_csv_target_and_target_tol_keywords(tmp_path):
    p = write(tmp_path, "demo,t,x,y\n0,0,2,2\n0,1,1,1\n1,0,3,1\n1,1,1.2,1\n")
    raises(DataError, "do not share a common", D.load_csv, p)
    d = D.load_csv(p, target=[1.0, 1.0], target_tol=0.2)
    np.testing.assert_array_equal(d.target, [1.0, 1.0])


def test_messages_are_one_lyapcert_error(tmp_path):
    """What the CLI relies on: a LyapcertError, never a bare OSError/ValueError/TypeError."""
    for text in ["", "\n\n", "demo,t\n", "x,y\n1,2\n", "demo,t,x,y\n0,0,1,1\n"]:
        with pytest.raises(LyapcertError):
            D.load_csv(write(tmp_path, text))


# ---------------------------------------------------------------------------------------
# The 3-D example files
# ---------------------------------------------------------------------------------------


def test_example_3d_npz_and_csv_agree():
    a = D.load_npz(EXAMPLES / "demo3d.npz")
    b = D.load_csv(EXAMPLES / "demo3d.csv")
    assert (a.name, a.dim, a.n_demos, a.lengths) == ("demo3d", 3, 3, (31, 31, 31))
    assert (b.name, b.dim, b.n_demos, b.lengths) == (a.name, a.dim, a.n_demos, a.lengths)
    for x, y in zip(a.positions + a.velocities + a.times, b.positions + b.velocities + b.times):
        np.testing.assert_array_equal(x, y)
    np.testing.assert_array_equal(a.target, np.zeros(3))
    np.testing.assert_array_equal(b.target, a.target)
    assert a.scale == b.scale and a.durations.tolist() == [3.0, 3.0, 3.0]


def test_example_generator_is_committed_beside_the_data():
    script = (EXAMPLES / "make_demo3d.py").read_text()
    assert "demo3d.npz" in script and "demo3d.csv" in script
    header = (EXAMPLES / "demo3d.csv").read_text().splitlines()[0]
    assert re.fullmatch(r"demo,t,x,y,z", header)
