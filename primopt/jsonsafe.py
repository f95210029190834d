"""Values as JSON can hold them: the one rule for every JSON primopt writes (CLI, exports).

JSON has no nan or inf: :func:`finite` turns them into ``null`` (None), through dicts, lists
and tuples.
May use: the standard library only.
"""

from __future__ import annotations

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
