"""Time laws of robot trajectories: a quintic spline of the samples, time scaling and limits.

A movement of primopt is J joint-angle samples over its duration. A controller needs the same
path at its own rate, slow enough for the robot. This module

- fits a quintic interpolating spline through the samples (:class:`JointPath`), from rest to
  rest (velocity and acceleration zero at both ends: the optimal movements start at rest by
  constraint and end at rest, and reach results are weighted sums of such movements);
- scales time uniformly (a duration T for the whole path: velocities scale by T0/T,
  accelerations by (T0/T)^2) and samples the path at the control rate (:meth:`JointPath.sample`);
- finds the shortest duration within the velocity and acceleration limits, exactly: the peaks
  of |qd| and |qdd| of a piecewise polynomial are at its breakpoints or at roots of its next
  derivative (:meth:`JointPath.peaks`, :func:`shortest_duration`);
- measures the margin to every limit (:func:`margins`): position and velocity limits of the
  URDF, an acceleration limit given by the user, the URDF's effort limits for torques.

Nothing here clips a trajectory: a trajectory that breaks a limit is reported as such.
May use: numpy, scipy (``scipy.interpolate``), :mod:`primopt.errors`; it knows no arm model
(:mod:`primopt.robot.export` computes the torques).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from primopt.errors import InputError

#: Tolerance of a limit check: a peak breaks its limit by more than
#: ``LIMIT_RTOL * max(1, |limit|)`` (round-off of the exact fit is not a violation).
LIMIT_RTOL = 1e-9
#: Tolerance of a position limit, rad: the optimiser meets its bounds to ~1e-8 rad (Ipopt's
#: bound relaxation), the round-off :meth:`primopt.arm.ArmModel.check_posture` accepts.
POSITION_ATOL = 1e-6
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


class JointPath:
    """The quintic interpolating spline of joint samples, from rest to rest.

    Parameters
    ----------
    t
        Sample times (J,), s, strictly increasing, J >= 2.
    q
        Joint angles (J, n), rad, finite.

    The path is parametrized by the phase s = (t - t[0]) / T0 in [0, 1] (T0 = t[-1] - t[0]);
    velocity and acceleration are zero at both ends.
    """

    def __init__(self, t: object, q: object) -> None:
        from scipy.interpolate import make_interp_spline

        t = np.asarray(t, dtype=float)
        q = np.asarray(q, dtype=float)
        if q.ndim != 2 or q.shape[0] < 2 or q.shape[1] < 1:
            raise InputError("q", q.shape, "joint samples of shape (J, n), J >= 2")
        if t.shape != (q.shape[0],):
            raise InputError("t", t.shape, f"sample times of shape ({q.shape[0]},)")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(q))):
            raise InputError("q", "nan or inf", "finite samples")
        if np.any(np.diff(t) <= 0):
            raise InputError("t", t.tolist()[:8], "strictly increasing sample times (s)")
        self.source_duration = float(t[-1] - t[0])
        s = (t - t[0]) / self.source_duration
        s[-1] = 1.0
        zero = np.zeros(q.shape[1])
        rest = [(1, zero), (2, zero)]
        #: The spline q(s), a scipy ``BSpline`` of degree 5 with values (n,).
        self.spline = make_interp_spline(s, q, k=5, bc_type=(rest, rest))
        self.samples = q

    @property
    def n(self) -> int:
        """Number of joints."""
        return int(self.samples.shape[1])

    def sample(self, duration: float, rate: float) -> tuple[np.ndarray, ...]:
        """The path run in ``duration`` s, sampled at ``rate`` Hz.

        ``duration * rate`` must be a whole number N of periods (see :func:`periods`).

        Returns
        -------
        t
            Times (N + 1,), s: ``k / rate``.
        q, qd, qdd
            Joint angles, velocities and accelerations (N + 1, n), rad, rad/s, rad/s^2.
        """
        count = periods(duration, rate)
        t = np.arange(count + 1) / rate
        s = np.clip(t / duration, 0.0, 1.0)
        s[-1] = 1.0
        q = self.spline(s)
        qd = self.spline(s, nu=1) / duration
        qdd = self.spline(s, nu=2) / duration**2
        return t, q, qd, qdd

    def peaks(self) -> dict[str, np.ndarray]:
        """Exact extrema of the path over s in [0, 1], per joint (n,) each.

        ``min``, ``max``: of q (rad); ``velocity``: of |dq/ds| (rad per unit phase);
        ``acceleration``: of |d2q/ds2|. A velocity in time is ``velocity / T`` for a duration
        T, an acceleration ``acceleration / T**2``.
        """
        from scipy.interpolate import BSpline, PPoly

        out = {key: np.zeros(self.n) for key in ("min", "max", "velocity", "acceleration")}
        knots, coefs, k = self.spline.t, self.spline.c, self.spline.k
        for h in range(self.n):
            joint = BSpline(knots, coefs[:, h], k)
            for order, keys in ((0, ("min", "max")), (1, ("velocity",)), (2, ("acceleration",))):
                curve = PPoly.from_spline(joint.derivative(order) if order else joint)
                slope = PPoly.from_spline(joint.derivative(order + 1))
                roots = slope.roots(extrapolate=False)
                s = np.r_[curve.x, roots[np.isfinite(roots)]]
                s = s[(s >= 0.0) & (s <= 1.0)]
                values = curve(s)
                if order == 0:
                    out["min"][h], out["max"][h] = values.min(), values.max()
                else:
                    out[keys[0]][h] = np.abs(values).max()
        return out


def periods(duration: float, rate: float) -> int:
    """The number N of control periods of ``duration`` s at ``rate`` Hz (a whole number).

    Raises InputError unless ``duration * rate`` is within 1e-6 of a positive integer.
    """
    count = duration * rate
    whole = round(count)
    if whole < 1 or abs(count - whole) > 1e-6:
        raise InputError(
            "duration", duration, f"a positive whole number of periods of 1/{rate:g} s"
        )
    return int(whole)


def round_up(duration: float, rate: float) -> float:
    """``duration`` rounded up to a whole number of periods of 1/``rate`` s (at least one)."""
    return max(1, math.ceil(duration * rate - 1e-6)) / rate


def shortest_duration(peaks: dict[str, np.ndarray], limits: Limits) -> float:
    """The shortest duration T (s) at which the path keeps its velocity and acceleration limits.

    ``|qd| = velocity / T <= v_max`` and ``|qdd| = acceleration / T**2 <= a_max`` for every
    joint; ``peaks`` is :meth:`JointPath.peaks`. Returns 0 for a path that does not move.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        by_velocity = np.where(np.isinf(limits.velocity), 0.0, peaks["velocity"] / limits.velocity)
        by_acc = np.where(
            np.isinf(limits.acceleration), 0.0, peaks["acceleration"] / limits.acceleration
        )
    return float(max(np.max(by_velocity, initial=0.0), math.sqrt(np.max(by_acc, initial=0.0))))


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
        Peak |torque| per joint (n,), N*m, over the exported samples.
    limits
        The joint limits.
    joint_names
        The n joint names.

    Returns
    -------
    dict
        ``within_limits`` (bool), ``violations`` (one line each), and for each kind of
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
