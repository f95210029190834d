"""The workspace of an arm: where its shoulder is, how far it reaches, its axes, its rest.

:func:`measure_workspace` measures an arm in its base frame: the shoulder (the origin of the first
actuated joint), the reach radius R (the largest shoulder-to-hand distance over postures drawn
inside the limits), up (the URDF world's +z, against gravity, in the base frame, or given),
forward (the base frame's x made orthogonal to up, or given), left, the arm's side and whether
it is mounted (no movable joint above its base and a first joint turning about up: a Panda, a
UR5 on a table). :func:`automatic_rest_posture` is the rest posture of an arm that has none:
the inverse-kinematics posture nearest to mid-range (0 for continuous joints) that puts the
hand at 0.60 R forward, 0.67 R below the shoulder and 0.08 R toward the arm's side (a mounted
arm: at least 0.15 R above its base plane), kept 0.25 rad (at most 40 % of the range) inside
every limit. HRP-2's numbers: R = 0.60 m, its registry rest posture's hand at (0.60, -0.08,
-0.67) R.

The arm is taken as it is (an :class:`~primopt.arm.ArmModel`), never imported, so that
``primopt.arm`` can ask for its automatic rest posture without an import cycle.
May use: numpy, :mod:`primopt.ik`, :mod:`primopt.movement`, :mod:`primopt.errors`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from primopt.errors import InputError, ModelError
from primopt.ik import reachable
from primopt.movement import as_vector

#: An :class:`primopt.arm.ArmModel` (taken as it is, not imported: no import cycle).
Arm = Any

#: Postures drawn to measure the reach radius.
REACH_SAMPLES = 4000


@dataclass(frozen=True)
class Workspace:
    """Where an arm is and how far it reaches, in its base frame.

    Parameters
    ----------
    shoulder
        Origin of the first actuated joint, shape (3,), m.
    reach
        Largest shoulder-to-hand distance R, m.
    forward, up, left
        Orthonormal axes, shape (3,) each.
    side
        -1 right arm, +1 left arm, 0 centred.
    mounted
        Whether targets must stay above the base plane (a fixed-base arm).
    """

    shoulder: np.ndarray
    reach: float
    forward: np.ndarray
    up: np.ndarray
    left: np.ndarray
    side: float
    mounted: bool

    def point(self, forward: float, up: float, side: float) -> np.ndarray:
        """The point at these offsets from the shoulder (units of R), m."""
        r = self.reach
        return self.shoulder + r * (forward * self.forward + up * self.up + side * self.left)

    def lift(self, points: np.ndarray) -> np.ndarray:
        """``points`` (P, 3) raised so that the lowest is 0.15 R above a mounted arm's base."""
        if not self.mounted:
            return points
        low = float(np.min(points @ self.up))
        return points + max(0.0, 0.15 * self.reach - low) * self.up


def _unit(name: str, v: object) -> np.ndarray:
    v = as_vector(name, v, 3)
    norm = float(np.linalg.norm(v))
    if norm < 1e-9:
        raise InputError(name, v.tolist(), "a non-zero direction X,Y,Z")
    return v / norm


def measure_workspace(
    arm: Arm, *, forward: object | None = None, up: object | None = None
) -> Workspace:
    """Measure ``arm`` (see the module docstring); ``forward``/``up`` override the axes."""
    model = arm.model
    shoulder = np.array(model.jointPlacements[1].translation)
    rng = np.random.default_rng(0)
    lo = np.where(np.isfinite(arm.lower), arm.lower, -np.pi)
    hi = np.where(np.isfinite(arm.upper), arm.upper, np.pi)
    q = np.vstack([np.zeros(arm.n), rng.uniform(lo, hi, (REACH_SAMPLES, arm.n))])
    q = np.clip(q, lo, hi)
    reach = float(np.max(np.linalg.norm(arm.hand(q) - shoulder, axis=1)))
    if reach < 1e-3:
        raise ModelError(f"arm {arm.name}: the hand does not move away from the shoulder")
    # gravity is the URDF world's -z: up is the world's +z in the base frame
    up_v = arm.base_rotation[:, 2].copy() if up is None else _unit("up", up)
    fwd = np.array([1.0, 0.0, 0.0]) if forward is None else _unit("forward", forward)
    fwd = fwd - (fwd @ up_v) * up_v
    if np.linalg.norm(fwd) < 1e-6:
        raise InputError("forward", None if forward is None else list(forward), "not along up")
    fwd /= np.linalg.norm(fwd)
    left = np.cross(up_v, fwd)
    lateral = float(shoulder @ left)
    side = 0.0 if abs(lateral) <= 0.05 * reach else float(np.sign(lateral))
    axis = np.array(model.jointPlacements[1].rotation) @ arm.symbolic.axes[1]
    mounted = arm.fixed_base and abs(float(axis @ up_v)) > 0.9
    return Workspace(shoulder, reach, fwd, up_v, left, side, mounted)


def automatic_rest_posture(arm: Arm) -> np.ndarray:
    """The automatic rest posture of ``arm`` (rule in the module docstring), rad."""
    geo = measure_workspace(arm)
    target = geo.lift(geo.point(0.60, -0.67, 0.08 * geo.side)[None, :])[0]
    lo = np.where(np.isfinite(arm.lower), arm.lower, 0.0)
    hi = np.where(np.isfinite(arm.upper), arm.upper, 0.0)
    mid = 0.5 * (lo + hi)
    finite = np.isfinite(arm.lower) & np.isfinite(arm.upper)
    span = np.min((arm.upper - arm.lower)[finite]) if np.any(finite) else np.inf
    margin = float(min(0.25, 0.4 * span))
    return np.array(reachable(arm.model, arm.tip_id, target, mid[None, :], margin).q)
