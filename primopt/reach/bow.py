"""How much people's hand paths bow at a reach distance: the path ratio fitted on distance.

The recorded people's hand path bows more, relative to its straight line, the shorter the
reach (``docs/benchmarks.md``). A :class:`PathBow` is the fit of that trend over recorded
hand paths (J, 3) m, the path ratio r (path length over straight line) against the straight
distance D (m) from the path's start to its end, by least squares on logarithms:

    r(D) = 1 + c D^b,       log(r - 1) = log c + b log D

Outside the fitted distances it holds the value at the nearest one (as the duration model,
:mod:`primopt.durations`). The human-like reach's reference takes the share of the prior
movement's bow that gives it the ratio r(D) of its own distance
(:attr:`primopt.reach.settings.ReachSettings.reference_ratio`,
:meth:`primopt.reach.objective.ReachObjective.matched_share`).

Fitted at a ``quantile`` q (%), the same trend is moved to the q-th percentile of the paths'
residuals of log(r - 1): ``c exp(e_q) D^b``, the ratio that q % of the paths bow less than
at their distance. The 10 % trend is the floor of the human-like reach's answers
(:attr:`primopt.reach.settings.ReachSettings.path_ratio_floor`).

May use: casadi, numpy, :mod:`primopt.database` (its type), :mod:`primopt.errors`,
:mod:`primopt.metrics`, :mod:`primopt.reach.joint_range` (the source databases' paths).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from primopt.errors import InputError
from primopt.metrics import path_ratio
from primopt.reach.joint_range import source_paths

if TYPE_CHECKING:
    from primopt.database import Database

#: The smallest path ratio excess r - 1 a path takes part in the fit with (a straight path's
#: logarithm is not finite).
_MIN_EXCESS = 1e-6


@dataclass(frozen=True)
class PathBow:
    """The fit r(D) = 1 + c D^b (see the module docstring).

    Parameters
    ----------
    scale
        c (m^-b, > 0).
    exponent
        b.
    distance_range_m
        The smallest and largest straight distance of the fitted paths, m.
    rms, paths
        The RMS residual of r over the fitted paths and their number.
    origin
        Whose paths.
    """

    scale: float
    exponent: float
    distance_range_m: tuple[float, float]
    rms: float = 0.0
    paths: int = 0
    origin: str = ""

    def __post_init__(self) -> None:
        lo, hi = (float(v) for v in self.distance_range_m)
        if not (np.isfinite(self.scale) and self.scale > 0 and np.isfinite(self.exponent)):
            raise InputError("scale, exponent", (self.scale, self.exponent), "c > 0 and a finite b")
        if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo <= hi):
            raise InputError("distance_range_m", self.distance_range_m, "0 < lo <= hi, m")
        object.__setattr__(self, "distance_range_m", (lo, hi))
        object.__setattr__(self, "scale", float(self.scale))
        object.__setattr__(self, "exponent", float(self.exponent))

    @classmethod
    def of_paths(cls, hand: np.ndarray, origin: str, quantile: float | None = None) -> PathBow:
        """The fit over hand paths ``hand`` (M, 3, J) m (paths shorter than 1 mm skipped).

        ``quantile`` q in (0, 100): the trend moved to the q-th percentile of the residuals
        (the module docstring); None: the least-squares trend.
        """
        if quantile is not None and not (isinstance(quantile, int | float) and 0 < quantile < 100):
            raise InputError("quantile", quantile, "a percentile in (0, 100), or None")
        hand = np.asarray(hand, dtype=float)
        if hand.ndim != 3 or hand.shape[1] != 3 or not np.all(np.isfinite(hand)):
            raise InputError("hand", hand.shape, "finite hand paths (M, 3, J), m")
        distance = np.linalg.norm(hand[:, :, -1] - hand[:, :, 0], axis=1)
        keep = distance >= 1e-3
        if np.count_nonzero(keep) < 2 or np.ptp(distance[keep]) <= 0:
            raise InputError("hand", hand.shape, "two or more paths of different lengths >= 1 mm")
        d = distance[keep]
        r = np.array([path_ratio(h.T) for h in hand[keep]])
        design = np.stack([np.ones_like(d), np.log(d)], axis=1)
        excess = np.log(np.maximum(r - 1, _MIN_EXCESS))
        (log_c, b), *_ = np.linalg.lstsq(design, excess, rcond=None)
        if quantile is not None:
            log_c += float(np.percentile(excess - design @ [log_c, b], quantile))
        fit = cls(float(np.exp(log_c)), float(b), (float(d.min()), float(d.max())), origin=origin)
        rms = float(np.sqrt(np.mean((fit.ratio(d) - r) ** 2)))
        return cls(fit.scale, fit.exponent, fit.distance_range_m, rms, len(d), origin)

    @classmethod
    def from_databases(
        cls, found: list[tuple[Database, str]], quantile: float | None = None
    ) -> PathBow | None:
        """The fit over the converged movements of the source databases a primitives file lists.

        ``found`` those that could be read (:func:`primopt.reach.joint_range.source_databases`);
        None when there are none. ``quantile`` as in :meth:`of_paths`.
        """
        paths = source_paths(found, "hand")
        return None if paths is None else cls.of_paths(*paths, quantile=quantile)

    @property
    def parameters(self) -> tuple[float, float, float, float]:
        """(c, b, lowest D m, highest D m): what :class:`ReachSettings` carries."""
        return (self.scale, self.exponent, *self.distance_range_m)

    @classmethod
    def of_parameters(cls, parameters: tuple[float, ...], name: str = "reference_ratio") -> PathBow:
        """The fit of :attr:`parameters` (an :class:`InputError` naming ``name`` if bad)."""
        values = tuple(parameters)
        if len(values) != 4:
            raise InputError(name, values, "(c, b, lowest D m, highest D m)")
        return cls(values[0], values[1], (values[2], values[3]))

    def ratio(self, distance):
        """r(D) of straight distances ``distance`` m: numbers, arrays or a CasADi expression."""
        lo, hi = self.distance_range_m
        if isinstance(distance, ca.MX | ca.SX | ca.DM):
            return 1.0 + self.scale * ca.fmin(ca.fmax(distance, lo), hi) ** self.exponent
        return 1.0 + self.scale * np.clip(distance, lo, hi) ** self.exponent
