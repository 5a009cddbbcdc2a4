"""cpgbench.schema: a stored field of the wrong kind is a one-line error naming the file and the field."""

from dataclasses import dataclass, field

import pytest

from cpgbench.errors import CpgbenchError
from cpgbench.schema import field as at
from cpgbench.schema import (
    require_fields,
    require_keys,
    require_like,
    require_list,
    require_number,
    require_object,
    require_string,
)

W = "zoo/x/cpg.json: params.hip_amp_front"


def message(call, *args, **kwargs) -> str:
    with pytest.raises(CpgbenchError) as e:
        call(*args, **kwargs)
    text = str(e.value)
    assert "\n" not in text
    return text


def test_field_names_join_the_file_and_the_keys():
    assert at("f.json:", "params") == "f.json: params"
    assert at(at("f.json:", "params"), "x") == "f.json: params.x"
    assert at(at("f.json:", "omegas"), 2) == "f.json: omegas[2]"
    assert at("", "hidden") == "hidden"
    assert message(require_object, [1], "f.json:") == "f.json must be an object, got a list (1 item)"


@pytest.mark.parametrize("value, shown", [("abc", "'abc'"), (True, "True"), (None, "None"), ([1.0], "a list (1 item)"),
                                          ({"a": 1}, "an object"), (float("nan"), "nan"), (float("inf"), "inf"),
                                          (float("-inf"), "-inf")])
def test_a_number_is_a_finite_int_or_float_and_never_a_bool(value, shown):
    assert message(require_number, value, W) == f"{W} must be a finite number, got {shown}"


def test_numbers_that_pass_are_returned_unchanged():
    assert require_number(0.5, W) == 0.5 and require_number(3, W) == 3
    assert require_number(10, W, lo=1, integer=True) == 10


@pytest.mark.parametrize("value", [10.5, 10.0, "10", False])
def test_a_whole_number_is_an_int(value):
    assert message(require_number, value, "c.json: config.substeps", lo=1, integer=True) == (
        f"c.json: config.substeps must be a whole number, got {value!r}")


def test_bounds_inclusive_open_and_widened():
    assert message(require_number, 0.8, W, -0.7, 0.7) == f"{W} must be in [-0.7, 0.7], got 0.8"
    assert require_number(0.7, W, -0.7, 0.7) == 0.7
    assert message(require_number, 0.0, W, lo=0.0, lo_open=True) == f"{W} must be > 0, got 0.0"
    assert message(require_number, -1, W, lo=0.0) == f"{W} must be >= 0, got -1"
    assert message(require_number, 2, W, hi=1, hi_open=True) == f"{W} must be < 1, got 2"
    assert message(require_number, 0, W, lo=1, integer=True) == f"{W} must be >= 1, got 0"
    assert require_number(0.7 + 1e-12, W, -0.7, 0.7, tol=1e-9) == 0.7 + 1e-12  # a value clipped to a bound
    assert message(require_number, 0.7 + 1e-6, W, -0.7, 0.7, tol=1e-9).endswith("got 0.700001")


def test_strings_objects_and_lists():
    assert require_string("thesis", "c.json: config.form", ("thesis", "angular")) == "thesis"
    assert message(require_string, "x", "c.json: config.form", ("thesis", "angular")) == (
        "c.json: config.form must be one of thesis, angular, got 'x'")
    assert message(require_string, 3, "c.json: env") == "c.json: env must be a string, got 3"
    assert message(require_object, [1, 2], "c.json: config") == "c.json: config must be an object, got a list (2 items)"
    assert require_list((1, 2), "c.json: omegas", length=2) == (1, 2)
    assert message(require_list, {"a": 1}, "c.json: omegas") == "c.json: omegas must be a list, got an object"
    assert message(require_list, [1], "c.json: range", length=2) == "c.json: range must be a list of 2 items, got 1"
    assert message(require_list, [], "c.json: omegas", min_length=1) == (
        "c.json: omegas must be a list of at least 1 item, got 0")


def test_keys_missing_and_unknown():
    assert require_keys({"a": 1}, "c.json:", required=("a",)) == {"a": 1}
    assert message(require_keys, {"a": 1}, "c.json: config", required=("a", "b", "c")) == (
        "c.json: config.b is missing (and c)")
    assert message(require_keys, {"a": 1, "z": 2}, "c.json: config", optional=("a",)) == (
        "c.json: config has unknown key z (known: a)")
    assert require_keys({"a": 1, "z": 2}, "c.json:", required=("a",), others=True)["z"] == 2
    assert message(require_keys, float("nan"), "c.json:", required=("a",)) == "c.json must be an object, got nan"


@dataclass(frozen=True)
class Inner:
    form: str = "thesis"
    substeps: int = 10
    gait: str = ""


@dataclass(frozen=True)
class Outer:
    omegas: tuple[float, ...] = (10.0, 25.0)
    seeds: tuple[int, ...] = (0, 1)
    sigma0: float = 0.2
    flag: bool = False
    extra: object = None
    inner: Inner = field(default_factory=Inner)


GOOD = {"omegas": [10, 12.5], "seeds": [0], "sigma0": 0.3, "flag": True, "extra": [1, "x"],
        "inner": {"form": "angular", "substeps": 4, "gait": "trot"}}


def test_fields_are_checked_like_their_defaults_nested_and_complete():
    assert require_fields(GOOD, Outer, "r/config.json: optimize") is GOOD
    cases = {
        "sigma0": ("abc", "r/config.json: optimize.sigma0 must be a finite number, got 'abc'"),
        "flag": (1, "r/config.json: optimize.flag must be true or false, got 1"),
        "seeds": ([0, 1.5], "r/config.json: optimize.seeds[1] must be a whole number, got 1.5"),
        "omegas": ([10, float("nan")], "r/config.json: optimize.omegas[1] must be a finite number, got nan"),
        "inner": ([], "r/config.json: optimize.inner must be an object, got a list (0 items)"),
    }
    for key, (value, expected) in cases.items():
        assert message(require_fields, {**GOOD, key: value}, Outer, "r/config.json: optimize") == expected
    assert message(require_fields, {**GOOD, "inner": {**GOOD["inner"], "substeps": 10.5}}, Outer,
                   "r/config.json: optimize") == ("r/config.json: optimize.inner.substeps must be a whole number, "
                                                  "got 10.5")
    no_sigma = {k: v for k, v in GOOD.items() if k != "sigma0"}
    assert message(require_fields, no_sigma, Outer, "r/config.json: optimize") == (
        "r/config.json: optimize.sigma0 is missing")
    assert require_fields(no_sigma, Outer, "x:", complete=False) is no_sigma
    assert message(require_fields, {**GOOD, "bogus": 1}, Outer, "r/config.json: optimize").startswith(
        "r/config.json: optimize has unknown key bogus (known: ")


def test_fields_added_later_may_be_absent_where_named():
    old = {**GOOD, "inner": {"form": "thesis", "substeps": 10}}  # written before Inner.gait existed
    assert message(require_fields, old, Outer, "c.json: o") == "c.json: o.inner.gait is missing"
    assert require_fields(old, Outer, "c.json: o", may_lack=("inner.gait",)) is old
    no_flag = {k: v for k, v in GOOD.items() if k != "flag"}
    assert require_fields(no_flag, Outer, "c.json: o", may_lack=("flag",)) is no_flag


def test_an_example_of_none_accepts_anything_and_a_dict_needs_an_object():
    assert require_like([1, "x"], None, "w") == [1, "x"]
    assert message(require_like, [1], {}, "c.json: prov") == "c.json: prov must be an object, got a list (1 item)"
    assert message(require_like, "2", 2, "version") == "version must be a whole number, got '2'"
