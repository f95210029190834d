"""The JSON rule: nan and inf become null, everywhere, and nothing else changes."""

import json
import math

import numpy as np

from primopt.jsonsafe import finite, json_line


def test_non_finite_floats_become_null_in_nested_values():
    value = {"a": [1.0, math.nan, (math.inf, -math.inf)], "b": {"c": 2, "d": "nan"}, "e": None}
    expected = {"a": [1.0, None, [None, None]], "b": {"c": 2, "d": "nan"}, "e": None}
    assert finite(value) == expected
    text = json.dumps(finite(value), allow_nan=False)  # would raise on a nan left behind
    assert json.loads(text) == expected


def test_finite_values_pass_unchanged():
    assert finite(0.1) == 0.1 and finite(-0.0) == 0.0 and finite(True) is True
    assert finite([]) == [] and finite({}) == {}


def test_a_json_line_is_the_compact_json_of_the_finite_value():
    values = [
        {"a": [1.0, math.nan, (math.inf, -math.inf)], "b": {"c": 2, "d": "nan"}, "e": None},
        {"x": np.float64(0.1) / 3, "q": np.arange(6.0).reshape(2, 3).tolist(), "s": "é", "t": (1,)},
        [0.1, -0.0, 1e-300, 123456789.0, True, False],
    ]
    for value in values:  # the text the streaming encoder writes from finite(value)
        expected = "".join(
            json.JSONEncoder(separators=(",", ":"), allow_nan=False).iterencode(finite(value))
        )
        assert json_line(value) == expected
    assert json_line(values[0]).startswith('{"a":[1.0,null,[null,null]]')
    assert "\n" not in json_line({"s": "a\nb"})
