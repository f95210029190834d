"""Entity-path parts and timelines: the names every primopt recording is logged under.

Imports rerun inside the functions only.
May use: numpy, rerun.
"""

from __future__ import annotations

from typing import Any

import numpy as np


def part(name: str) -> str:
    """``name`` as one entity-path part (escaped if needed)."""
    import rerun as rr

    return rr.escape_entity_path_part(str(name))


def time_columns(t: np.ndarray) -> list[Any]:
    """The index columns of J samples: ``time`` (duration, s) and ``sample`` (sequence)."""
    import rerun as rr

    return [
        rr.TimeColumn("time", duration=np.asarray(t, dtype=float)),
        rr.TimeColumn("sample", sequence=np.arange(len(t))),
    ]
