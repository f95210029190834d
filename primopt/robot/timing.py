"""Time laws of robot trajectories: a quintic spline of the samples, time scaling and limits.

A movement of primopt is J joint-angle samples over its duration. A controller needs the same
path at its own rate, slow enough for the robot. This module

- fits a quintic interpolating spline through the samples (:class:`JointPath`, from
  :mod:`primopt.jointpath`), from rest to rest (velocity and acceleration zero at both ends:
  the optimal movements start at rest by constraint and end at rest, and reach results are
  weighted sums of such movements);
- scales time uniformly (a duration T for the whole path: velocities scale by T0/T,
  accelerations by (T0/T)^2) and samples the path at the control rate (:meth:`JointPath.sample`);
- keeps a path that touches a position limit within it (:class:`JointPath`, ``lower``/``upper``);
- finds the peaks of |qd| and |qdd| exactly: the extrema of a piecewise polynomial are at its
  breakpoints or at roots of its next derivative (:meth:`JointPath.peaks`);
- bounds the torques over the continuous path at any duration (:class:`EffortCurve`, from the
  dynamics on a phase grid that depends on the samples only);
- finds the shortest duration within the velocity, acceleration and effort limits
  (:func:`fit`), the same at any control rate (up to the rounding to whole periods);
- measures the margin to every limit (:func:`margins`): position and velocity limits of the
  URDF, an acceleration limit given by the user, the URDF's effort limits for torques.

Nothing here clips a trajectory: a trajectory that breaks a limit is reported as such.
May use: numpy, scipy (``scipy.interpolate``), :mod:`primopt.jointpath`, :mod:`primopt.errors`;
it knows no arm model (:mod:`primopt.robot.export` computes the torques).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from primopt.errors import InputError
from primopt.jointpath import DENSE_PER_INTERVAL as DENSE_PER_INTERVAL
from primopt.jointpath import POSITION_ATOL as POSITION_ATOL
from primopt.jointpath import JointPath as JointPath
from primopt.jointpath import periods as periods
from primopt.jointpath import shortest_durations

#: Tolerance of a limit check: a peak breaks its limit by more than
#: ``LIMIT_RTOL * max(1, |limit|)`` (round-off of the exact fit is not a violation).
LIMIT_RTOL = 1e-9
#: A URDF velocity limit from this value up (rad/s, revolute joints) is taken for a
#: placeholder and named in a warning: no arm joint of example-robot-data's real robots is
#: that fast, and such a limit leaves the effort limits alone to set a fitted duration.
PLACEHOLDER_VELOCITY = 50.0
#: The kinds of limits, in report order, and their units.
LIMIT_UNITS = {"position": "rad", "velocity": "rad/s", "acceleration": "rad/s^2", "effort": "N*m"}


@dataclass(frozen=True)
class Limits:
    """Joint limits of an arm, one value per joint (inf: no limit).

    Parameters
    ----------
    lower, upper
        Position limits (n,), rad.
    velocity
        Velocity limits (n,), rad/s, > 0.
    acceleration
        Acceleration limits (n,), rad/s^2, > 0.
    effort
        Effort (torque) limits (n,), N*m, > 0.
    """

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    effort: np.ndarray

    def __post_init__(self) -> None:
        n = np.asarray(self.lower).shape
        for name in ("lower", "upper", "velocity", "acceleration", "effort"):
            value = np.asarray(getattr(self, name), dtype=float)
            if value.shape != n or np.any(np.isnan(value)):
                raise InputError(f"limits.{name}", value.tolist(), f"{n[0]} numbers (no nan)")
            if name in ("velocity", "acceleration", "effort") and np.any(value <= 0):
                raise InputError(f"limits.{name}", value.tolist(), "positive values (inf: none)")
            object.__setattr__(self, name, value)
        if np.any(self.lower >= self.upper):
            raise InputError("limits.lower", self.lower.tolist(), "values below limits.upper")

    @property
    def n(self) -> int:
        """Number of joints."""
        return int(self.lower.size)

    def of(self, kind: str) -> np.ndarray:
        """The limit values of ``kind`` (velocity, acceleration, effort), (n,)."""
        return np.asarray(getattr(self, kind))


class EffortCurve:
    """Torques of a path at any duration, bounded between the points of a fine phase grid.

    Run in T s, a path's inverse-dynamics torque at phase s is
    ``tau(s, T) = dynamic(s) / T**2 + damping(s) / T + gravity(s)``, with
    ``dynamic = M(q) q'' + C(q, q') q'`` and ``damping = D q'`` (q', q'' per unit phase): the
    velocity terms of the equations of motion are quadratic in the velocities. From the three
    terms on :meth:`JointPath.dense`'s grid, the peak torque at any duration costs no new
    dynamics, and the shortest duration within the effort limits is the first root of a
    quadratic in 1/T (:meth:`shortest`).

    **Between the grid points**: a smooth curve exceeds the larger of two neighbouring grid
    values by at most ``h**2 / 8 * max|tau''|`` over the cell; ``|tau''| h**2`` is estimated by
    the second differences of the grid values (each term's, so the bound is quadratic in 1/T
    too), the largest of the point's and its neighbours'. :meth:`peak` is the grid's largest
    |tau| plus that term: a bound of the peak over the continuous path, whatever samples a
    controller takes.

    Parameters
    ----------
    dynamic, damping, gravity
        The three terms on the grid (P, n): N*m per unit phase^2, N*m per unit phase, N*m.
    """

    def __init__(self, dynamic: np.ndarray, damping: np.ndarray, gravity: np.ndarray) -> None:
        self.terms = np.stack([dynamic, damping, gravity])  # (3, P, n): u^2, u, 1 with u = 1/T
        second = np.zeros_like(self.terms)
        second[:, 1:-1] = np.abs(self.terms[:, :-2] - 2 * self.terms[:, 1:-1] + self.terms[:, 2:])
        spread = second.copy()
        spread[:, 1:] = np.maximum(spread[:, 1:], second[:, :-1])
        spread[:, :-1] = np.maximum(spread[:, :-1], second[:, 1:])
        #: The between-points terms (3, P, n), >= 0, same powers of 1/T as :attr:`terms`.
        self.between = spread / 8.0

    @staticmethod
    def _at(terms: np.ndarray, duration: float) -> np.ndarray:
        u = 1.0 / duration
        return terms[0] * u**2 + terms[1] * u + terms[2]

    def peak(self, duration: float) -> np.ndarray:
        """A bound of the peak |torque| (n,), N*m, over the path run in ``duration`` s."""
        values = np.abs(self._at(self.terms, duration)) + self._at(self.between, duration)
        return values.max(axis=0)

    def still(self) -> np.ndarray:
        """The peak |torque| (n,), N*m, of the path run infinitely slowly: gravity alone."""
        return (np.abs(self.terms[2]) + self.between[2]).max(axis=0)

    def shortest(self, limit: np.ndarray) -> float | None:
        """The shortest T (s) such that every duration from T up keeps ``limit`` (n,), N*m.

        None when no duration does (gravity alone breaks a limit: :meth:`still`); 0 when the
        limits hold at any speed. Within the tolerance of :func:`margins`.
        """
        limit = np.asarray(limit, dtype=float)
        if np.any(self.still() > limit + LIMIT_RTOL * np.maximum(1.0, np.abs(limit))):
            return None
        bound = limit  # the roots at the limit itself: round-off stays within the tolerance
        (a, b, g), (da, db, dg) = self.terms, self.between
        u_first = np.inf
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            # tau + between <= limit and -(tau - between) <= limit, as A u^2 + B u + C <= 0
            for sign in (1.0, -1.0):
                A, B, C = sign * a + da, sign * b + db, sign * g + dg - bound
                C = np.minimum(C, 0.0)  # <= 0 by the check above (round-off aside)
                root = np.sqrt(B**2 - 4 * A * C)
                u = np.where((B + root) > 0, -2 * C / (B + root), np.inf)
                u = np.where(np.isnan(u) | np.isinf(limit), np.inf, u)
                u_first = min(u_first, float(np.min(u, initial=np.inf)))
        return 0.0 if not np.isfinite(u_first) else 1.0 / u_first if u_first > 0 else None


@dataclass(frozen=True)
class Fit:
    """The shortest duration within every limit (:func:`fit`).

    Attributes
    ----------
    duration
        The duration, s, a whole number of control periods; None when none up to the longest.
    limited_by
        The kind of limit that sets it (``velocity``, ``acceleration``, ``effort``, or
        ``rate``: one control period) or, without a duration, the one that rules them out.
    reason
        Without a duration, one line saying why (it starts with the kind); else None.
    """

    duration: float | None
    limited_by: str
    reason: str | None = None


def fit(
    peaks: dict[str, np.ndarray],
    limits: Limits,
    effort: EffortCurve,
    rate: float,
    joint_names: list[str],
    longest: float,
) -> Fit:
    """The shortest duration (whole periods of 1/``rate`` s) within every limit.

    Velocity and acceleration give it exactly (``peaks``: :meth:`JointPath.peaks`), effort
    from the bound between the grid points (:meth:`EffortCurve.shortest`); every longer
    duration keeps the limits too, so rounding up to a whole period keeps them. The continuous
    duration does not depend on ``rate``: fits at two rates differ by less than the longer
    period. Position limits do not depend on time (they are reported, not fitted).
    """
    by_v = shortest_durations(peaks["velocity"], limits.velocity)
    by_a = shortest_durations(peaks["acceleration"], limits.acceleration, order=2)
    by_effort = effort.shortest(limits.effort)
    if by_effort is None:
        still = effort.still()
        h = int(np.argmax(still - limits.effort))
        return Fit(
            None,
            "effort",
            f"effort of {joint_names[h]}: gravity alone needs {still[h]:.6g} > limit "
            f"{limits.effort[h]:.6g} N*m on this path: no duration keeps it",
        )
    needs = {
        "velocity": float(np.max(by_v, initial=0.0)),
        "acceleration": float(np.max(by_a, initial=0.0)),
        "effort": by_effort,
        "rate": 1.0 / rate,
    }
    kind = max(needs, key=lambda k: needs[k])
    duration = round_up(needs[kind], rate)
    if duration > longest + 1e-9:
        return Fit(
            None,
            kind,
            f"{kind}: the limits need {needs[kind]:.6g} s, more than the longest {longest:g} s",
        )
    return Fit(duration, kind)


def placeholders(limits: Limits, joint_names: list[str]) -> list[str]:
    """The joints whose velocity limit looks like a placeholder (>= PLACEHOLDER_VELOCITY)."""
    return [
        name
        for name, v in zip(joint_names, limits.velocity, strict=True)
        if np.isfinite(v) and v >= PLACEHOLDER_VELOCITY
    ]


def round_up(duration: float, rate: float) -> float:
    """``duration`` rounded up to a whole number of periods of 1/``rate`` s (at least one)."""
    return max(1, math.ceil(duration * rate - 1e-6)) / rate


def shortest_duration(peaks: dict[str, np.ndarray], limits: Limits) -> float:
    """The shortest duration T (s) at which the path keeps its velocity and acceleration limits.

    ``|qd| = velocity / T <= v_max`` and ``|qdd| = acceleration / T**2 <= a_max`` for every
    joint; ``peaks`` is :meth:`JointPath.peaks`. Returns 0 for a path that does not move.
    """
    by_velocity = shortest_durations(peaks["velocity"], limits.velocity)
    by_acc = shortest_durations(peaks["acceleration"], limits.acceleration, order=2)
    return float(max(np.max(by_velocity, initial=0.0), np.max(by_acc, initial=0.0)))


def _check(peak: np.ndarray, limit: np.ndarray, atol: float = 0.0) -> np.ndarray:
    """Margins ``limit - peak`` (n,), round-off set to 0.

    A margin above ``-max(atol, LIMIT_RTOL * max(1, |limit|))`` is round-off, not a violation.
    """
    with np.errstate(invalid="ignore"):
        margin = np.asarray(limit - peak, dtype=float)
        tolerance = np.maximum(atol, LIMIT_RTOL * np.maximum(1.0, np.abs(limit)))
        close = (margin < 0) & (margin >= -tolerance)
    return np.where(close, 0.0, margin)


def margins(
    peaks: dict[str, np.ndarray],
    duration: float,
    effort: np.ndarray,
    limits: Limits,
    joint_names: list[str],
) -> dict[str, Any]:
    """The margin to every limit of a path run in ``duration`` s, per joint.

    Parameters
    ----------
    peaks
        :meth:`JointPath.peaks` of the path (exact over the continuous path).
    duration
        The duration it is run in, s.
    effort
        Peak |torque| per joint (n,), N*m: :meth:`EffortCurve.peak` (a bound over the
        continuous path), or the largest of it and the exported samples'.
    limits
        The joint limits.
    joint_names
        The n joint names.

    Returns
    -------
    dict
        ``within_limits`` (bool), ``violations`` (one line each, starting with its kind),
        ``broken`` (the kinds broken, in :data:`LIMIT_UNITS` order), and for each kind of
        :data:`LIMIT_UNITS` a dict with ``unit``, ``peak`` and ``limit`` (n,) (position: the
        lowest and highest angle and the limits), ``margin`` (n,), ``min_margin``,
        ``worst_joint`` and ``ok``. A margin is ``limit - peak`` (inf: no limit); negative
        breaks the limit.
    """
    report: dict[str, Any] = {}
    low = _check(limits.lower, peaks["min"], POSITION_ATOL)
    high = _check(peaks["max"], limits.upper, POSITION_ATOL)
    report["position"] = {
        "peak": {"min": peaks["min"], "max": peaks["max"]},
        "limit": {"lower": limits.lower, "upper": limits.upper},
        "margin": np.minimum(low, high),
    }
    values = {
        "velocity": peaks["velocity"] / duration,
        "acceleration": peaks["acceleration"] / duration**2,
        "effort": np.asarray(effort, dtype=float),
    }
    for kind, peak in values.items():
        report[kind] = {"peak": peak, "limit": limits.of(kind)}
        report[kind]["margin"] = _check(peak, limits.of(kind))
    violations = []
    for kind, unit in LIMIT_UNITS.items():
        entry = report[kind]
        margin = entry["margin"]
        worst = int(np.argmin(margin))
        entry.update(
            unit=unit,
            min_margin=float(margin[worst]),
            worst_joint=joint_names[worst],
            ok=bool(np.all(margin >= 0)),
        )
        for h in np.flatnonzero(margin < 0):
            if kind == "position":
                what = (
                    f"angle {peaks['min'][h]:.6g} below {limits.lower[h]:.6g}"
                    if low[h] < 0
                    else f"angle {peaks['max'][h]:.6g} above {limits.upper[h]:.6g}"
                )
            else:
                what = f"peak {entry['peak'][h]:.6g} > limit {entry['limit'][h]:.6g}"
            violations.append(f"{kind} of {joint_names[h]}: {what} {unit}")
        report[kind] = _plain(entry)
    report["within_limits"] = not violations
    report["violations"] = violations
    report["broken"] = [kind for kind in LIMIT_UNITS if not report[kind]["ok"]]
    return report


def _plain(obj: Any) -> Any:
    """Arrays to lists, numpy scalars to floats (JSON-ready; inf stays inf)."""
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, np.ndarray):
        return [float(v) for v in obj]
    if isinstance(obj, np.floating):
        return float(obj)
    return obj
