"""Broken input, generated: a valid mechanism with one thing wrong, garbage of any shape,
overrides out of range.  Each must be one EveryCalcError line naming the key (never
another exception), found quickly."""
from __future__ import annotations

import math
import time

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import everycalc
from everycalc.errors import EveryCalcError
from everycalc.mechanism import SCHEMA, Mechanism
from tests.conftest import MODELS
from tests.property.conftest import examples
from tests.property.strategies import SPELLINGS, bounds, dimension, to_toml, valid_mechanism

LOAD_SECONDS = 2.0  # CPU s: reading and checking a file, however bad: far more than it takes
QUANTITIES = [(s, k) for s, keys in SCHEMA.items() for k, (kind, b) in keys.items() if b is not None]


def expect_error(call, key: str | None):
    start = time.process_time()
    with pytest.raises(EveryCalcError) as e:
        call()
    assert time.process_time() - start < LOAD_SECONDS
    msg = str(e.value)
    assert len(msg.splitlines()) == 1 and len(msg) < 500, msg
    if key is not None:
        assert key in msg, (key, msg)
    return msg


@st.composite
def broken(draw):
    """(mechanism, the key the error must name) with one value made wrong."""
    mech = draw(valid_mechanism())
    kind = mech["kind"]
    how = draw(st.sampled_from(["type", "nonfinite", "range", "dimension", "garbage", "arithmetic", "bare",
                                "unknown key", "unknown section"]))
    if how == "unknown key":
        section = draw(st.sampled_from([s for s in SCHEMA if s]))
        key = draw(st.from_regex(r"[a-z_]{1,12}", fullmatch=True).filter(lambda k: k not in SCHEMA[section]))
        mech.setdefault(section, {})[key] = 1.0
        return mech, f"{section}.{key}"
    if how == "unknown section":
        section = draw(st.from_regex(r"[a-z_]{1,12}", fullmatch=True).filter(lambda s: s not in SCHEMA))
        mech[section] = {"x": 1}
        return mech, f"[{section}]"
    # A key the mechanism has (or may have) and that applies to its kind.
    present = [(s, k) for s, k in QUANTITIES if k in mech.get(s, {})]
    if how == "bare":  # a number without its unit, on a key with a dimension: never read as SI
        present = [(s, k) for s, k in present if dimension(s, k, kind) in SPELLINGS
                   and dimension(s, k, kind) != "dimensionless"]
    section, key = draw(st.sampled_from(present))
    dim = dimension(section, key, kind)
    b = bounds(section, key)
    si_unit = SPELLINGS.get(dim, [("", 1.0)])[0][0]  # the SI spelling comes first; stages have none
    if how == "bare":
        value = draw(st.sampled_from([1, 6, 0, 0.5, -3.0, 1e3, "90", " 2.5 "]))
        mech[section][key] = value
        as_written = f'"{value.strip()}"' if isinstance(value, str) else repr(value)
        return mech, f"{section}.{key} = {as_written} has no unit"
    if how == "type":
        value = draw(st.sampled_from([True, [1.0, 2.0], {"a": 1}, [[[]]]]))
    elif how == "nonfinite":
        value = draw(st.sampled_from([math.nan, math.inf, -math.inf, 10**400, -10**400, "1e400 m", "nan"]))
    elif how == "range":
        value = draw(st.sampled_from([x for x in (b.lo - abs(b.lo) - 1, b.lo / 10 if b.lo > 0 else None,
                                                  b.hi * 10 + 1, 1e300, -1e300)
                                      if x is not None and not b.holds(x)]))
        value = f"{value!r} {si_unit}" if si_unit else value
    elif how == "dimension":
        other = draw(st.sampled_from([d for d in SPELLINGS if d not in (dim, "dimensionless")]))
        value = f"3 {draw(st.sampled_from(SPELLINGS[other]))[0]}"
    elif how == "garbage":
        value = draw(st.text(min_size=1, max_size=30).filter(lambda t: not t.strip().lstrip("+-").replace(".", "", 1)
                                                             .isdigit()))
    else:
        value = draw(st.sampled_from(["9**9**9 m", "10**400 m", "2*3 m", "(1) m", "1 m)", "1e3**2", "1 m^99"]))
    mech[section][key] = value
    return mech, f"{section}.{key}"


@settings(max_examples=examples("fast"))
@given(broken())
def test_one_wrong_value_is_one_line_naming_its_key(case):
    mech, key = case
    expect_error(lambda: Mechanism.from_dict(mech), key)


@settings(max_examples=examples("fast") // 2)
@given(broken(), st.data())
def test_the_same_through_a_file(tmp_path_factory, case, data):
    mech, key = case
    path = tmp_path_factory.mktemp("broken") / "mech.toml"
    path.write_text(to_toml(mech), encoding="utf-8")
    expect_error(lambda: everycalc.load(path), None if "[" in key else key)


JSONISH = st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=20),
                       lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=10), inner,
                                                                                   max_size=4), max_leaves=20)


@settings(max_examples=examples("fast"))
@given(st.dictionaries(st.sampled_from(list(SCHEMA) + ["name", "kind", "x"]) | st.text(max_size=8), JSONISH,
                       max_size=6))
def test_garbage_of_any_shape_is_one_line_or_a_mechanism(data):
    start = time.process_time()
    try:
        Mechanism.from_dict(data)
    except EveryCalcError as e:
        assert len(str(e).splitlines()) == 1
    assert time.process_time() - start < LOAD_SECONDS


@settings(max_examples=examples("fast"))
@given(st.binary(max_size=300) | st.text(max_size=300).map(str.encode))
def test_any_bytes_are_one_line_or_a_mechanism(tmp_path_factory, raw):
    path = tmp_path_factory.mktemp("bytes") / "mech.toml"
    path.write_bytes(raw)
    try:
        everycalc.load(path)
    except EveryCalcError as e:
        assert len(str(e).splitlines()) == 1


@pytest.fixture(scope="module")
def case_b():
    return everycalc.load(MODELS / "case_b_elevator.toml")


@settings(max_examples=examples("fast"))
@given(st.data())
def test_bad_overrides_name_the_parameter(case_b, data):
    dae = case_b.dae
    name = data.draw(st.sampled_from(dae.p_names))
    b = dae.p_checks[name].bounds
    value = data.draw(st.sampled_from([math.nan, math.inf, -math.inf, 10**400, True, "3", None, b.hi * 10 + 1,
                                       b.lo - abs(b.lo) - 1, 1e300]).filter(
        lambda v: isinstance(v, (bool, str)) or v is None or not b.holds(float(v) if abs(v) < 1e308 else math.inf)))
    expect_error(lambda: dae.parameters(**{name: value}), name)
