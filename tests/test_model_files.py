"""A model file that lyapcert did not write, or that was damaged or edited, raises one
:class:`ModelFileError` whose one-line message says what was found (issue #15), and never
torch's advice to load with ``weights_only=False`` (which can run arbitrary code)."""

from __future__ import annotations

import copy
import json
import zipfile

import pytest
import torch

from lyapcert.dynamics import StableDynamics, load_model
from lyapcert.energies import make
from lyapcert.errors import ModelFileError


class NotAWeight:
    """A Python object that weights-only loading refuses to unpickle."""


@pytest.fixture
def saved(tmp_path):
    """``(path, dict)`` of a small saved REF model and the dict torch reads back from it."""
    torch.manual_seed(0)
    model = StableDynamics(make("ref", 2, hidden=(8, 8), terms=3), hidden=(8,))
    path = model.save(tmp_path / "model.pt", extra={"scale": 2.0})
    return path, torch.load(path, weights_only=True)


def refused(path, *fragments):
    """``load_model(path)`` raises a one-line ModelFileError holding every fragment."""
    with pytest.raises(ModelFileError) as info:
        load_model(path)
    msg = str(info.value)
    for fragment in fragments:
        assert fragment in msg, msg
    assert "weights_only" not in msg and "\n" not in msg, msg
    assert info.value.__cause__ is None or "weights_only" not in str(info.value.__cause__)
    return msg


def edited(tmp_path, obj, edit, name="edited.pt"):
    """Save a deep copy of ``obj`` changed in place by ``edit``; returns the path."""
    obj = copy.deepcopy(obj)
    edit(obj)
    torch.save(obj, tmp_path / name)
    return tmp_path / name


def set_json(key, **changes):
    """An ``edit`` that updates the JSON config stored under ``key`` (``energy/config_json``)."""

    def edit(obj):
        holder = obj["energy"] if key.startswith("energy/") else obj
        field = key.split("/")[-1]
        holder[field] = json.dumps({**json.loads(holder[field]), **changes})

    return edit


# ---------------------------------------------------------------------------------------
# files that are not lyapcert models
# ---------------------------------------------------------------------------------------


def test_round_trip_still_loads(saved):
    model, extra = load_model(saved[0].parent)  # a run directory holding model.pt
    assert extra == {"scale": 2.0} and model.dim == 2


def test_truncated_file(saved, tmp_path):
    raw = saved[0].read_bytes()
    (tmp_path / "cut.pt").write_bytes(raw[: len(raw) // 2])
    refused(tmp_path / "cut.pt", "is not a lyapcert model file: it starts like a torch (zip) archive", "(truncated or corrupt?)")


def test_random_bytes_and_empty_file(tmp_path):
    (tmp_path / "r.pt").write_bytes(bytes(range(200, 256)) * 4)
    refused(tmp_path / "r.pt", "is not a lyapcert model file: found 224 bytes starting with b'\\xc8\\xc9", "not a torch archive")
    (tmp_path / "e.pt").write_bytes(b"")
    refused(tmp_path / "e.pt", "is not a lyapcert model file: the file is empty (0 bytes)")


def test_zip_that_is_not_a_torch_file(tmp_path):
    with zipfile.ZipFile(tmp_path / "z.pt", "w") as z:
        z.writestr("notes.txt", "hello")
    refused(tmp_path / "z.pt", "it is a zip archive but not a torch file (no data.pkl among its entries ['notes.txt'])")


def test_torch_archive_with_a_missing_tensor(saved, tmp_path):
    with zipfile.ZipFile(saved[0]) as src, zipfile.ZipFile(tmp_path / "d.pt", "w") as dst:
        for entry in src.namelist():
            if not entry.endswith("/data/0"):
                dst.writestr(entry, src.read(entry))
    refused(tmp_path / "d.pt", "is not a lyapcert model file: it is a torch archive that cannot be read (truncated or corrupt?")


def test_torch_files_lyapcert_did_not_write(tmp_path):
    torch.save({"a": 1}, tmp_path / "a.pt")
    refused(tmp_path / "a.pt", "is not a lyapcert model file: it holds a dict with keys ['a'] and no 'format' entry; expected format 'lyapcert-model/1'")
    torch.save(torch.zeros(3), tmp_path / "t.pt")
    refused(tmp_path / "t.pt", "is not a lyapcert model file: it holds a tensor of shape (3,); expected the dict lyapcert writes")
    torch.save([1, 2], tmp_path / "l.pt")
    refused(tmp_path / "l.pt", "it holds a list of 2 items")


def test_pickled_objects_are_refused_without_suggesting_unsafe_loading(tmp_path):
    torch.save(NotAWeight(), tmp_path / "o.pt")
    refused(tmp_path / "o.pt", "it is a torch file holding Python objects other than tensors and plain containers", "does not unpickle")
    torch.save({"format": "lyapcert-model/1", "energy": NotAWeight()}, tmp_path / "o2.pt")
    refused(tmp_path / "o2.pt", "does not unpickle (unpickling can run arbitrary code)")


def test_missing_file_and_directory(tmp_path):
    refused(tmp_path / "nope.pt", "no lyapcert model at")
    (tmp_path / "run").mkdir()
    refused(tmp_path / "run", "no lyapcert model at", "model.pt")


# ---------------------------------------------------------------------------------------
# lyapcert files edited to be inconsistent
# ---------------------------------------------------------------------------------------


def test_missing_and_mistyped_entries(saved, tmp_path):
    refused(edited(tmp_path, saved[1], lambda o: o.pop("net_state_dict")), "is not a consistent lyapcert model: its entries ['net_state_dict'] are missing")
    refused(edited(tmp_path, saved[1], lambda o: o.update(config_json=5)), "its entries have the wrong type: 'config_json' is int, expected str")
    refused(edited(tmp_path, saved[1], lambda o: o["energy"].pop("dim")), "its energy's entries ['dim'] are missing")
    refused(edited(tmp_path, saved[1], lambda o: o.update(extra_json="{oops")), "its extra_json is not valid JSON (starts '{oops')")
    refused(edited(tmp_path, saved[1], lambda o: o["energy"].update(dtype="int8")), "its energy has dim 2 and dtype 'int8', expected dim >= 1 and one of ('float32', 'float64')")


def test_energy_family_changed(saved, tmp_path):
    path = edited(tmp_path, saved[1], lambda o: o["energy"].update(family="qf"))
    refused(path, "is not a consistent lyapcert model: its energy is saved as family 'qf', whose options are ['eps'], but its saved options include ['activation', 'hidden'")
    refused(edited(tmp_path, saved[1], lambda o: o["energy"].update(family="nope")), "its energy family 'nope' is not a registered family ['icnn'")


def test_energy_options_edited(saved, tmp_path):
    refused(edited(tmp_path, saved[1], set_json("energy/config_json", terms=-1)), "its energy cannot be rebuilt as family 'ref' in dimension 2 from its saved options: option 'terms'")
    msg = refused(edited(tmp_path, saved[1], set_json("energy/config_json", terms=4)), "its saved energy weights do not fit family 'ref' in dimension 2 with its saved options {")
    assert "has shape (3, 8, 3), expected (3, 8, 4)" in msg and "size mismatch" not in msg


def test_energy_weights_missing_or_misshapen(saved, tmp_path):
    key = "rotation_nets.0.layers.0.weight"
    refused(edited(tmp_path, saved[1], lambda o: o["energy"]["state_dict"].pop(key)), "do not fit family 'ref' in dimension 2", f"missing ['{key}']")
    path = edited(tmp_path, saved[1], lambda o: o["energy"]["state_dict"].update(extra=torch.zeros(2)))
    refused(path, "unexpected ['extra']")


def test_field_weights_missing_or_misshapen(saved, tmp_path):
    def transpose(o):
        o["net_state_dict"]["layers.0.weight"] = o["net_state_dict"]["layers.0.weight"].T.contiguous()

    refused(edited(tmp_path, saved[1], transpose), "its saved field-network weights do not fit its config (hidden [8]): 'layers.0.weight' has shape (2, 8), expected (8, 2)")
    rename = lambda o: o["net_state_dict"].update({"layers.0.W": o["net_state_dict"].pop("layers.0.weight")})  # noqa: E731
    refused(edited(tmp_path, saved[1], rename), "missing ['layers.0.weight']; unexpected ['layers.0.W']")
    refused(edited(tmp_path, saved[1], lambda o: o["net_state_dict"].pop("layers.1.bias")), "its field config (dimension 2, hidden [8]) describes a network of 42 weights, but the file holds 40")


def test_field_config_edited(saved, tmp_path):
    refused(edited(tmp_path, saved[1], set_json("config_json", hidden=[100000, 100000])), "describes a network of 10000600002 weights, but the file holds 42")
    refused(edited(tmp_path, saved[1], set_json("config_json", rho_scale=-1)), "its field config is not valid: rho_scale must be > 0")
    refused(edited(tmp_path, saved[1], set_json("config_json", colour="red")), "its field config sets unknown option(s) ['colour']; the options are ['activation'")
    refused(edited(tmp_path, saved[1], lambda o: o["energy"].update(dim=3)), "its field config (dimension 3, hidden [8]) describes a network of 59 weights")


@pytest.mark.parametrize("where", ["net", "energy"])
@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_non_finite_weights(saved, tmp_path, where, bad):
    def poison(o):
        sd = o["net_state_dict"] if where == "net" else o["energy"]["state_dict"]
        next(iter(sd.values())).view(-1)[0] = bad

    what = "field network" if where == "net" else "energy"
    refused(edited(tmp_path, saved[1], poison), f"is not a consistent lyapcert model: its {what} weight", "holds 1 NaN or infinite entries (of")


def test_integer_weights(saved, tmp_path):
    path = edited(tmp_path, saved[1], lambda o: o["net_state_dict"].update({"layers.0.bias": torch.zeros(8, dtype=torch.int64)}))
    refused(path, "its field network weight 'layers.0.bias' has dtype torch.int64 (torch.strided), expected a dense floating tensor")


# ---------------------------------------------------------------------------------------
# energy files (Energy.save / load_energy): the same rules
# ---------------------------------------------------------------------------------------

@pytest.fixture
def saved_energy(tmp_path):
    torch.manual_seed(0)
    energy = make("ref", 2, hidden=(8, 8), terms=3)
    path = energy.save(tmp_path / "energy.pt")
    return path, torch.load(path, weights_only=True), energy


def energy_refused(path, *fragments):
    from lyapcert.energies import load_energy

    with pytest.raises(ModelFileError) as info:
        load_energy(path)
    msg = str(info.value)
    for fragment in fragments:
        assert fragment in msg, msg
    assert "weights_only" not in msg and "\n" not in msg, msg
    return msg


def test_energy_round_trip(saved_energy):
    from lyapcert.energies import load_energy

    path, _, energy = saved_energy
    x = torch.randn(20, 2, dtype=torch.float64)
    assert torch.equal(load_energy(path)(x), energy(x))


def test_energy_files_that_are_not_energies(saved_energy, tmp_path):
    path = saved_energy[0]
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    energy_refused(truncated, "is not a lyapcert energy file: it starts like a torch (zip) archive")
    (tmp_path / "random.pt").write_bytes(bytes(range(256)) * 4)
    energy_refused(tmp_path / "random.pt", "is not a lyapcert energy file: found 1024 bytes starting with")
    (tmp_path / "empty.pt").write_bytes(b"")
    energy_refused(tmp_path / "empty.pt", "the file is empty (0 bytes)")
    torch.save({"x": NotAWeight()}, tmp_path / "pickled.pt")
    energy_refused(tmp_path / "pickled.pt", "which lyapcert does not unpickle")
    energy_refused(tmp_path, "no energy file at", "(it is a directory)")
    energy_refused(tmp_path / "missing.pt", "no energy file at")
    model = StableDynamics(make("qf", 2), hidden=(4,)).save(tmp_path / "model.pt")
    energy_refused(model, "is not a lyapcert energy file (expected format")


@pytest.mark.parametrize(
    "edit, fragment",
    [
        (lambda o: o.pop("dim"), "entries ['dim'] are missing"),
        (lambda o: o.update(dim="2"), "'dim' is str, expected int"),
        (lambda o: o.update(config_json="{not json"), "its config_json is not valid JSON (starts '{not json')"),
        (lambda o: o.update(config_json="[1, 2]"), "its config_json holds a JSON list, expected an object"),
        (lambda o: o.update(family="reff"), "its family 'reff' is not a registered family"),
        (lambda o: o["state_dict"].update({"scales": torch.zeros(3, dtype=torch.int64)}), "expected a dense floating tensor"),
        (lambda o: next(iter(o["state_dict"].values())).view(-1).__setitem__(0, float("nan")), "NaN or infinite"),
        (lambda o: o["state_dict"].update(extra=torch.zeros(2, dtype=torch.float64)), "do not fit energy 'ref'"),
    ],
)
def test_inconsistent_energy_files(saved_energy, tmp_path, edit, fragment):
    energy_refused(edited(tmp_path, saved_energy[1], edit), fragment)


@pytest.mark.parametrize("dtype", ["double", "float", "half"])
def test_one_validator_an_energy_file_is_held_to_the_model_files_rule(saved_energy, tmp_path, dtype):
    """An energy file and a model file's energy are checked by the same rule
    (lyapcert.model_files): a dtype spelled 'double' (torch.double) was loaded from an
    energy file by the laxer validator and refused inside a model file."""
    energy_refused(edited(tmp_path, saved_energy[1], lambda o: o.update(dtype=dtype)),
                   f"it has dim 2 and dtype {dtype!r}, expected dim >= 1 and one of ('float32', 'float64')")
    model = StableDynamics(make("qf", 2), hidden=(4,))
    obj = model.to_file_dict()
    obj["energy"]["dtype"] = dtype
    torch.save(obj, tmp_path / "m.pt")
    with pytest.raises(ModelFileError, match=f"its energy has dim 2 and dtype '{dtype}'"):
        load_model(tmp_path / "m.pt")
