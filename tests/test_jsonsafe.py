"""The JSON rule: nan and inf become null, everywhere, and nothing else changes."""

import json
import math

from primopt.jsonsafe import finite


def test_non_finite_floats_become_null_in_nested_values():
    value = {"a": [1.0, math.nan, (math.inf, -math.inf)], "b": {"c": 2, "d": "nan"}, "e": None}
    expected = {"a": [1.0, None, [None, None]], "b": {"c": 2, "d": "nan"}, "e": None}
    assert finite(value) == expected
    text = json.dumps(finite(value), allow_nan=False)  # would raise on a nan left behind
    assert json.loads(text) == expected


def test_finite_values_pass_unchanged():
    assert finite(0.1) == 0.1 and finite(-0.0) == 0.0 and finite(True) is True
    assert finite([]) == [] and finite({}) == {}
