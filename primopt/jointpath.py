"""The path of a movement between its samples: the quintic spline of its joint angles.

A movement of primopt is J joint-angle samples over its duration. What a robot executes, and
what its checks judge, is the C2 quintic interpolating spline of those samples from rest to
rest (:class:`JointPath`): :mod:`primopt.robot.timing` times and samples it for a controller,
:mod:`primopt.balance.check` evaluates the robot's ZMP along it.

May use: numpy, scipy (``scipy.interpolate``), :mod:`primopt.errors`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from primopt.errors import InputError

#: Tolerance of a position limit, rad: the optimiser meets its bounds to ~1e-8 rad (Ipopt's
#: bound relaxation), the round-off :meth:`primopt.arm.ArmModel.check_posture` accepts.
POSITION_ATOL = 1e-6
#: Points of the dense checks between two consecutive samples of a movement
#: (:meth:`JointPath.dense`: the effort bound of :class:`primopt.robot.timing.EffortCurve`,
#: the ZMP of :func:`primopt.balance.check.balance_report`): a grid of the phase, the same at any
#: duration and control rate.
DENSE_PER_INTERVAL = 32


class JointPath:
    """The quintic interpolating spline of joint samples, from rest to rest.

    Parameters
    ----------
    t
        Sample times (J,), s, strictly increasing, J >= 2.
    q
        Joint angles (J, n), rad, finite.
    lower, upper
        Position limits (n,), rad, or None. A joint whose spline crosses a limit (by more than
        :data:`POSITION_ATOL`) between samples that keep it is repaired (:meth:`repaired`).

    The path is parametrized by the phase s = (t - t[0]) / T0 in [0, 1] (T0 = t[-1] - t[0]);
    velocity and acceleration are zero at both ends. Each piece between two samples is the
    quintic of its end values, slopes and curvatures (Hermite data), so the path is C2:
    accelerations, hence torques, are continuous.

    **Position limits.** An interpolating spline overshoots its samples where the path turns
    (a reach answer sitting on a joint limit: the spline leaves it by ~1e-5 rad between
    samples). On a joint whose spline crosses a limit, the slope and curvature at the sample
    nearest the crossed limit are set to zero (the sample becomes a point of rest of that
    joint), piece by piece until no piece crosses: a piece with zero slope and curvature at
    both ends is the monotone quintic 10u^3 - 15u^4 + 6u^5 between its samples, so the repair
    ends, the path still passes through every sample and stays C2. The other pieces and the
    other joints keep the spline (SciPy's PCHIP or Akima would not overshoot either, but they
    are only C1: accelerations, hence torques, would jump at every sample).
    """

    def __init__(
        self,
        t: object,
        q: object,
        lower: np.ndarray | None = None,
        upper: np.ndarray | None = None,
    ) -> None:
        from scipy.interpolate import BPoly, PPoly, make_interp_spline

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
        quintic = make_interp_spline(s, q, k=5, bc_type=(rest, rest))
        #: Hermite data at the samples (J, 3, n): value, slope and curvature in phase.
        self.knot_data = np.stack([q, quintic(s, nu=1), quintic(s, nu=2)], axis=1)
        self.knots = s
        self.samples = q
        self._repaired: dict[int, list[int]] = {}
        self._hermite = lambda data: PPoly.from_bernstein_basis(BPoly.from_derivatives(s, data))
        #: The path q(s), a SciPy ``PPoly`` with values (n,): ``spline(s, nu)``.
        self.spline = self._hermite(self.knot_data)
        if lower is not None and upper is not None:
            for h in range(self.n):
                self._keep_within(h, float(lower[h]), float(upper[h]))

    @property
    def n(self) -> int:
        """Number of joints."""
        return int(self.samples.shape[1])

    @property
    def repaired(self) -> dict[str, list[int]]:
        """The joints repaired to keep a position limit: joint index -> samples made rests."""
        return {str(h): sorted(k) for h, k in self._repaired.items()}

    def _joint(self, h: int, order: int = 0) -> Any:
        from scipy.interpolate import PPoly

        curve = PPoly(self.spline.c[:, :, h], self.spline.x)
        return curve.derivative(order) if order else curve

    def _keep_within(self, h: int, lower: float, upper: float) -> None:
        """Repair joint ``h`` (see the class docstring) if its spline crosses a limit."""
        y = self.samples[:, h]
        if y.min() < lower - POSITION_ATOL or y.max() > upper + POSITION_ATOL:
            return  # the samples themselves break it: reported, no interpolant can help
        data = self.knot_data[:, :, h].copy()
        rests: set[int] = set()
        curve = self._joint(h)  # the spline as it is, until a repair changes it
        while True:
            piece_min, piece_max = _piece_extrema(curve)
            high = np.flatnonzero(piece_max > upper + POSITION_ATOL)
            low = np.flatnonzero(piece_min < lower - POSITION_ATOL)
            if high.size == 0 and low.size == 0:
                break
            for i, nearest in [(i, np.argmax) for i in high] + [(i, np.argmin) for i in low]:
                ends = [i, i + 1]
                first = ends[int(nearest(y[ends]))]
                k = first if first not in rests else ends[0] + ends[1] - first
                rests.add(k)
                data[k, 1:] = 0.0
            curve = self._hermite(data)
        if rests:
            self._repaired[h] = [int(k) for k in sorted(rests)]
            self.knot_data[:, :, h] = data
            self.spline = self._hermite(self.knot_data)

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

    def dense(self, per_interval: int = DENSE_PER_INTERVAL) -> tuple[np.ndarray, ...]:
        """The path on a fine phase grid: ``per_interval`` points between consecutive samples.

        The grid depends on the samples only (not on a duration or a control rate), and holds
        every sample. Returns the phases s (P,) and q (rad), dq/ds, d2q/ds2 (P, n) there.
        """
        u = np.arange(per_interval) / per_interval
        s = np.r_[(self.knots[:-1, None] + np.diff(self.knots)[:, None] * u).ravel(), 1.0]
        return s, self.spline(s), self.spline(s, nu=1), self.spline(s, nu=2)

    def peaks(self) -> dict[str, np.ndarray]:
        """Exact extrema of the path over s in [0, 1], per joint (n,) each.

        ``min``, ``max``: of q (rad); ``velocity``: of |dq/ds| (rad per unit phase);
        ``acceleration``: of |d2q/ds2|. A velocity in time is ``velocity / T`` for a duration
        T, an acceleration ``acceleration / T**2``.
        """
        out = {key: np.zeros(self.n) for key in ("min", "max", "velocity", "acceleration")}
        for h in range(self.n):
            for order, keys in ((0, ("min", "max")), (1, ("velocity",)), (2, ("acceleration",))):
                curve = self._joint(h, order)
                roots = curve.derivative().roots(extrapolate=False)
                s = np.r_[curve.x, roots[np.isfinite(roots)]]
                s = s[(s >= 0.0) & (s <= 1.0)]
                values = curve(s)
                if order == 0:
                    out["min"][h], out["max"][h] = values.min(), values.max()
                else:
                    out[keys[0]][h] = np.abs(values).max()
        return out


def dense_maps(count: int, per_interval: int) -> tuple[np.ndarray, np.ndarray]:
    """The unrepaired path of ``count`` equally spaced samples on its dense grid, as matrices.

    The spline through samples q (J, n) without position limits is linear in q: the
    interpolating quintic and the Hermite pieces are. Returns the phases s (P,) of
    :meth:`JointPath.dense` ``(per_interval)`` and ``maps`` (3, P, J): ``maps[d] @ q`` is
    the d-th phase derivative of the path there (rad, rad per unit phase, ... ).
    """
    if not (isinstance(count, int) and count >= 2):
        raise InputError("count", count, "an integer >= 2 (samples)")
    if not (isinstance(per_interval, int) and per_interval >= 1):
        raise InputError("per_interval", per_interval, "a positive integer")
    path = JointPath(np.linspace(0.0, 1.0, count), np.eye(count))
    s, *maps = path.dense(per_interval)
    return s, np.stack(maps)


def hull_maps(count: int, split: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Linear maps of ``count`` equally spaced samples to bounds of their unrepaired path.

    Each piece of the path (the spline of :func:`dense_maps`, split in ``split`` equal
    sub-pieces) is a quintic in Bernstein form: it lies between the least and the largest of
    its 6 Bernstein coefficients, and its phase velocity (a quartic) between those of its 5.
    The coefficients are linear in the samples q (``count``, n). Returns ``position``
    (P, ``count``): ``position @ q`` the coefficients of q that are not the value at a sample
    (rad); and ``velocity`` (V, ``count``): those of dq/ds, each piece's first four and the
    last one (rad per unit phase; the path's velocity in time is dq/ds / T for a duration
    T). Keeping every value of them within bounds keeps the continuous path within them:
    a sufficient condition, exact at the samples, tighter with ``split``.
    """
    from scipy.interpolate import BPoly

    if not (isinstance(count, int) and count >= 2):
        raise InputError("count", count, "an integer >= 2 (samples)")
    if not (isinstance(split, int) and split >= 1):
        raise InputError("split", split, "a positive integer")
    path = JointPath(np.linspace(0.0, 1.0, count), np.eye(count))
    u = np.arange(split) / split
    s = np.r_[(path.knots[:-1, None] + np.diff(path.knots)[:, None] * u).ravel(), 1.0]
    # the same quintic on every sub-piece: a quintic is its value, slope and curvature at ends
    pieces = BPoly.from_derivatives(s, np.stack([path.spline(s, nu=d) for d in range(3)], axis=1))
    inner = np.ones(len(s) - 1, dtype=bool)  # whether a sub-piece starts between samples
    inner[::split] = False
    coefficients = pieces.c  # (6, pieces, count)
    position = np.r_[
        coefficients[1:5].transpose(1, 0, 2).reshape(-1, count), coefficients[0, inner]
    ]
    slopes = pieces.derivative().c  # (5, pieces, count)
    velocity = np.r_[slopes[:4].transpose(1, 0, 2).reshape(-1, count), slopes[4, -1:]]
    return position, velocity


def shortest_durations(peak: np.ndarray, limit: np.ndarray, order: int = 1) -> np.ndarray:
    """The shortest duration (s) per joint (n,) at which a path keeps its limits of ``order``.

    ``peak`` (n,) the path's peak |d^order q / ds^order| over the phase (:meth:`JointPath.peaks`'s
    ``velocity`` for order 1, ``acceleration`` for 2), ``limit`` (n,) the limits in time
    (rad/s, rad/s^2; inf: none): run in T s the peak in time is peak / T**order, so
    T = (peak / limit) ** (1 / order); 0 where there is no limit.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(np.isinf(limit), 0.0, np.asarray(peak, dtype=float) / limit)
    return ratio ** (1.0 / order)


def _piece_extrema(curve: Any) -> tuple[np.ndarray, np.ndarray]:
    """The lowest and highest value of each piece of a scalar ``PPoly`` (m,), exactly."""
    x = curve.x
    roots = curve.derivative().roots(extrapolate=False)
    roots = roots[np.isfinite(roots)]
    points = np.r_[x, roots]
    piece = np.clip(np.searchsorted(x, points, side="right") - 1, 0, len(x) - 2)
    values = curve(points)
    lowest = np.full(len(x) - 1, np.inf)
    highest = np.full(len(x) - 1, -np.inf)
    np.minimum.at(lowest, piece, values)
    np.maximum.at(highest, piece, values)
    # a breakpoint belongs to both pieces it joins
    np.minimum.at(lowest, np.arange(1, len(x) - 1) - 1, values[1 : len(x) - 1])
    np.maximum.at(highest, np.arange(1, len(x) - 1) - 1, values[1 : len(x) - 1])
    return lowest, highest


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
