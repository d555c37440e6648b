"""pam_arm_common.param_text.load: floats read as people write them (YAML 1.2's), all else as
yaml.safe_load reads it."""

from __future__ import annotations

import math

import pytest
import yaml

from pam_arm_common.param_text import load


@pytest.mark.parametrize("text,value", [
    ("1e308", 1e308), ("1.0e308", 1e308), ("1.0e+308", 1e308), ("1e-3", 1e-3),
    ("+1E5", 1e5), ("-2.5e2", -250.0), (".5", 0.5), ("1.", 1.0),
])
def test_a_float_as_people_write_it_is_a_float(text, value):
    found = load(text)
    assert type(found) is float and found == value


@pytest.mark.parametrize("text", ["3", "-2", "0x10", "1_000", "abc", "1e", "e5", "1.2.3",
                                  "true", "null", "2024-01-01", "[1, 1e3]", "{a: 1e3}"])
def test_everything_else_reads_as_safe_load_reads_it(text):
    expected = yaml.safe_load(text)
    if text in ("[1, 1e3]", "{a: 1e3}"):  # YAML 1.1 leaves the 1e3 a string
        expected = [1, 1000.0] if text.startswith("[") else {"a": 1000.0}
    assert load(text) == expected
    assert type(load(text)) is type(expected)


def test_inf_and_nan_stay_yaml_s_own_and_safe_load_is_untouched():
    assert load(".inf") == math.inf and math.isnan(load(".nan"))
    assert yaml.safe_load("1e308") == "1e308"  # the loader's resolver is its own
