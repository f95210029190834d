"""The joint range the recorded people used: where a human model's reach answers stay.

The reach objective and the weight prior do not see how far a joint goes: on a person who
was never recorded, the prior's cheapest correction of a hand far from the prior movement's
can bend a joint beyond anything people did (the wrist extended to its anatomical limit,
``docs/benchmarks.md``). A :class:`JointRange` is the range of each joint over the source
movements, widened by :data:`RANGE_MARGIN_RAD`: the reacher keeps every sample inside it (as
rows on the weights, beside the arm's limits) where the target allows (also from a start
ending on the target inside it, :meth:`primopt.reach.reacher.Reacher.range_start`); a query it
cannot answer ``ok`` inside it, it answers inside the range widened by :data:`WIDER_MARGIN_RAD`
more, and failing that within the arm's limits alone
(:attr:`primopt.reach.settings.ReachSettings.joint_range`).

May use: numpy, :mod:`primopt.errors`, :mod:`primopt.database`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from primopt.errors import InputError, PrimoptError

if TYPE_CHECKING:
    from primopt.database import Database

#: How far beyond the recorded range a joint may go, rad (5 deg).
RANGE_MARGIN_RAD = float(np.radians(5.0))
#: How much further the range is widened, rad, for a query not ``ok`` inside it, before the
#: arm's limits alone (5 deg: with :data:`RANGE_MARGIN_RAD`, the recorded angles +-10 deg,
#: the bound the human benchmarks hold an answer's joints to).
WIDER_MARGIN_RAD = float(np.radians(5.0))


@dataclass(frozen=True)
class JointRange:
    """Per joint (lower, upper) rad: ``bounds`` n pairs; ``origin`` whose movements."""

    bounds: tuple[tuple[float, float], ...]
    origin: str = ""

    def __post_init__(self) -> None:
        b = np.array(self.bounds, dtype=float)
        shaped = b.ndim == 2 and b.shape[1] == 2
        if not shaped or not np.all(np.isfinite(b)) or np.any(b[:, 0] > b[:, 1]):
            raise InputError("joint_range", self.bounds, "n finite (lower, upper) pairs, rad")
        object.__setattr__(self, "bounds", tuple((float(lo), float(hi)) for lo, hi in b))

    @classmethod
    def of_paths(cls, q: np.ndarray, origin: str, margin: float = RANGE_MARGIN_RAD) -> JointRange:
        """The range of joint paths ``q`` (M, n, J) rad, widened by ``margin`` rad."""
        q = np.asarray(q, dtype=float)
        if q.ndim != 3 or q.shape[0] < 1 or not np.all(np.isfinite(q)):
            raise InputError("q", q.shape, "finite joint paths (M >= 1, n, J), rad")
        if not (np.isfinite(margin) and margin >= 0):
            raise InputError("margin", margin, "a margin >= 0 rad")
        low, high = q.min(axis=(0, 2)) - margin, q.max(axis=(0, 2)) + margin
        return cls(tuple(zip(low.tolist(), high.tolist(), strict=True)), origin)

    @classmethod
    def from_databases(cls, found: list[tuple[Database, str]]) -> JointRange | None:
        """The range of the converged movements of the source databases a primitives file lists.

        ``found`` those that could be read (:func:`source_databases`); None when there are none
        (no range is then imposed).
        """
        paths = source_paths(found, "q")
        return None if paths is None else cls.of_paths(*paths)

    @property
    def lower(self) -> np.ndarray:
        """The lower bounds (n,) rad."""
        return np.array([lo for lo, _ in self.bounds])

    @property
    def upper(self) -> np.ndarray:
        """The upper bounds (n,) rad."""
        return np.array([hi for _, hi in self.bounds])


def source_databases(sources: list[dict[str, object]]) -> list[tuple[Database, str]]:
    """The readable source databases a primitives file lists, with converged movements.

    Each with its file name; the unreadable are skipped.
    """
    from primopt.database import read_database

    found = []
    for source in sources:
        path = str(source.get("path", ""))
        try:
            db = read_database(path)
        except (PrimoptError, OSError):
            continue
        if np.any(db.converged):
            found.append((db, path.rsplit("/", 1)[-1]))
    return found


def source_paths(found: list[tuple[Database, str]], of: str) -> tuple[np.ndarray, str] | None:
    """The source databases' converged paths ``of`` and where they came from, or None.

    ``of`` ``"q"`` (M, n, J) rad or ``"hand"`` (M, 3, J) m; ``found`` the databases that could
    be read (:func:`source_databases`); None when there are none.
    """
    if not found:
        return None
    paths = np.concatenate([getattr(db, of)[db.converged] for db, _ in found])
    return paths, f"{len(paths)} source movements of {', '.join(n for _, n in found)}"
