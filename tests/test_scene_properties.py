"""Bad scenes, property-based: every invalid scene is a SceneError naming its key.

Given the raw TOML dict of a shipped scene, when hypothesis mutates it (an
unknown key or section, a wrong type, a number out of range, NaN or inf, a
missing required key, a section that is not a table), then validation either
accepts it or refuses it with :class:`psph.scene.SceneError` -- never another
exception -- and a mutation that is invalid by the schema alone is refused with
a one-line message that names the key.  In-domain values of the keys that no
cross-check couples are accepted.

Deterministic in CI: ``derandomize=True`` (examples drawn from a fixed seed
derived from the test), no example database, a bounded number of examples.
"""
import copy
import glob
import math
import os
import tomllib

import pytest
from hypothesis import HealthCheck, given, settings  # a test extra: jobs/setup.sh installs it
from hypothesis import strategies as st

from psph.physics.hydro import AV_FORMS
from psph.scene import NUMBER, REQUIRED, SCHEMA, SECTIONS, Key, SceneError, resolve
from psph.setups import SETUPS

ROOT = os.path.join(os.path.dirname(__file__), "..")


def _raw(path):
    with open(path, "rb") as f:
        raw = tomllib.load(f)
    raw.pop("presets", None)
    return raw


#: every shipped scene (and the tests' lattice), presets dropped
BASES = {os.path.basename(p)[:-5]: _raw(p)
         for p in sorted(glob.glob(os.path.join(ROOT, "jobs", "*.toml")))
         + [os.path.join(ROOT, "tests", "scenes", "lattice2d.toml")]}

PROPERTY = settings(derandomize=True, database=None, deadline=None, max_examples=300,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])


def schema_of(raw, section):
    if section == "setup":
        return {"kind": Key(str)} | SETUPS[raw["setup"]["kind"]].SCHEMA
    return SCHEMA[section]


def validate(raw):
    return resolve(raw, "<mutated>")


def refused(raw):
    with pytest.raises(SceneError) as exc:
        validate(raw)
    msg = str(exc.value)
    assert "\n" not in msg, msg
    return msg


def test_every_base_scene_is_valid():
    for name, raw in BASES.items():
        assert validate(copy.deepcopy(raw)), name


# -- TOML values of every kind (tomllib gives str, int (64-bit), float, bool, datetime,
#    date, time, list and dict) -------------------------------------------------
INT64 = st.integers(-(2**63), 2**63 - 1)
SCALARS = st.one_of(
    INT64, st.floats(allow_nan=True, allow_infinity=True), st.booleans(),
    st.text(max_size=8), st.dates(), st.times(), st.datetimes(),
    st.sampled_from([0, 1, -1, 0.0, -0.0, 1e-300, -1e-300, 1e300, math.inf, -math.inf,
                     math.nan, 2**63 - 1, -(2**63), "x", "y", "", "gasper", "cubic"]))
VALUES = st.recursive(SCALARS, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=6), inner, max_size=3)),
    max_leaves=6)
SECTION_NAMES = sorted(SECTIONS)


@st.composite
def any_mutation(draw):
    """A base scene with 1-3 keys set to arbitrary TOML values (or deleted)."""
    name = draw(st.sampled_from(sorted(BASES)))
    raw = copy.deepcopy(BASES[name])
    for _ in range(draw(st.integers(1, 3))):
        section = draw(st.sampled_from(SECTION_NAMES + ["presets", "other"]))
        table = raw.get(section)
        if not isinstance(table, dict):
            raw[section] = draw(VALUES) if draw(st.booleans()) else {}
            continue
        keys = sorted(schema_of_or_empty(raw, section) or table)
        key = draw(st.sampled_from(keys + ["unknown_key"])) if keys else "unknown_key"
        roll = draw(st.integers(0, 5))
        if roll == 0:
            table.pop(key, None)
        elif roll <= 2 or key not in schema_of_or_empty(raw, section):
            table[key] = draw(VALUES)
        else:  # a value of the key's own type, of any size: reaches the cross-checks
            table[key] = draw(same_type_values(schema_of_or_empty(raw, section)[key]))
    return raw


def schema_of_or_empty(raw, section):
    if section not in SECTIONS or section == "setup" and not (
            isinstance(raw.get("setup"), dict) and isinstance(raw["setup"].get("kind"), str)
            and raw["setup"]["kind"] in SETUPS):
        return {}
    return schema_of(raw, section)


def same_type_values(spec):
    if spec.choices is not None:
        return st.sampled_from(spec.choices)
    if spec.type == NUMBER:
        return st.one_of(st.floats(allow_nan=False), st.floats(-1e3, 1e3), INT64,
                         st.sampled_from(BOUNDARY_FLOATS))
    if spec.type is int:
        return st.one_of(INT64, st.integers(-3, 50))
    if spec.type is bool:
        return st.booleans()
    if spec.type is list:
        return st.lists(st.one_of(st.sampled_from(["x", "y", "z"]), st.floats()), max_size=4)
    return st.text(max_size=8)


@PROPERTY
@given(any_mutation())
def test_any_mutation_is_accepted_or_refused_with_a_scene_error(raw):
    # then nothing but a SceneError (one line) escapes validation
    try:
        validate(raw)
    except SceneError as exc:
        assert str(exc) and "\n" not in str(exc), str(exc)


# -- mutations that the schema alone makes invalid --------------------------------
BOUNDARY_FLOATS = [-1e300, -1.0, -1e-300, -0.0, 0.0, 1e-300, 0.5, 1.0, 1.0000001, 10.0,
                   10.5, 20.0, 20.5, 40.0, 41.0, 100.0, 100.5, 120.0, 120.5, 1e300]
BOUNDARY_INTS = [-(2**63), -1, 0, 1, 4, 5, 40, 41, 2**63 - 1]


def wrong_type_values(spec):
    t = spec.type
    if t == NUMBER:
        return st.one_of(st.text(max_size=4), st.booleans(), st.lists(st.floats(), max_size=2),
                         st.dates())
    if t is int:
        return st.one_of(st.floats(allow_nan=False), st.text(max_size=4),
                         st.booleans(), st.lists(INT64, max_size=2))
    if t is str:
        return st.one_of(INT64, st.floats(), st.booleans(), st.lists(st.text(max_size=3),
                                                                     min_size=1, max_size=2),
                         st.dictionaries(st.text(max_size=3), INT64, max_size=2))
    if t is bool:
        return st.one_of(INT64, st.text(max_size=4), st.floats())
    if t is list:
        return st.one_of(st.text(max_size=4), INT64, st.floats(), st.booleans())
    raise AssertionError(t)


def out_of_domain_values(spec):
    """Values of the right type that the key's range or choices refuse (may be empty)."""
    if spec.choices is not None:
        if spec.type is str:
            return [v for v in ["", "none ", "Gasper", "x", "ideal2"] if v not in spec.choices]
        return [v for v in BOUNDARY_INTS if v not in spec.choices]
    if spec.check is None:
        return []
    pool = BOUNDARY_INTS if spec.type is int else BOUNDARY_FLOATS + [-math.inf, math.nan]
    return [v for v in pool if spec.check(float(v) if spec.type == NUMBER else v)]


@st.composite
def invalid_mutation(draw):
    """(raw scene, the name the error must say) for one schema-invalid change."""
    name = draw(st.sampled_from(sorted(BASES)))
    raw = copy.deepcopy(BASES[name])
    how = draw(st.sampled_from(["unknown key", "unknown section", "wrong type", "non-finite",
                                "out of range", "missing", "not a table"]))
    section = draw(st.sampled_from(SECTION_NAMES))
    schema = schema_of(raw, section)
    if how == "unknown key":
        key = draw(st.text("abcdefghijklmnopqrstuvwxyz_", min_size=1, max_size=10)
                   .filter(lambda k: k not in schema))
        raw.setdefault(section, {})[key] = draw(SCALARS)
        return raw, key
    if how == "unknown section":
        sec = draw(st.text("abcdefghijklmnopqrstuvwxyz_", min_size=1, max_size=10)
                   .filter(lambda k: k not in SECTIONS and k != "presets"))
        raw[sec] = {"h": 1.0}
        return raw, f"[{sec}]"
    if how == "not a table":
        raw[section] = draw(st.one_of(INT64, st.text(max_size=4), st.lists(INT64, max_size=2),
                                      st.booleans()))
        return raw, f"[{section}]"
    if how == "missing":
        required = sorted(k for k, s in schema.items() if s.default is REQUIRED)
        key = draw(st.sampled_from(required)) if required else None
        if key is None:
            return invalid_mutation_fallback(raw, section)
        raw.setdefault(section, {}).pop(key, None)
        return raw, key
    key = draw(st.sampled_from(sorted(schema)))
    spec = schema[key]
    if how == "wrong type":
        value = draw(wrong_type_values(spec))
    elif how == "non-finite":
        if spec.type != NUMBER:
            return invalid_mutation_fallback(raw, section)
        value = draw(st.sampled_from([math.nan, math.inf, -math.inf]))
        if spec.default == math.inf and value == math.inf:
            value = -math.inf  # dt_max = inf is allowed: no limit
    else:
        pool = out_of_domain_values(spec)
        if not pool:
            return invalid_mutation_fallback(raw, section)
        value = draw(st.sampled_from(pool))
    raw.setdefault(section, {})[key] = value
    return raw, key


def invalid_mutation_fallback(raw, section):
    raw[section] = "not a table"
    return raw, f"[{section}]"


@PROPERTY
@given(invalid_mutation())
def test_schema_invalid_scenes_are_refused_naming_the_key(case):
    raw, key = case
    msg = refused(raw)
    # then the one-line message names the offending key (or section)
    assert key in msg, (key, msg)


# -- in-domain values of the keys no cross-check couples are accepted -------------
def unit(lo_open=True):
    return st.floats(0.0, 1.0, exclude_min=lo_open)


FREE_KEYS = {
    ("scene", "description"): st.text(max_size=20),
    ("scene", "statistics_every"): st.integers(1, 2**63 - 1),
    ("kernel", "cells_per_cutoff"): st.integers(1, 4),
    ("kernel", "min_neighbours"): st.integers(0, 2**63 - 1),
    ("eos", "gamma"): st.floats(1.0, 10.0, exclude_min=True),
    ("physics", "pressure"): st.booleans(),
    ("physics", "artificial_viscosity"): st.sampled_from(sorted(AV_FORMS)),
    ("physics", "alpha"): st.floats(0.0, 1e300) | st.integers(0, 2**63 - 1),
    ("physics", "beta"): st.floats(0.0, 1e300),
    ("physics", "xi"): st.floats(1e-300, 1e300),
    ("time", "courant"): unit(),
    ("time", "force"): unit(),
    ("time", "viscous"): unit(),
    ("time", "orbital"): unit(False),
    ("time", "energy"): unit(False),
    ("time", "dt_max"): st.floats(1e-300, math.inf),
    ("time", "dt_min"): st.floats(0.0, 1e300),
    ("time", "block_steps"): st.booleans(),
    ("time", "block_levels"): st.integers(1, 40),
    ("time", "block_limiter"): st.integers(1, 40),
    ("checkpoint", "every_steps"): st.integers(0, 2**63 - 1),
    ("checkpoint", "every_hours"): st.floats(0.0, 1e300),
    ("checkpoint", "keep"): st.integers(1, 2**63 - 1),
    ("parallel", "rebalance_threshold"): st.floats(1.0, 100.0, exclude_min=True),
}


@st.composite
def valid_mutation(draw):
    raw = copy.deepcopy(BASES[draw(st.sampled_from(sorted(BASES)))])
    keys = draw(st.lists(st.sampled_from(sorted(FREE_KEYS)), min_size=1, max_size=4,
                         unique=True))
    for section, key in keys:
        raw.setdefault(section, {})[key] = draw(FREE_KEYS[section, key])
    return raw


@PROPERTY
@given(valid_mutation())
def test_in_domain_values_of_uncoupled_keys_are_accepted(raw):
    scene = validate(raw)
    for section, table in raw.items():
        for key, value in table.items():
            if (section, key) in FREE_KEYS:
                assert scene.to_dict()[section][key] == value


def test_the_properties_found_these_and_they_are_one_line_errors():
    # regressions the property tests found, kept as plain examples
    sod, disc = BASES["sod_a"], BASES["disc_inviscid"]
    cases = [
        (sod, ("setup", "kind"), ["shock_tube"], "kind"),
        (disc, ("gravity", "m1"), 1e-300, "m1"),
        (disc, ("gravity", "m2"), 1e300, "m2"),
        (disc, ("kernel", "h"), 1e-9, "kernel.h"),
    ]
    for base, (section, key), value, fragment in cases:
        raw = copy.deepcopy(base)
        raw[section][key] = value
        assert fragment in refused(raw)
