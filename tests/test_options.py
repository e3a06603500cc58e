"""lyapcert.options: one declared-options mechanism for every public function that takes options
(issue 26). Every declared option of every function is property-tested (a value in range is
accepted and lands in the resolved options; a value out of range, of the wrong type, a bool
for a number, NaN are refused in one line naming the option, by the public function itself);
the command line's defaults are the declarations' (no fourth copy); planted inputs the
hand-written checkers accepted are refused."""

from __future__ import annotations

import argparse
import inspect
import math
from typing import Any

import casadi as ca
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lyapcert import energies
from lyapcert.cli import audit as cli_audit
from lyapcert.cli import export as cli_export
from lyapcert.errors import InvalidInputError, UnknownNameError
from lyapcert.export.exporter import EXPORT_OPTIONS, export_model
from lyapcert.options import Choice, Flag, Integer, Real, Settings, Strings, Text, Widths, by_name, defaults, validate
from lyapcert.verify import audit, certify, certify_global, largest_sublevel
from lyapcert.verify.boxproof.options import CERTIFY_OPTIONS
from lyapcert.verify.core.excluded_ball import R_MIN
from lyapcert.verify.falsify.options import AUDIT_OPTIONS
from lyapcert.verify.globally.proof import GLOBAL_OPTIONS
from lyapcert.verify.sublevel.proof import SUBLEVEL_OPTIONS

BOX = ([-1.0, -1.0], [1.0, 1.0])


def _quadratic():
    x = ca.SX.sym("x", 2)
    return ca.Function("V", [x], [ca.sumsqr(x)])


def _export(**kw):
    fmt = kw.pop("format", "c")
    return export_model(None, fmt, "/nonexistent/never-written", **kw)


#: Every public function that takes options: its declarations and a call that validates
#: the options before any other work (so dummy arguments do).
FUNCTIONS = {
    "audit": (AUDIT_OPTIONS, lambda **kw: audit(None, None, None, **kw)),
    "certify": (CERTIFY_OPTIONS, lambda **kw: certify(None, None, None, **kw)),
    "largest_sublevel": (SUBLEVEL_OPTIONS, lambda **kw: largest_sublevel(None, None, BOX, **kw)),
    "certify_global": (GLOBAL_OPTIONS, lambda **kw: certify_global(None, **kw)),
    "export_model": (EXPORT_OPTIONS, _export),
}
DECLARED = [(fn, opt) for fn, (decls, _) in FUNCTIONS.items() for opt in decls]
ENERGY_OPTIONS = [(name, opt) for name in energies.names() for opt in energies.family(name).option_spec]


def good_values(opt):
    """Values the option accepts."""
    s: Any
    if isinstance(opt, Integer):
        s = st.integers(opt.minimum, opt.maximum if opt.maximum is not None else opt.minimum + 10**6)
    elif isinstance(opt, Real):
        low = opt.above if opt.above is not None else opt.at_least
        high = opt.below if opt.below is not None else opt.at_most
        s = st.floats(min_value=low, max_value=high if high is not None else 1e300, exclude_min=opt.above is not None,
                      exclude_max=opt.below is not None, allow_nan=False, allow_infinity=False)
    elif isinstance(opt, Flag):
        s = st.booleans()
    elif isinstance(opt, Choice):
        s = st.sampled_from(opt.choices)
    elif isinstance(opt, Strings):
        s = st.lists(st.text(max_size=5), max_size=3) | (st.text(max_size=5) if opt.single else st.nothing())
    elif isinstance(opt, Text):
        s = st.text(max_size=8)
    elif isinstance(opt, Settings):
        s = st.dictionaries(st.text(max_size=5), st.integers(), max_size=3)
    elif isinstance(opt, Widths):
        s = st.lists(st.integers(1, 64), min_size=1 if opt.non_empty else 0, max_size=3)
    else:
        raise AssertionError(f"no strategy for {type(opt).__name__}")
    return (s | st.none()) if opt.optional else s


def bad_values(opt):
    """Values the option must refuse: the wrong type, a bool for a number, NaN, out of range."""
    bad = [float("nan"), object()] + ([] if isinstance(opt, Text) or getattr(opt, "single", False) else ["3"])
    if isinstance(opt, Integer):
        bad += [True, False, 2.0, opt.minimum - 1, float(opt.minimum)]
        bad += [opt.maximum + 1] if opt.maximum is not None else []
    elif isinstance(opt, Real):
        bad += [True, False, -math.inf] + ([math.inf] if opt.finite else []) + [10**400]
        bad += [opt.above] if opt.above is not None else []
        bad += [opt.at_least - max(1.0, abs(opt.at_least))] if opt.at_least is not None else []
        bad += [opt.below] if opt.below is not None else []
        bad += [opt.at_most * 2 + 1] if opt.at_most is not None else []
    elif isinstance(opt, Flag):
        bad += [1, 0, "True"]
    elif isinstance(opt, Choice):
        bad += ["nope", 1, 0, 2.5]
    elif isinstance(opt, Strings):
        bad += [3, [1], ["a", None]] + ([] if opt.single else ["abc"])
    elif isinstance(opt, Text):
        bad += [3, b"abc"]
    elif isinstance(opt, Settings):
        bad += [[1, 2], {1: 2}]
    elif isinstance(opt, Widths):
        bad += [[0], [True], 3, [1.0]]
    return st.sampled_from(bad + ([] if opt.optional else [None]))


@pytest.mark.parametrize(("function", "opt"), DECLARED + ENERGY_OPTIONS, ids=lambda v: getattr(v, "name", v))
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_every_declared_option_accepts_its_range_and_refuses_the_rest(function, opt, data):
    decls = FUNCTIONS[function][0] if function in FUNCTIONS else energies.family(function).option_spec
    value = data.draw(good_values(opt))
    resolved = validate(decls, {opt.name: value}, function)
    assert resolved[opt.name] is value and list(resolved) == [o.name for o in decls]
    bad = data.draw(bad_values(opt))
    assert not opt.accepts(bad)
    with pytest.raises((InvalidInputError, UnknownNameError)) as err:
        if function in FUNCTIONS:  # the public function itself refuses it
            FUNCTIONS[function][1](**{opt.name: bad})
        else:
            energies.make(function, 2, **{opt.name: bad})
    message = str(err.value)
    if (function, opt.name) == ("export_model", "format"):  # fmt, positional: check_format names the formats
        assert "\n" not in message and "export format" in message and "c, onnx, casadi" in message, message
    elif opt.refused:  # r_min: one line from every verifier, naming it
        assert "\n" not in message and message.startswith(opt.refused) and opt.name in message, message
    else:
        assert "\n" not in message and repr(opt.name) in message and "expects" in message, message


@pytest.mark.parametrize("function", ["audit", "certify", "largest_sublevel"])  # the others: keyword signatures
def test_an_unknown_option_is_named_with_the_valid_ones(function):
    decls, call = FUNCTIONS[function]
    with pytest.raises(UnknownNameError, match="option.*'bogus'.*valid options") as err:
        call(bogus=1)
    assert all(opt.name in str(err.value) for opt in decls)


def test_defaults_are_the_declarations_and_the_signatures_repeat_them():
    for fn, decls in ((certify_global, GLOBAL_OPTIONS), (export_model, EXPORT_OPTIONS)):
        params = inspect.signature(fn).parameters
        for opt in decls:
            if opt.name in params:
                expected = opt.default
                got = params[opt.name].default
                assert tuple(got) == tuple(expected) if opt.name == "cflags" else got == expected, (fn, opt.name)
    assert by_name(AUDIT_OPTIONS)["r_min"] is R_MIN  # one declaration of r_min
    assert defaults(CERTIFY_OPTIONS, normalise=False)["time_limit"] == 120.0


def _parser(module) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser()
    module.configure(p)
    return p


def test_cli_defaults_and_bounds_are_the_declarations():
    """``lyapcert audit`` / ``export`` take their defaults, help and bounds from the declarations."""
    audit_decl, certify_decl, export_decl = by_name(AUDIT_OPTIONS), by_name(CERTIFY_OPTIONS), by_name(EXPORT_OPTIONS)
    flags = {"budget": audit_decl["budget"], "top_k": audit_decl["top_k"], "random_starts": audit_decl["random_starts"],
             "max_iter": audit_decl["max_iter"], "r_min": audit_decl["r_min"], "seed": audit_decl["seed"],
             "certify_max_boxes": certify_decl["max_boxes"], "certify_time": certify_decl["time_limit"]}
    p = _parser(cli_audit)
    actions = {a.dest: a for a in p._actions}
    for dest, opt in flags.items():
        assert p.get_default(dest) == opt.default, dest
        if isinstance(opt, Integer):
            parse: Any = actions[dest].type
            assert parse(str(opt.minimum)) == opt.minimum
            for outside in [opt.minimum - 1] + ([opt.maximum + 1] if opt.maximum is not None else []):
                with pytest.raises(argparse.ArgumentTypeError):
                    parse(str(outside))
    for dest in ("budget", "top_k", "random_starts", "max_iter", "r_min", "seed"):
        assert actions[dest].help == flags[dest].help
    q = _parser(cli_export)
    assert q.get_default("export_format") == export_decl["format"].default
    assert q.get_default("name") == export_decl["name"].default
    assert q.get_default("check_points") == export_decl["check_points"].default
    assert q.get_default("cflags").split() == list(export_decl["cflags"].default)
    assert q.get_default("no_check") is (not export_decl["check"].default)


# ------------------------------------------------------------------ planted: what the hand-written checkers let through
def test_certify_refuses_a_bool_time_limit_and_initial_boxes():
    """Old code: ``isinstance(True, (int, float))`` held, so both ran (time_limit 1 s, a one-box grid)."""
    V = _quadratic()
    with pytest.raises(InvalidInputError, match="option 'time_limit' of certify expects a finite number > 0, got True"):
        certify(V, None, domain=BOX, time_limit=True)
    with pytest.raises(InvalidInputError, match="option 'initial_boxes' of certify expects an integer in"):
        certify(V, None, domain=BOX, initial_boxes=True)
    with pytest.raises(InvalidInputError, match="initial_boxes"):  # no upper bound before: 10^9 boxes allocated at once
        certify(V, None, domain=BOX, initial_boxes=10**9)
    with pytest.raises(InvalidInputError, match="affine"):  # 1 == True passed `in (True, False, "auto")`
        certify(V, None, domain=BOX, affine=1)


def test_audit_refuses_a_bool_tolerance_and_r_min():
    V = _quadratic()
    with pytest.raises(InvalidInputError, match="option 'dedup_rtol' of audit expects a finite number >= 0, got True"):
        audit(V, None, domain=BOX, dedup_rtol=True)
    for r_min in (True, math.inf, float("nan"), 10**400):
        with pytest.raises(InvalidInputError, match="r_min"):
            audit(V, None, domain=BOX, r_min=r_min)
        with pytest.raises(InvalidInputError, match="r_min"):
            certify(V, None, domain=BOX, r_min=r_min)


def test_valid_options_reach_the_report_unchanged():
    """The resolved options are the values given (an int stays an int in the report's settings)."""
    V = _quadratic()
    rep = certify(V, None, domain=BOX, time_limit=50, max_boxes=np.int64(500), keep_leaves=False)
    assert rep.settings["time_limit"] == 50 and isinstance(rep.settings["time_limit"], int)
    assert rep.settings["max_boxes"] == 500 and rep.settings["initial_boxes"] == 256
