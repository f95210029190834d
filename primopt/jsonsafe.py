"""Values as JSON can hold them: the one rule for every JSON primopt writes (CLI, exports).

JSON has no nan or inf: :func:`finite` turns them into ``null`` (None), through dicts, lists
and tuples; :func:`json_line` writes a value as one compact line by that rule. Reading is
bounded: :func:`read_bounded` reads a file, device or pipe up to a byte limit and
:func:`loads` parses JSON up to a nesting depth, so that no input makes a reader hang, grow
without bound or overflow the stack.
May use: the standard library, :mod:`primopt.errors` (the bound's error).
"""

from __future__ import annotations

import json
import math
import os
from typing import Any

from primopt.errors import BoundError

#: Largest JSON (or CSV) input a reader takes, bytes.
MAX_INPUT_BYTES = 64 * 2**20
#: Deepest nesting of lists and objects in JSON input.
MAX_DEPTH = 64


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


def read_bounded(path: str | os.PathLike[str], limit: int = MAX_INPUT_BYTES) -> bytes:
    """The bytes of ``path`` (a file, a device, a pipe), at most ``limit`` of them.

    Reads at most ``limit + 1`` bytes, whatever the file's size says (0 for a device or a
    pipe); raises :class:`BoundError` if there are more, OSError if it cannot be read.
    """
    with open(path, "rb") as stream:
        data = stream.read(limit + 1)
    if len(data) > limit:
        raise BoundError(f"more than {limit} bytes")
    return data


def _depth(value: Any) -> int:
    """Nesting depth of lists and dicts in ``value`` (a scalar: 0), without recursion."""
    deepest, stack = 0, [(value, 1)]
    while stack:
        item, level = stack.pop()
        if isinstance(item, dict | list):
            deepest = max(deepest, level)
            children = item.values() if isinstance(item, dict) else item
            stack += [(child, level + 1) for child in children if isinstance(child, dict | list)]
    return deepest


def loads(text: str | bytes, max_depth: int = MAX_DEPTH) -> Any:
    """``json.loads(text)``, refusing (:class:`BoundError`) lists and objects nested deeper.

    Raises ValueError for text that is not JSON (bytes not UTF-8 included).
    """
    try:
        value = json.loads(text)
    except RecursionError:
        # the parser's own stack overflowed: the depth says it all, no cause worth keeping
        raise BoundError(f"JSON nested deeper than {max_depth} levels") from None
    if _depth(value) > max_depth:
        raise BoundError(f"JSON nested deeper than {max_depth} levels")
    return value
