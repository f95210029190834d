"""Values as JSON can hold them: the one rule for every JSON primopt writes (CLI, exports).

JSON has no nan or inf: :func:`finite` turns them into ``null`` (None), through dicts, lists
and tuples; :func:`json_line` writes a value as one compact line by that rule.
May use: the standard library only.
"""

from __future__ import annotations

import json
import math
from typing import Any


def finite(obj: Any) -> Any:
    """``obj`` with non-finite floats turned into None, in nested dicts, lists and tuples.

    Tuples become lists (as JSON writes them); other values are returned unchanged.
    """
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [finite(v) for v in obj]
    return obj


def json_line(obj: Any) -> str:
    """``obj`` as one compact JSON line (no newline), non-finite numbers as ``null``.

    The one-shot encoder (C) writes the value as it is; only a value holding a non-finite
    number (which it refuses) goes through :func:`finite` first. The text is the same either
    way: :func:`finite` changes nothing else JSON can see.
    """
    try:
        return json.dumps(obj, separators=(",", ":"), allow_nan=False)
    except ValueError:
        return json.dumps(finite(obj), separators=(",", ":"), allow_nan=False)
