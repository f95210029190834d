"""The joint limits on the path a robot runs: velocities at a duration, angles between samples.

A reach answer is J joint samples over its duration T; what export and replay run is the
quintic spline through them from rest to rest (:class:`primopt.jointpath.JointPath`). The
samples are linear in the primitive weights (q_j = q1 + mean_j + Phi_j alpha) and the spline
is linear in its samples, so are the Bernstein coefficients of each of its pieces
(:func:`primopt.jointpath.hull_maps`): a piece lies between the least and the largest of
them, its phase velocity dq/ds between those of its own. :class:`PathRows` keeps them

- within the joint position limits (the coefficients that are not a sample's value: the
  sample rows are the reacher's), ``lower <= b <= upper``, so the spline stays inside the
  limits between the samples too (and export's repair of a spline crossing a limit,
  :class:`~primopt.jointpath.JointPath`, never changes it);
- within the URDF's joint velocity limits at the asked duration, ``|c| <= v_max T``
  (dq/dt = dq/ds / T), so the spline keeps them at every instant,

linear rows on the weights, exact (no linearisation), a sufficient condition (exact at the
samples, within a fraction of a percent of the spline's own peaks on smooth paths between
them: docs/reach.md). Joints without a limit (infinite position limits, a URDF velocity of 0
or none: human models) get no rows.

:func:`path_check` is the answer's independent check: the spline export runs (repaired as
export repairs it) evaluated by :meth:`JointPath.peaks` (its exact extrema, not the rows),
its peak velocities against the limits and the shortest duration that keeps them (export's
rule, :func:`primopt.jointpath.shortest_durations`).

May use: numpy, :mod:`primopt.jointpath`, :mod:`primopt.arm`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from primopt.arm import ArmModel
from primopt.jointpath import POSITION_ATOL, JointPath, hull_maps, shortest_durations

#: Sub-pieces of each piece of the spline whose Bernstein coefficients are rows, for the
#: position and for the velocity rows (the bound tightens as the square of the count; the
#: position rows bind only where a path presses against a limit).
POSITION_SPLIT, VELOCITY_SPLIT = 1, 2
#: The rows are imposed this far inside their limits (rad; rad per unit phase), so that an
#: answer that meets them within a solver's tolerance keeps the limits.
INSIDE = 1e-7
#: Relative tolerance of the check's velocity limits (round-off is not a violation, as
#: :data:`primopt.robot.timing.LIMIT_RTOL`).
VELOCITY_RTOL = 1e-9


class PathRows:
    """The spline's position and velocity limits as rows on the weights (module docstring).

    Parameters
    ----------
    arm
        The arm: its position limits (rad) and :attr:`~primopt.arm.ArmModel.velocity_limit`
        (rad/s).
    phi
        The primitives per sample (J, n, K), rad: d q_j / d alpha.
    mean
        The primitives' mean displacement from q1 (J, n), rad.
    """

    def __init__(self, arm: ArmModel, phi: np.ndarray, mean: np.ndarray) -> None:
        position = hull_maps(int(phi.shape[0]), POSITION_SPLIT)[0]
        velocity = hull_maps(int(phi.shape[0]), VELOCITY_SPLIT)[1]
        bounded = np.isfinite(arm.lower) & np.isfinite(arm.upper)
        limited = np.isfinite(arm.velocity_limit)
        k, n = phi.shape[2], arm.n
        pos_rows = np.einsum("pj,jnk->pnk", position, phi).reshape(-1, k)
        vel_rows = np.einsum("pj,jnk->pnk", velocity, phi).reshape(-1, k)
        # coefficients that no weight moves (the first piece's, of the start posture alone,
        # which may sit on a limit, as the sample rows leave the start out): no rows
        moves = [np.abs(rows).max(axis=1) > 1e-12 for rows in (pos_rows, vel_rows)]
        self._pos = moves[0] & np.tile(bounded, len(position))
        self._vel = moves[1] & np.tile(limited, len(velocity))
        #: The rows (R, K): the position rows first (coefficient after coefficient, the
        #: joints within), then the velocity rows.
        self.rows = np.vstack([pos_rows[self._pos], vel_rows[self._vel]])
        self._joint_pos = np.tile(np.arange(n), len(position))[self._pos]
        self._sum = np.repeat(position.sum(axis=1), n)[self._pos]  # 1 up to round-off
        self._pos_const = (position @ mean).ravel()[self._pos]
        self._pos_lower = arm.lower[self._joint_pos] + INSIDE
        self._pos_upper = arm.upper[self._joint_pos] - INSIDE
        self._vel_const = (velocity @ mean).ravel()[self._vel]
        self._vel_limit = np.tile(arm.velocity_limit, len(velocity))[self._vel]

    @property
    def velocity_rows(self) -> int:
        """Number of velocity rows (0 for an arm without velocity limits)."""
        return len(self._vel_const)

    def bounds(self, q0: np.ndarray, duration: float | None) -> tuple[np.ndarray, np.ndarray]:
        """The rows' bounds (R,) for start ``q0`` (n,) rad over ``duration`` s.

        ``lower <= rows @ alpha <= upper``; ``duration`` None: the velocity rows unbounded.
        """
        q = q0[self._joint_pos]
        start = self._sum * q + self._pos_const
        # widened to hold the start (as the sample rows are): a start on a limit, whose
        # rest-to-rest copy keeps the first piece there, is accepted
        lower = np.minimum(self._pos_lower, q) - start
        upper = np.maximum(self._pos_upper, q) - start
        if duration is None:
            reach = np.full(self.velocity_rows, np.inf)
        else:
            reach = np.maximum(self._vel_limit * duration - INSIDE, 0.0)
        return (
            np.concatenate([lower, -reach - self._vel_const]),
            np.concatenate([upper, reach - self._vel_const]),
        )


@dataclass(frozen=True)
class LimitsCheck:
    """The check of a movement's spline at its duration (:func:`path_check`).

    ``velocity_ok`` and ``position_ok`` whether it keeps the velocity and the position limits
    over the continuous path; :meth:`to_dict` its JSON keys.
    """

    duration_s: float
    peak_velocity: np.ndarray
    velocity_limit: np.ndarray
    margin_rad: float
    repaired: tuple[str, ...]
    joint_names: tuple[str, ...]
    shortest_s: float

    @property
    def ratio(self) -> np.ndarray:
        """Peak speed over its limit per joint (n,) (0 without a limit)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(
                np.isinf(self.velocity_limit), 0.0, self.peak_velocity / self.velocity_limit
            )

    @property
    def worst(self) -> int:
        """The joint nearest (or furthest past) its velocity limit."""
        return int(np.argmax(self.ratio))

    @property
    def velocity_ok(self) -> bool:
        """Whether every joint keeps its velocity limit (to round-off)."""
        over = self.peak_velocity - self.velocity_limit
        return bool(np.all(over <= VELOCITY_RTOL * np.maximum(1.0, self.velocity_limit)))

    @property
    def position_ok(self) -> bool:
        """Whether the spline keeps the position limits, between samples too."""
        return self.margin_rad >= -POSITION_ATOL

    def failure(self) -> str | None:
        """One line on the worst velocity broken (the joint, its speed, its limit), or None."""
        if self.velocity_ok:
            return None
        h = self.worst
        return (
            f"velocity of {self.joint_names[h]}: {self.peak_velocity[h]:.4g} rad/s > limit "
            f"{self.velocity_limit[h]:.4g} rad/s at {self.duration_s:g} s (the shortest duration "
            f"within the velocity limits: {self.shortest_s:.4g} s)"
        )

    def to_dict(self) -> dict[str, object]:
        """The answer's keys: the worst joint's speed, limit and ratio, the margins."""
        limited = np.isfinite(self.velocity_limit)
        h = self.worst
        none = not limited.any()
        return {
            "velocity_margin_rad_s": None
            if none
            else float(np.min(self.velocity_limit[limited] - self.peak_velocity[limited])),
            "velocity_worst_joint": None if none else self.joint_names[h],
            "velocity_peak_rad_s": None if none else float(self.peak_velocity[h]),
            "velocity_limit_rad_s": None if none else float(self.velocity_limit[h]),
            "velocity_ratio": None if none else float(self.ratio[h]),
            "velocity_shortest_duration_s": None if none else self.shortest_s,
            "path_limit_margin_rad": self.margin_rad,
            "path_repaired_joints": list(self.repaired),
        }


def path_check(arm: ArmModel, q: np.ndarray, duration: float) -> LimitsCheck:
    """The spline export runs through samples ``q`` (J, n) rad over ``duration`` s, checked.

    Its exact extrema (:meth:`JointPath.peaks`, on the path repaired as export repairs it):
    the peak speed of each joint (rad/s) against :attr:`ArmModel.velocity_limit`, the least
    margin (rad) to the position limits over the continuous path, the joints export's spline
    repairs, and the shortest duration (s) within the velocity limits.
    """
    t = np.linspace(0.0, duration, len(q))
    path = JointPath(t, q)
    peaks = path.peaks()
    if np.any(peaks["min"] < arm.lower - POSITION_ATOL) or np.any(
        peaks["max"] > arm.upper + POSITION_ATOL
    ):
        path = JointPath(t, q, arm.lower, arm.upper)  # what export runs: the spline repaired
        peaks = path.peaks()
    with np.errstate(invalid="ignore"):
        margin = np.minimum(peaks["min"] - arm.lower, arm.upper - peaks["max"])
    names = tuple(arm.joint_names)
    return LimitsCheck(
        duration_s=float(duration),
        peak_velocity=peaks["velocity"] / duration,
        velocity_limit=arm.velocity_limit,
        margin_rad=float(np.min(margin)),
        repaired=tuple(names[int(h)] for h in path.repaired),
        joint_names=names,
        shortest_s=float(
            np.max(shortest_durations(peaks["velocity"], arm.velocity_limit), initial=0.0)
        ),
    )
