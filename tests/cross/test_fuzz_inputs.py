"""Fuzzing the file loaders (issue #15): ``load_npz``, ``load_csv`` and ``load_model`` fed
random bytes, truncated or bit-flipped valid files, wrong keys, wrong shapes, NaN/inf, huge
values and ragged rows.

The property: either a valid result comes back whose arrays are all finite (for demos
including the scaled coordinates training uses), or a :class:`LyapcertError` is raised. Any
other exception type fails the test, and so does any non-finite output.
"""

from __future__ import annotations

import copy
import io
import json
import os
import warnings

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import lyapcert.data as D
from lyapcert.dynamics import StableDynamics, load_model
from lyapcert.energies import make, names
from lyapcert.errors import LyapcertError

FUZZ = settings(
    max_examples=int(os.environ.get("LYAPCERT_FUZZ_EXAMPLES", 80)), deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow]
)
#: Values that break naive loaders: non-finite, huge, tiny, signed zero.
SPECIAL = [np.nan, np.inf, -np.inf, 1e308, -1e308, 1e200, 1e151, 1e150, 1e-308, 5e-324, -0.0]
SPECIAL_CELLS = ["nan", "inf", "-inf", "1e308", "1e400", "1e-320", "", "abc", "0x1", " 1 ", "1,5"]


def converging(L: int, T: int, n: int) -> np.ndarray:
    """``(L, T, n)`` demos moving linearly to the origin."""
    w = np.linspace(1.0, 0.0, T) if T > 1 else np.ones(1)
    starts = np.arange(1.0, 1.0 + L * n).reshape(L, n)
    return starts[:, None, :] * w[None, :, None]


def npz_bytes(**arrays) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


VALID_NPZ = npz_bytes(positions=converging(2, 5, 3), times=np.linspace(0.0, 1.0, 5))


def check_demos(load, path, **kw) -> None:
    """The property for the demonstration loaders."""
    try:
        d = load(path, **kw)
    except LyapcertError as exc:
        event(type(exc).__name__)  # the outcomes show with --hypothesis-show-statistics
        return
    event("loaded")
    arrays = d.positions + d.velocities + d.times + (d.target, *d.stacked(), d.starts())
    assert all(np.isfinite(a).all() for a in arrays)
    assert np.isfinite(d.scale) and d.scale > 0
    assert all(c.isprintable() or c == " " for c in d.name)  # a file's name never drives a terminal


@st.composite
def damaged(draw, valid: bytes) -> bytes:
    """Random bytes, or ``valid`` truncated, or ``valid`` with one byte flipped."""
    kind = draw(st.sampled_from(["random", "truncated", "flipped"]))
    if kind == "random":
        return draw(st.binary(max_size=400))
    if kind == "truncated":
        return valid[: draw(st.integers(0, len(valid) - 1))]
    raw = bytearray(valid)
    raw[draw(st.integers(0, len(raw) - 1))] ^= draw(st.integers(1, 255))
    return bytes(raw)


def poison(draw, arr: np.ndarray) -> np.ndarray:
    """``arr``, sometimes with one or two entries replaced by special values."""
    arr = np.array(arr, dtype=np.float64)
    if arr.size:
        for _ in range(draw(st.sampled_from([0, 0, 0, 0, 1, 2]))):
            arr.flat[draw(st.integers(0, arr.size - 1))] = draw(st.sampled_from(SPECIAL))
    return arr


def sometimes(draw, usual, *others):
    """``usual`` three times in four, else one of ``others``."""
    return draw(st.sampled_from([usual] * 3 * len(others) + list(others)))


@st.composite
def npz_contents(draw) -> dict[str, np.ndarray]:
    """The arrays of an ``.npz`` file: mostly sensible, with wrong keys, shapes and values mixed in."""
    L, T, n = draw(st.integers(1, 3)), sometimes(draw, 4, 1, 2), sometimes(draw, 2, 1, 3)
    pos = poison(draw, converging(L, T, n) * sometimes(draw, 1.0, 1e-300, 1e140, 1e300))
    times = np.linspace(0.0, 1.0, T) * sometimes(draw, 1.0, 1e-300, -1.0, 1e300)
    out: dict[str, np.ndarray] = {}
    if draw(st.booleans()):
        out["positions"] = sometimes(draw, pos, pos[..., 0], pos[0])
        if sometimes(draw, True, False):
            out["times"] = poison(draw, sometimes(draw, times, np.stack([times] * L), times[:-1]))
        if sometimes(draw, False, True):
            out["velocities"] = poison(draw, sometimes(draw, -pos, pos[:, :-1]))
    else:
        for k in range(L):
            out[f"positions_{k + sometimes(draw, 0, 1)}"] = pos[k]
            if sometimes(draw, True, False):
                out[f"times_{k}"] = poison(draw, times)
    if sometimes(draw, False, True):
        out["target"] = poison(draw, np.zeros(draw(st.integers(n - 1, n + 1))))
    if sometimes(draw, False, True):
        out["scale"] = np.array(draw(st.sampled_from([1.0, 0.0, -1.0, np.nan, 1e-308, 1e308])))
    if sometimes(draw, False, True):
        key = draw(st.sampled_from(["name", "velocity", "t", "positions_x", "scale"]))
        out[key] = draw(st.sampled_from([np.array("demo"), np.array("a\x1b[2Jb\r\u202e"), np.array(3), np.zeros(2),
                                         np.array(["a", "b"])]))
    return out


DT = st.sampled_from([None] * 8 + [0.1, 1e-300, 0.0, -1.0, np.nan])


@FUZZ
@given(raw=damaged(VALID_NPZ))
def test_fuzz_npz_bytes(tmp_path, raw):
    path = tmp_path / "f.npz"
    path.write_bytes(raw)
    check_demos(D.load_npz, path)


@FUZZ
@given(contents=npz_contents(), dt=DT)
def test_fuzz_npz_contents(tmp_path, contents, dt):
    path = tmp_path / "f.npz"
    path.write_bytes(npz_bytes(**contents))
    check_demos(D.load_npz, path, dt=dt)


@st.composite
def csv_text(draw) -> str:
    """A CSV file: a header (or none, or a wrong one), then rows with good or bad cells."""
    header = draw(st.sampled_from(["demo,t,x,y", "demo,t,x1,x2,x3", "demo,t,x,y,vx,vy", "demo,x,y", "t,x,y", "", "0,0.0,1,1"]))
    width = max(len(header.split(",")), 2)
    rows = [header] if header else []
    L, T = draw(st.integers(1, 3)), draw(st.integers(1, 4))
    for k in range(L):
        for i, w in enumerate(np.linspace(1.0, 0.0, T)):
            cells = [str(k), repr(i * 0.5)] + [repr(float((j + k + 1) * w)) for j in range(width - 2)]
            if draw(st.integers(0, 5)) == 0:
                cells[draw(st.integers(0, len(cells) - 1))] = draw(st.sampled_from(SPECIAL_CELLS))
            if draw(st.integers(0, 7)) == 0:
                cells = cells[: draw(st.integers(0, len(cells)))] if draw(st.booleans()) else cells + ["9"]
            rows.append(",".join(cells))
    return "\n".join(rows) + draw(st.sampled_from(["\n", "", "\n\n"]))


@FUZZ
@given(text=csv_text(), dt=DT)
def test_fuzz_csv_contents(tmp_path, text, dt):
    path = tmp_path / "f.csv"
    path.write_text(text)
    check_demos(D.load_csv, path, dt=dt)


@FUZZ
@given(raw=st.one_of(st.binary(max_size=300), st.text(alphabet="demotxy0123456789.,-+e\n\r\"' \x00", max_size=200).map(str.encode)))
def test_fuzz_csv_bytes(tmp_path, raw):
    path = tmp_path / "f.csv"
    path.write_bytes(raw)
    check_demos(D.load_csv, path)


# ---------------------------------------------------------------------------------------
# model files
# ---------------------------------------------------------------------------------------


def base_models() -> dict[str, dict]:
    """The dicts saved for small models of three families."""
    torch.manual_seed(0)
    energies = {"ref": make("ref", 2, hidden=(4,), terms=2), "qf": make("qf", 2), "icnn": make("icnn", 2, hidden=(4,))}
    return {k: StableDynamics(e, hidden=(4,)).to_file_dict({"scale": 1.0}) for k, e in energies.items()}


BASES = base_models()


def torch_bytes(obj) -> bytes:
    buf = io.BytesIO()
    torch.save(obj, buf)
    return buf.getvalue()


VALID_MODEL = torch_bytes(BASES["ref"])
JUNK = [1, -1, "x", None, 1e308, True, [4], [2, 2], {}, torch.zeros(2), torch.tensor([np.nan])]
CONFIG_VALUES = [-1, 0, 3, 0.5, 1e308, "tanh", "relative", None, True, [4], [2, 2], [], "x"]


def mutate_state_dict(draw, sd: dict) -> None:
    """Replace, reshape, poison or drop one tensor of ``sd``."""
    key = draw(st.sampled_from(sorted(sd)))
    how = draw(st.sampled_from(["drop", "shape", "nan", "inf", "int", "junk", "rename"]))
    if not (isinstance(key, str) and isinstance(sd[key], torch.Tensor) and sd[key].is_floating_point()):
        how = "drop"  # an earlier edit put junk here
    if how == "drop":
        del sd[key]
    elif how == "shape":
        sd[key] = torch.zeros(tuple(draw(st.lists(st.integers(0, 4), max_size=3))), dtype=torch.float64)
    elif how in ("nan", "inf"):
        sd[key] = sd[key].clone()
        if sd[key].numel():
            sd[key].view(-1)[0] = float(how)
    elif how == "int":
        sd[key] = sd[key].to(torch.int64)
    elif how == "junk":
        sd[key] = draw(st.sampled_from(JUNK))
    else:
        sd[key + "_"] = sd.pop(key)


def json_object(text):
    """The JSON object ``text`` holds, or None."""
    try:
        value = json.loads(text)
    except (TypeError, ValueError):
        return None
    return value if isinstance(value, dict) else None


@st.composite
def edited_model(draw) -> dict:
    """A saved model dict with one to three edits of its entries, configs or weights."""
    obj = copy.deepcopy(BASES[draw(st.sampled_from(sorted(BASES)))])
    for _ in range(draw(st.integers(1, 3))):
        holder = obj["energy"] if draw(st.booleans()) and isinstance(obj.get("energy"), dict) else obj
        what = draw(st.sampled_from(["delete", "junk", "family", "config", "weights", "json"]))
        keys = sorted(holder)
        if what == "delete" and keys:
            del holder[draw(st.sampled_from(keys))]
        elif what == "junk" and keys:
            holder[draw(st.sampled_from(keys))] = draw(st.sampled_from(JUNK))
        elif what == "family":
            holder["family"] = draw(st.sampled_from(list(names()) + ["nope", ""]))
        elif what == "config" and isinstance(config := json_object(holder.get("config_json")), dict):
            key = draw(st.sampled_from(sorted(config) + ["unknown_option"]))
            holder["config_json"] = json.dumps({**config, key: draw(st.sampled_from(CONFIG_VALUES))})
        elif what == "json" and "config_json" in holder:
            holder["config_json"] = draw(st.sampled_from(["", "{", "[]", "null", '{"hidden": NaN}']))
        else:
            sd = holder.get("state_dict", holder.get("net_state_dict"))
            if isinstance(sd, dict) and sd:
                mutate_state_dict(draw, sd)
    return obj


def check_model(path) -> None:
    """The property for :func:`load_model` (no warning mentioning ``weights_only`` either)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            model, extra = load_model(path)
        except LyapcertError as exc:
            model, extra, error = None, None, exc
    assert not [w for w in caught if "weights_only" in str(w.message)]
    if model is None:
        event(type(error).__name__)
        assert "weights_only" not in str(error)
        return
    event("loaded")
    assert isinstance(extra, dict)
    assert all(torch.isfinite(t).all() for t in model.state_dict().values())


@FUZZ
@given(raw=damaged(VALID_MODEL))
def test_fuzz_model_bytes(tmp_path, raw):
    path = tmp_path / "model.pt"
    path.write_bytes(raw)
    check_model(path)


@FUZZ
@given(obj=edited_model())
def test_fuzz_model_contents(tmp_path, obj):
    path = tmp_path / "model.pt"
    path.write_bytes(torch_bytes(obj))
    check_model(path)


@pytest.mark.parametrize("family", sorted(BASES))
def test_unedited_base_models_load(tmp_path, family):
    """The fuzzed files start from models that load (so the edits are what is refused)."""
    path = tmp_path / "model.pt"
    path.write_bytes(torch_bytes(BASES[family]))
    model, extra = load_model(path)
    assert extra == {"scale": 1.0} and model.energy.family == family


# ----------------------------------------------------------------------------- the command line
#: Values that break naive option parsers: empty, signs, huge, non-finite, non-numeric, lists.
NASTY_VALUES = ["", "-1", "0", "1e23", str(10**23), "nan", "inf", "-inf", "1e-320", "abc", "1,2", "-1,-1,1,1", ",",
                "0x10", " 3 ", "٣", "1_000", "[1]", "=", "--x"]
#: Options that take a value, per sub-command (the parsers' own lists would include the paths).
VALUED_OPTIONS = {
    "fit": ["--epochs", "--polish-iterations", "--restarts", "--energy-iterations", "--seed", "--threads", "--lr",
            "--rho-scale", "--gamma", "--hidden", "--downsample", "--dt", "--target", "--target-tol", "--max-samples",
            "--energy-option", "--figure-format", "--curated"],
    "audit": ["--box", "--margin", "--budget", "--top-k", "--random-starts", "--max-iter", "--r-min", "--seed",
              "--certify-r-min", "--certify-max-boxes", "--certify-time"],
    "diagnose": ["--rel-tol", "--downsample", "--target", "--max-samples"],
    "export": ["--check-points"],
    "bench": ["--seeds", "--workers", "--epochs", "--audit-budget"],
}


@FUZZ
@given(command=st.sampled_from(sorted(VALUED_OPTIONS)), data=st.data(),
       value=st.one_of(st.sampled_from(NASTY_VALUES), st.text(max_size=12)))
def test_fuzz_option_values(capsys, command, data, value):
    """Any value of any option either parses, within the option's bounds, or is a one-line usage
    error (SystemExit 2): never a traceback from a converter."""
    from lyapcert.cli import build_parser
    from lyapcert.cli import common

    option = data.draw(st.sampled_from(VALUED_OPTIONS[command]))
    argv = [command] + (["RUN"] if command in ("audit", "export") else []) + [option, value]
    try:
        args = build_parser().parse_args(getattr(common, "join_number_lists", list)(argv))
    except SystemExit as exc:
        assert exc.code == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "error:" in err
        event("usage error")
        return
    event("parsed")
    parsed = getattr(args, option.lstrip("-").replace("-", "_"), None)
    for v in parsed if isinstance(parsed, list) else [parsed]:
        if isinstance(v, float):
            assert np.isfinite(v)
        if isinstance(v, int) and not isinstance(v, bool):
            assert 0 <= v <= 2**32  # every count and seed is bounded (a larger one overflows C integers)


@FUZZ
@given(dim=st.integers(2, 4),
       scale=st.one_of(st.sampled_from([None, 1.0, -1.0, 0.0, np.nan, np.inf, 1e-300, "2", True, [1.0]]), st.floats()),
       target=st.one_of(st.none(), st.lists(st.one_of(st.floats(), st.text(max_size=2)), max_size=5),
                        st.sampled_from([[[0.0, 0.0]], "00", 0.0, {"a": 1}])))
def test_fuzz_the_run_frame(dim, scale, target):
    """A run's ``scale`` and ``target``, however edited: a finite positive scale and a finite
    target of the model's length, or an InvalidInputError naming the file."""
    from lyapcert.cli.audit import run_frame
    from lyapcert.errors import InvalidInputError

    info = {k: v for k, v in (("scale", scale), ("target", target)) if v is not None}
    try:
        s, t = run_frame(info, dim, "RUN/model.pt")
    except InvalidInputError as exc:
        assert str(exc).startswith("RUN/model.pt: ") and "\n" not in str(exc)
        return
    assert np.isfinite(s) and s > 0 and t.shape == (dim,) and np.isfinite(t).all()

