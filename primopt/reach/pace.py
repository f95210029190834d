"""The pace of the recorded people: how much of its path a hand has covered at each sample.

The human-like reach's reference is the prior movement's hand path with its end error
spread along the minimum-jerk profile: far from the recorded targets the two timings differ
and their sum peaks early or late (``docs/benchmarks.md``). A :class:`Pace` is the median,
over recorded hand paths, of the fraction of the path's length covered at each normalised
sample: the reference is re-timed along its own arc length to it
(:attr:`primopt.reach.settings.ReachSettings.reference_timing`,
:attr:`primopt.reach.objective.ReachObjective.timing`).

May use: numpy, :mod:`primopt.database` (its type), :mod:`primopt.errors`,
:mod:`primopt.reach.joint_range` (the source databases' paths).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from primopt.errors import InputError
from primopt.reach.joint_range import source_paths

if TYPE_CHECKING:
    from primopt.database import Database


def covered_fraction(hand: np.ndarray) -> np.ndarray | None:
    """The fraction of its length a hand path (J, 3) m has covered at each sample, (J,).

    None for a path of zero length.
    """
    steps = np.linalg.norm(np.diff(hand, axis=0), axis=1)
    length = float(np.sum(steps))
    if not length > 0:
        return None
    return np.concatenate([[0.0], np.cumsum(steps) / length])


@dataclass(frozen=True)
class Pace:
    """The covered fraction (J,) at J evenly spaced normalised times; ``origin`` whose paths."""

    profile: tuple[float, ...]
    origin: str = ""

    def __post_init__(self) -> None:
        check_profile(self.profile, "profile")
        object.__setattr__(self, "profile", tuple(float(v) for v in self.profile))

    @classmethod
    def of_paths(cls, hand: np.ndarray, origin: str) -> Pace:
        """The median covered fraction of hand paths ``hand`` (M, 3, J) m (zero-length skipped)."""
        hand = np.asarray(hand, dtype=float)
        if hand.ndim != 3 or hand.shape[1] != 3 or not np.all(np.isfinite(hand)):
            raise InputError("hand", hand.shape, "finite hand paths (M, 3, J), m")
        covered = [c for h in hand if (c := covered_fraction(h.T)) is not None]
        if not covered:
            raise InputError("hand", hand.shape, "at least one hand path of nonzero length")
        # a median of nondecreasing profiles from 0 to 1 is one
        return cls(tuple(np.median(covered, axis=0).tolist()), origin)

    @classmethod
    def from_databases(cls, found: list[tuple[Database, str]]) -> Pace | None:
        """The pace of the converged movements of the source databases a primitives file lists.

        ``found`` those that could be read (:func:`primopt.reach.joint_range.source_databases`);
        None when there are none.
        """
        paths = source_paths(found, "hand")
        return None if paths is None else cls.of_paths(*paths)

    def at(self, samples: int) -> np.ndarray:
        """The profile at ``samples`` evenly spaced normalised times (linear interpolation)."""
        if not (isinstance(samples, int) and samples >= 2):
            raise InputError("samples", samples, "a number of samples >= 2")
        own = np.array(self.profile)
        return np.interp(np.linspace(0, 1, samples), np.linspace(0, 1, len(own)), own)


def check_profile(profile: object, name: str = "timing") -> np.ndarray:
    """A covered-fraction profile as an array (J,), or an :class:`InputError`.

    J >= 2 finite values, nondecreasing, from 0 to 1.
    """
    p = np.asarray(profile, dtype=float)
    good = p.ndim == 1 and len(p) >= 2 and np.all(np.isfinite(p))
    if not (good and abs(p[0]) < 1e-9 and abs(p[-1] - 1) < 1e-9 and np.all(np.diff(p) >= 0)):
        raise InputError(name, np.shape(p), "J >= 2 nondecreasing fractions from 0 to 1")
    return p
