"""Tests of lyapcert.data: the Demonstrations container and its loaders."""

from __future__ import annotations

import os
import subprocess
import sys
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from lyapcert import data as D
from lyapcert.data.lasa import lasa_dir
from lyapcert.errors import DataError, DimensionError, InvalidInputError, UnknownNameError

REPO = Path(__file__).resolve().parents[2]


def converging_demos(L=3, T=50, n=2, seed=0):
    """L demos from random starts decaying exponentially to the origin (ending exactly there)."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 5.0, T)
    starts = rng.normal(size=(L, n)) * 10
    w = (np.exp(-t) - np.exp(-t[-1])) / (1 - np.exp(-t[-1]))  # 1 -> 0 exactly
    return [s[None, :] * w[:, None] for s in starts], t


# ---------------------------------------------------------------------------------------
# Container basics
# ---------------------------------------------------------------------------------------


def test_from_arrays_basic_properties_and_default_scale():
    pos, t = converging_demos(L=3, T=40, n=3)
    d = D.from_arrays(pos, times=[t] * 3, name="toy")
    assert (d.dim, d.n_demos, d.n_samples, d.name) == (3, 3, 120, "toy")
    np.testing.assert_allclose(d.target, 0.0, atol=1e-12)
    expected_scale = max(np.linalg.norm(p, axis=1).max() for p in pos)
    assert d.scale == pytest.approx(expected_scale)
    np.testing.assert_allclose(d.durations, [5.0, 5.0, 5.0])
    assert all(a.dtype == np.float64 for a in d.positions + d.velocities + d.times)
    X, V = d.stacked()
    assert X.shape == V.shape == (120, 3)
    assert np.linalg.norm(X, axis=1).max() == pytest.approx(1.0)  # default scale -> unit ball
    np.testing.assert_allclose(d.starts(scaled=False), np.stack([p[0] for p in pos]))
    np.testing.assert_allclose(d.starts(), np.stack([p[0] for p in pos]) / d.scale)


def test_arrays_are_readonly_copies():
    pos, t = converging_demos()
    src = [p.copy() for p in pos]
    d = D.from_arrays(src, times=t)
    src[0][0, 0] = 1e6
    assert d.positions[0][0, 0] != 1e6
    with pytest.raises(ValueError):
        d.positions[0][0, 0] = 1.0
    with pytest.raises(ValueError):
        d.target[0] = 1.0
    with pytest.raises(AttributeError):  # frozen
        d.scale = 2.0


def test_stacked_unscaled_concatenates_in_order():
    pos, t = converging_demos(L=2, T=5)
    vel = [np.full_like(p, k + 1.0) for k, p in enumerate(pos)]
    d = D.from_arrays(pos, vel, t)
    X, V = d.stacked(scaled=False)
    np.testing.assert_array_equal(X, np.vstack(pos))
    np.testing.assert_array_equal(V, np.vstack(vel))
    _, Vs = d.stacked()
    np.testing.assert_allclose(Vs, np.vstack(vel) / d.scale)


def test_3d_array_input_and_no_default_time_step():
    pos, _ = converging_demos(L=4, T=10)
    d = D.from_arrays(np.stack(pos), dt=0.5)
    assert d.n_demos == 4
    np.testing.assert_allclose(d.times[2], np.arange(10) * 0.5)
    with pytest.raises(DataError, match=r"no time information: give times= .* or dt="):
        D.from_arrays(pos)  # there is no default sample period
    with pytest.raises(DataError, match="no time information"):
        D.from_arrays(pos, [np.gradient(p, axis=0) for p in pos])  # velocities alone do not give the duration


def test_scaled_coordinates_convention():
    pos, t = converging_demos()
    tgt = np.array([3.0, -1.0])
    pos = [p + tgt for p in pos]
    d = D.from_arrays(pos, times=t, target=tgt, scale=4.0)
    x = np.array([[7.0, 1.0]])
    np.testing.assert_allclose(d.to_scaled(x), [[1.0, 0.5]])
    np.testing.assert_allclose(d.velocity_to_scaled(x), [[1.75, 0.25]])
    np.testing.assert_allclose(d.to_scaled(tgt), [0.0, 0.0])
    # a field learned in scaled coordinates maps back as f = scale * f_s((x - target)/scale)
    A = np.array([[-1.0, 2.0], [-2.0, -1.0]])
    f_s = lambda xs: xs @ A.T  # noqa: E731
    f_data = lambda x: A @ (x - tgt)  # noqa: E731  (the same linear field in data units)
    xd = np.array([5.0, 2.0])
    np.testing.assert_allclose(d.velocity_from_scaled(f_s(d.to_scaled(xd))), f_data(xd))
    with pytest.raises(DimensionError, match=r"\(\.\.\., 2\).*\(4, 3\)"):
        d.to_scaled(np.zeros((4, 3)))


@settings(max_examples=50, deadline=None)
@given(
    x=hnp.arrays(np.float64, hnp.array_shapes(min_dims=1, max_dims=3, min_side=1, max_side=4).map(lambda s: s[:-1] + (3,)),
                 elements=st.floats(-1e6, 1e6, allow_subnormal=False)),
    tgt=hnp.arrays(np.float64, 3, elements=st.floats(-1e3, 1e3)),
    scale=st.floats(1e-3, 1e3),
)
def test_scaled_round_trip_property(x, tgt, scale):
    pos = [np.vstack([tgt + 1.0, tgt]), np.vstack([tgt - 2.0, tgt])]
    d = D.from_arrays(pos, dt=1.0, target=tgt, scale=scale)
    back = d.from_scaled(d.to_scaled(x))
    np.testing.assert_allclose(back, x, rtol=1e-9, atol=1e-9 * (1 + np.abs(tgt).max() + np.abs(x).max()))
    np.testing.assert_allclose(d.velocity_from_scaled(d.velocity_to_scaled(x)), x, rtol=1e-12, atol=0)
    assert d.to_scaled(x).shape == x.shape


# ---------------------------------------------------------------------------------------
# Velocities by finite differences
# ---------------------------------------------------------------------------------------


def test_finite_difference_velocity_linear_exact_nonuniform_times():
    rng = np.random.default_rng(1)
    t = np.cumsum(rng.uniform(0.05, 0.2, size=30))
    b = np.array([2.0, -3.0])
    end = t[-1]
    pos = [(t - end)[:, None] * b[None, :]]  # x(t) = b (t - t_end), ends at the origin
    d = D.from_arrays(pos, times=[t])
    np.testing.assert_allclose(d.velocities[0], np.broadcast_to(b, (30, 2)), rtol=1e-10)


def test_finite_difference_velocity_matches_analytic_curve():
    t = np.linspace(0.0, 2 * np.pi, 400)
    pos = [np.column_stack([np.sin(t), np.cos(t) - 1.0])]  # ends at the origin
    d = D.from_arrays(pos, times=t)
    v_true = np.column_stack([np.cos(t), -np.sin(t)])
    err = np.abs(d.velocities[0] - v_true)
    h = t[1] - t[0]
    assert err[1:-1].max() < h**2  # central differences inside: O(h^2)
    assert err.max() < h  # one-sided at the ends: O(h)
    assert err.max() > 0  # really computed, not copied


# ---------------------------------------------------------------------------------------
# Bad inputs
# ---------------------------------------------------------------------------------------


def test_nan_reports_demo_and_count():
    pos, t = converging_demos(L=3)
    pos[1] = pos[1].copy()
    pos[1][[3, 7], 0] = np.nan
    with pytest.raises(InvalidInputError, match=r"demo 1.*2 NaN and 0 infinite"):
        D.from_arrays(pos, times=t)


def test_inf_reports_demo_and_count():
    pos, t = converging_demos(L=3)
    pos[2] = pos[2].copy()
    pos[2][0, 1] = np.inf
    with pytest.raises(InvalidInputError, match=r"demo 2.*0 NaN and 1 infinite"):
        D.from_arrays(pos, times=t)
    vel = [np.zeros_like(p) for p in converging_demos(L=3)[0]]
    vel[0][4, 0] = -np.inf
    with pytest.raises(InvalidInputError, match=r"velocities of demo 0.*1 infinite"):
        D.from_arrays(converging_demos(L=3)[0], vel, t)


def test_common_target_violation_gives_demo_and_distance():
    pos, t = converging_demos(L=3)
    pos[2] = pos[2] + np.array([3.0, 4.0])  # ends at distance ~5 from the others
    with pytest.raises(DataError) as exc:
        D.from_arrays(pos, times=t)
    msg = str(exc.value)
    assert "demo 2" in msg and "tolerance" in msg and "x the tolerance" in msg
    # mean of final points = (1, 4/3); demo 2 ends at (3, 4): distance 10/3
    assert "3.333" in msg


def test_common_target_against_given_target():
    pos, t = converging_demos(L=2)
    with pytest.raises(DataError, match=r"given target.*demo 0 ends at distance 1 .*demo 1 ends at distance 1 "):
        D.from_arrays(pos, times=t, target=[1.0, 0.0])
    # within tolerance: ok
    d = D.from_arrays(pos, times=t, target=[1e-4, 0.0])
    np.testing.assert_array_equal(d.target, [1e-4, 0.0])
    # the tolerance is target_tol * max|x - target|, checked tightly on both sides
    line = [np.column_stack([np.linspace(10.0, 0.0, 11), np.zeros(11)])]
    with pytest.raises(DataError, match=r"tolerance 0.098 = target_tol 0.01 x data extent 9.8; demo 0 ends at distance 0.2 .*2.04x the tolerance"):
        D.from_arrays(line, dt=1.0, target=[0.2, 0.0])
    D.from_arrays(line, dt=1.0, target=[0.095, 0.0])
    # tolerance can be raised or disabled
    D.from_arrays(pos, times=t, target=[1.0, 0.0], target_tol=0.5)
    D.from_arrays(pos, times=t, target=[1.0, 0.0], target_tol=None)


def test_mismatched_shapes():
    pos, t = converging_demos(L=2, T=20)
    with pytest.raises(DimensionError, match=r"velocities of demo 1.*\(20, 2\).*\(19, 2\)"):
        D.from_arrays(pos, [np.zeros((20, 2)), np.zeros((19, 2))], t)
    with pytest.raises(DataError, match=r"one entry per demo \(2\); got 1"):
        D.from_arrays(pos, [np.zeros((20, 2))], t)
    with pytest.raises(DimensionError, match=r"times of demo 0 must have shape \(20,\).*\(19,\)"):
        D.from_arrays(pos, times=[t[:-1], t])
    with pytest.raises(DimensionError, match=r"dimension n=2; demo 1 has n=3"):
        D.from_arrays([pos[0], np.zeros((20, 3))])
    with pytest.raises(DimensionError, match=r"2-D \(T, n\); got shape \(20,\)"):
        D.from_arrays([np.zeros(20)])
    with pytest.raises(DimensionError, match="wrap a single demo in a list"):
        D.from_arrays(pos[0])


def test_too_few_samples_and_dim_one():
    with pytest.raises(InvalidInputError, match=r"at least 2 samples; demo 1 has 1"):
        D.from_arrays([np.zeros((5, 2)), np.zeros((1, 2))])
    with pytest.raises(DimensionError, match=r">= 2; got n=1"):
        D.from_arrays([np.linspace(1, 0, 10)[:, None]])
    with pytest.raises(DimensionError, match=r"got n=0"):
        D.from_arrays([np.zeros((10, 0))])


def test_empty_and_non_numeric_and_bad_times():
    with pytest.raises(InvalidInputError, match="empty"):
        D.from_arrays([])
    with pytest.raises(InvalidInputError, match="numeric"):
        D.from_arrays([np.array([["a", "b"], ["c", "d"]])])
    with pytest.raises(InvalidInputError, match="complex"):
        D.from_arrays([np.zeros((3, 2), complex)])
    with pytest.raises(InvalidInputError, match="list of arrays"):
        D.from_arrays("positions")
    pos, t = converging_demos(L=1, T=5)
    with pytest.raises(DataError, match=r"strictly increasing.*t\[2\]=1.*t\[3\]=1"):
        D.from_arrays(pos, times=np.array([0.0, 0.5, 1.0, 1.0, 2.0]))
    with pytest.raises(InvalidInputError, match="not both"):
        D.from_arrays(pos, times=t, dt=0.1)
    with pytest.raises(InvalidInputError, match="dt must be a positive"):
        D.from_arrays(pos, dt=0.0)
    with pytest.raises(InvalidInputError, match="scale must be a positive"):
        D.from_arrays(pos, dt=1.0, scale=-1.0)
    with pytest.raises(InvalidInputError, match="scale= explicitly"):
        D.from_arrays([np.zeros((4, 2))], dt=1.0)


def test_a_number_numpy_cannot_judge_is_judged_not_crashed_on():
    # is_finite_real used np.isfinite, which raised TypeError on a Fraction and on an int beyond float's range
    pos, _ = converging_demos(L=1, T=5)
    with pytest.raises(InvalidInputError, match="dt must be a positive finite number"):
        D.from_arrays(pos, dt=10**400)
    d = D.from_arrays(pos, dt=Fraction(1, 4))
    assert d.times[0].tolist() == [0.0, 0.25, 0.5, 0.75, 1.0]


def test_direct_construction_validates():
    p = np.array([[1.0, 0.0], [0.0, 0.0]])
    t = np.array([0.0, 1.0])
    d = D.Demonstrations((p,), (p,), (t,), np.zeros(2), 1.0)
    assert d.name == "demonstrations" and "n_demos=1" in repr(d)
    with pytest.raises(DimensionError, match=r"target must have shape \(2,\)"):
        D.Demonstrations((p,), (p,), (t,), np.zeros(3), 1.0)
    with pytest.raises(InvalidInputError, match="scale"):
        D.Demonstrations((p,), (p,), (t,), np.zeros(2), float("inf"))
    with pytest.raises(DataError, match="times must hold one entry per demo"):
        D.Demonstrations((p, p), (p, p), (t,), np.zeros(2), 1.0)


# ---------------------------------------------------------------------------------------
# Bounding box, downsample, subset
# ---------------------------------------------------------------------------------------


@settings(max_examples=40, deadline=None)
@given(
    pts=hnp.arrays(np.float64, st.tuples(st.integers(2, 8), st.integers(2, 4)), elements=st.floats(-100, 100, allow_subnormal=False)),
    margin=st.just(0.0) | st.floats(1e-3, 1.0),
    scaled=st.booleans(),
)
def test_bounding_box_contains_points_and_target(pts, margin, scaled):
    tgt = pts[-1] + 0.0
    pts = pts.copy()
    pts[0] += 1.0  # guarantee a non-zero extent
    d = D.from_arrays([pts], dt=1.0, target=tgt, target_tol=None)
    lo, hi = d.bounding_box(scaled=scaled, margin=margin)
    X, _ = d.stacked(scaled=scaled)
    allp = np.vstack([X, (np.zeros(d.dim) if scaled else tgt)[None]])
    assert np.all(lo <= allp) and np.all(allp <= hi)
    if margin > 0:  # every side, flat axes included, is pushed strictly outwards
        assert np.all(hi - lo > 0)
        assert np.all(lo < allp.min(axis=0)) and np.all(allp.max(axis=0) < hi)


def test_bounding_box_values_and_degenerate_axis():
    # planar path in 3-D: z is constant, target at the origin
    p = np.array([[4.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 0.0]])
    d = D.from_arrays([p], dt=1.0, scale=2.0)
    lo, hi = d.bounding_box(scaled=False, margin=0.1)
    np.testing.assert_allclose(lo, [-0.4, -0.2, -0.004])
    np.testing.assert_allclose(hi, [4.4, 2.2, 0.004])
    lo_s, hi_s = d.bounding_box(scaled=True, margin=0.1)
    np.testing.assert_allclose(lo_s, lo / 2.0)
    np.testing.assert_allclose(hi_s, hi / 2.0)
    # the box includes the target even when the data do not reach it
    q = np.array([[4.0, 2.0], [1.0, 1.0]])
    d2 = D.from_arrays([q], dt=1.0, target=[0.0, 0.0], target_tol=None)
    lo2, _ = d2.bounding_box(scaled=False, margin=0.0)
    np.testing.assert_allclose(lo2, [0.0, 0.0])
    with pytest.raises(InvalidInputError, match="margin"):
        d.bounding_box(margin=-0.1)


@settings(max_examples=30, deadline=None)
@given(lengths=st.lists(st.integers(4, 30), min_size=1, max_size=4), step=st.integers(1, 3))
def test_downsample_keeps_every_step_th_sample(lengths, step):
    rng = np.random.default_rng(sum(lengths) + step)
    pos = [np.vstack([rng.normal(size=(T - 1, 2)), np.zeros((1, 2))]) for T in lengths]
    d = D.from_arrays(pos, dt=1.0, target=[0.0, 0.0], target_tol=None)
    ds = d.downsample(step)
    for k in range(d.n_demos):
        np.testing.assert_array_equal(ds.positions[k], d.positions[k][::step])
        np.testing.assert_array_equal(ds.velocities[k], d.velocities[k][::step])
        np.testing.assert_array_equal(ds.times[k], d.times[k][::step])
    assert ds.scale == d.scale and np.array_equal(ds.target, d.target) and ds.name == d.name


def test_downsample_and_subset_errors_and_subset():
    pos, t = converging_demos(L=3, T=10)
    d = D.from_arrays(pos, times=t)
    with pytest.raises(InvalidInputError, match="fewer than 2 samples"):
        d.downsample(10)
    assert d.downsample(9).lengths == (2, 2, 2)
    with pytest.raises(InvalidInputError, match="integer >= 1"):
        d.downsample(0)
    s = d.subset([2, 0])
    assert s.n_demos == 2 and s.scale == d.scale
    np.testing.assert_array_equal(s.positions[0], d.positions[2])
    np.testing.assert_array_equal(d.subset(-1).positions[0], d.positions[2])
    with pytest.raises(InvalidInputError, match="out of range for 3 demos"):
        d.subset([3])
    with pytest.raises(InvalidInputError, match="at least one"):
        d.subset([])


# ---------------------------------------------------------------------------------------
# NPZ and CSV
# ---------------------------------------------------------------------------------------


def test_npz_round_trip_per_demo_layout(tmp_path):
    pos, _ = converging_demos(L=3, T=12, n=3)
    pos[1] = pos[1][:7]  # different lengths need the per-demo layout
    pos[1][-1] = 0.0
    times = [np.sort(np.random.default_rng(k).uniform(0, 3, len(p))) for k, p in enumerate(pos)]
    d = D.from_arrays(pos, times=times, name="robot", scale=7.5)
    path = D.save_npz(d, tmp_path / "demos.bin")
    assert path.exists() and path.name == "demos.bin"
    e = D.load_npz(path)
    assert (e.name, e.scale, e.n_demos, e.lengths) == ("robot", 7.5, 3, (12, 7, 12))
    for a, b in zip(d.positions + d.velocities + d.times, e.positions + e.velocities + e.times):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(d.target, e.target)
    assert D.load_npz(path, name="other").name == "other"


def test_npz_stacked_layout(tmp_path):
    pos, t = converging_demos(L=2, T=15)
    P = np.stack(pos) + 1.0
    np.savez(tmp_path / "stacked.npz", positions=P, times=t, target=np.array([1.0, 1.0]))
    d = D.load_npz(tmp_path / "stacked.npz")
    assert d.name == "stacked" and d.n_demos == 2
    np.testing.assert_array_equal(d.target, [1.0, 1.0])
    np.testing.assert_allclose(d.velocities[0], np.gradient(P[0], t, axis=0))
    V = np.ones_like(P)
    np.savez(tmp_path / "s2.npz", positions=P, velocities=V, times=np.stack([t, t]))
    d2 = D.load_npz(tmp_path / "s2.npz")
    np.testing.assert_array_equal(d2.velocities[1], V[1])
    np.testing.assert_allclose(d2.target, [1.0, 1.0])  # mean of final points


def test_npz_errors(tmp_path):
    np.savez(tmp_path / "bad.npz", pos=np.zeros((2, 3, 2)), t=np.arange(3))
    with pytest.raises(DataError, match=r"'positions'.*'positions_0'.*found keys \['pos', 't'\]"):
        D.load_npz(tmp_path / "bad.npz")
    np.savez(tmp_path / "gap.npz", positions_0=np.zeros((3, 2)), positions_2=np.zeros((3, 2)))
    with pytest.raises(DataError, match=r"indices \[0, 2\]"):
        D.load_npz(tmp_path / "gap.npz")
    np.savez(tmp_path / "flat.npz", positions=np.zeros((3, 2)))
    with pytest.raises(DimensionError, match=r"3-D"):
        D.load_npz(tmp_path / "flat.npz")


ROBOT_CSV = """demo, t, x, y, z
a,0.0,0.3,0.1,0.5
a,0.5,0.2,0.05,0.5
b,0.0,-0.2,0.4,0.6
a,1.0,0.1,0.0,0.5
b,0.2,-0.1,0.2,0.55
b,0.4,0.1,0.0,0.5
"""


def test_csv_robot_path_3d(tmp_path):
    f = tmp_path / "robot.csv"
    f.write_text(ROBOT_CSV)
    d = D.load_csv(f)
    assert (d.name, d.dim, d.n_demos, d.lengths) == ("robot", 3, 2, (3, 3))
    np.testing.assert_allclose(d.positions[0], [[0.3, 0.1, 0.5], [0.2, 0.05, 0.5], [0.1, 0.0, 0.5]])
    np.testing.assert_allclose(d.times[1], [0.0, 0.2, 0.4])
    np.testing.assert_allclose(d.target, [0.1, 0.0, 0.5])
    # demo a is linear in t: x' = -0.2, y' = -0.1, z' = 0
    np.testing.assert_allclose(d.velocities[0], np.tile([-0.2, -0.1, 0.0], (3, 1)), atol=1e-12)


def test_csv_numbered_columns_and_velocities(tmp_path):
    f = tmp_path / "num.csv"
    rows = ["demo,t,x2,x1,v1,v2"]
    for k in range(2):
        for i in range(4):  # x1 = 3 - t, x2 = 2 (3 - t); stored velocities deliberately not the FD ones
            rows.append(f"{k},{i},{(3 - i) * 2},{3 - i},{k + 10},{k + 20}")
    f.write_text("\n".join(rows) + "\n")
    d = D.load_csv(f)
    np.testing.assert_allclose(d.positions[1][:, 0], [3, 2, 1, 0])  # x1 first
    np.testing.assert_allclose(d.positions[1][:, 1], [6, 4, 2, 0])
    np.testing.assert_allclose(d.velocities[1], np.tile([11.0, 21.0], (4, 1)))
    f.write_text("demo,t,x2,x1,x10,v1,v2\n0,0,1,1,1,0,0\n0,1,0,0,0,0,0\n")  # x10 sorts after x2
    with pytest.raises(DimensionError, match=r"2 velocity columns \['v1', 'v2'\] for 3 position columns \['x1', 'x2', 'x10'\]"):
        D.load_csv(f)


def test_csv_errors(tmp_path):
    f = tmp_path / "m.csv"
    f.write_text("id,time,x,y\n0,0,1,1\n")
    with pytest.raises(DataError, match=r"missing required column\(s\) \['demo', 't'\]; header is \['id', 'time', 'x', 'y'\]"):
        D.load_csv(f)
    f.write_text("demo,t,a,b\n0,0,1,1\n0,1,0,0\n")
    with pytest.raises(DataError, match=r"no position columns.*header is \['demo', 't', 'a', 'b'\]"):
        D.load_csv(f)
    d = D.load_csv(f, position_columns=["a", "b"])
    assert d.dim == 2
    f.write_text("demo,t,x,y\n0,0,1,oops\n")
    with pytest.raises(InvalidInputError, match=r"line 2, column 'y'.*'oops'"):
        D.load_csv(f)


# ---------------------------------------------------------------------------------------
# LASA
# ---------------------------------------------------------------------------------------


def test_lasa_names_match_the_dataset_files():
    files = sorted(p.stem for p in lasa_dir().glob("*.mat"))
    assert len(D.LASA_NAMES) == 30 == len(set(D.LASA_NAMES))
    assert sorted(D.LASA_NAMES) == files
    assert set(D.LASA_HARDEST6) <= set(D.LASA_NAMES)
    assert D.LASA_NAMES[-4:] == tuple(f"Multi_Models_{i}" for i in range(1, 5))


@pytest.mark.parametrize("name", D.LASA_NAMES)
def test_lasa_loads_every_shape(name):
    d = D.load_lasa(name)
    assert (d.name, d.n_demos, d.dim, d.lengths) == (name, 7, 2, (200,) * 7)
    assert d.n_samples == 1400
    np.testing.assert_array_equal(d.target, [0.0, 0.0])
    X, _ = d.stacked()
    assert 0.99 < np.linalg.norm(X, axis=1).max() <= 1.0 + 1e-12  # downsampled after scaling
    assert d.scale > 1.0  # millimetres


def test_lasa_downsample_after_target_and_fresh_containers():
    full = D.load_lasa("Snake", downsample=1)
    assert full.lengths == (1000,) * 7
    np.testing.assert_array_equal([p[-1] for p in full.positions], np.zeros((7, 2)))
    d5 = D.load_lasa("Snake")
    np.testing.assert_array_equal(d5.positions[3], full.positions[3][::5])
    np.testing.assert_array_equal(d5.velocities[3], full.velocities[3][::5])
    assert d5.scale == full.scale
    assert D.load_lasa("Snake") is not d5
    assert D.load_lasa("snake").name == "Snake" and D.load_lasa("MULTI_MODELS_2").name == "Multi_Models_2"


def test_lasa_typo_suggests_close_match():
    with pytest.raises(UnknownNameError, match=r"'Snak'.*did you mean 'Snake'.*valid names:.*Multi_Models_4"):
        D.load_lasa("Snak")
    with pytest.raises(UnknownNameError, match="did you mean 'Leaf_1'"):
        D.load_lasa("Leaf1")
    with pytest.raises(UnknownNameError, match="valid names"):
        D.load_lasa("qqqqqqqq")


def test_lasa_import_prints_nothing():
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    code = "import lyapcert.data as d; x = d.load_lasa('Snake'); assert x.n_demos == 7"
    res = subprocess.run([sys.executable, "-c", code], cwd=REPO, env=env, capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    assert res.stdout == ""
