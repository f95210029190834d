"""Which items of a file to show: selection strings such as ``0-9,15`` and their checks.

Pure Python and numpy (no rerun): used by :mod:`primopt.viz.show` and :mod:`primopt.viz.record`.
May use: numpy, :mod:`primopt.errors`.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Sequence

import numpy as np

from primopt.errors import InputError

_TOKEN = re.compile(r"\s*(\d+)\s*(?:-\s*(\d+)\s*)?")


def parse_selection(text: str, n: int) -> list[int]:
    """Parse a selection such as ``"0-9,15"`` of items in [0, n) into sorted unique indices.

    Parameters
    ----------
    text
        Comma-separated indices ``i`` and inclusive ranges ``a-b`` (``a <= b``).
    n
        Number of items: every index must be in [0, n).

    Raises
    ------
    InputError
        If ``text`` is empty, malformed, has a reversed range or an index outside [0, n).
    """
    expected = f"indices or ranges such as '0-9,15' in [0, {n})"
    if not isinstance(text, str) or not text.strip():
        raise InputError("selection", text, f"a non-empty selection: {expected}")
    chosen: set[int] = set()
    for token in text.split(","):
        match = _TOKEN.fullmatch(token)
        if match is None:
            raise InputError("selection", text, f"{expected} (bad item {token!r})")
        low = int(match.group(1))
        high = int(match.group(2)) if match.group(2) is not None else low
        if high < low:
            raise InputError("selection", text, f"{expected} (range {token.strip()!r} reversed)")
        if high >= n:
            raise InputError("selection", text, f"{expected} ({high} is out of range)")
        chosen.update(range(low, high + 1))
    return sorted(chosen)


def check_indices(name: str, values: Iterable[int], valid: Sequence[int]) -> list[int]:
    """Return ``values`` as sorted unique ints, all in ``valid``, or raise InputError."""
    values = list(values)
    if not values:
        raise InputError(name, values, "a non-empty selection")
    allowed = {int(v) for v in valid}
    if not all(isinstance(v, int | np.integer) and not isinstance(v, bool) for v in values):
        raise InputError(name, values, "integer indices")
    missing = sorted({int(v) for v in values} - allowed)
    if missing:
        raise InputError(name, missing, f"indices among the stored ones ({ranges(valid)})")
    return sorted({int(v) for v in values})


def ranges(values: Sequence[int]) -> str:
    """Compact text of integers: ``0-3,7`` (``none`` if empty)."""
    items = sorted({int(v) for v in values})
    if not items:
        return "none"
    parts, start, prev = [], items[0], items[0]
    for v in items[1:] + [None]:
        if v is not None and v == prev + 1:
            prev = v
            continue
        parts.append(str(start) if start == prev else f"{start}-{prev}")
        if v is not None:
            start = prev = v
    return ",".join(parts)
