"""An asked hand pose at the end of a movement: the orientation, its terminal rows, its checks.

A reach to grasp asks the tip frame, at the end of the movement, for an orientation in the
base frame besides the position: the whole rotation (a quaternion w, x, y, z) or only the
direction of the tip frame's z axis (an approach direction, e.g. a top grasp: the rotation
about that axis stays free). :class:`HandOrientation` holds what is asked and its tolerance;
:func:`residual_expr` states it as terminal equations c_o(q_J) = 0 on the end posture (3 rows
for a rotation, 2 for an approach), written once in CasADi for every solver that imposes it
(the reach's, :mod:`primopt.reach.orientation`, and the energy-optimal movement's,
:mod:`primopt.synthesis.ocp`):

- a rotation R_t: with E = R_t' R(q_J), ``c_o = 2 vee(E - E') / (1 + tr E)``, twice the
  Rodrigues (Gibbs) vector ``tan(theta / 2) u`` (theta, u the angle and axis of E): theta u to
  first order, zero only at theta = 0 (no antipodal root, unlike sin(theta) u) and smooth up
  to theta = pi;
- an approach d (unit): with e1, e2 across d and z the tip's z axis,
  ``c_o = 2 (e1'z, e2'z) / (1 + d'z)``, the stereographic projection of z from -d, again
  ``2 tan(theta / 2)`` long (theta the angle from z to d), zero only at z = d.

The solvers impose the rows exactly; the tolerance is what an ``ok`` answer allows (checked
on the answer by pinocchio's forward kinematics, :func:`orientation_error`, not by the
solvers' own expressions) and what the inverse-kinematics pre-check allows
(:func:`require_pose`, :func:`primopt.ik.reachable_pose`), which refuses at once a pose the
arm cannot take inside its joint limits.

May use: casadi, numpy, pinocchio, :mod:`primopt.arm`, :mod:`primopt.ik`,
:mod:`primopt.movement`, :mod:`primopt.errors`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np
import pinocchio as pin

from primopt.arm import ArmModel
from primopt.errors import InputError
from primopt.ik import across, reachable_pose
from primopt.movement import as_vector

#: The tolerance of an asked orientation when none is given, deg.
ORIENTATION_TOLERANCE_DEG = 0.5
#: The kinds of asked orientation: the whole rotation, or the z axis's direction only.
KINDS = ("orientation", "approach")
#: Number of terminal rows of each kind.
ROWS = {"orientation": 3, "approach": 2}
#: Largest gap of a given quaternion's norm from 1 (it is then normalised).
QUATERNION_NORM_TOL = 1e-3
#: Position tolerance of the pre-check's inverse kinematics, m (that of the position check).
PRECHECK_TOL_M = 1e-3
#: Random initial postures of the pre-check (after the rest and mid-range postures).
PRECHECK_SEEDS = 30


def quaternion_matrix(quaternion: np.ndarray) -> np.ndarray:
    """The rotation (3, 3) of a unit quaternion (w, x, y, z)."""
    w, x, y, z = quaternion
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_quaternion(rotation: np.ndarray) -> np.ndarray:
    """The unit quaternion (w, x, y, z) of a rotation (3, 3), by pinocchio (w >= 0)."""
    x, y, z, w = pin.Quaternion(np.asarray(rotation, dtype=float)).coeffs()
    quat = np.array([w, x, y, z])
    return -quat if w < 0 else quat


@dataclass(frozen=True, eq=False)
class HandOrientation:
    """An asked end orientation of the tip frame, in the base frame.

    Parameters
    ----------
    quaternion
        The whole orientation, (w, x, y, z), of norm 1 within :data:`QUATERNION_NORM_TOL`
        (normalised); or None.
    approach
        Only the direction of the tip frame's z axis, (3,), non-zero (normalised); or None.
        Exactly one of ``quaternion`` and ``approach``.
    tolerance_rad
        The largest angle (rad) between the asked and the reached orientation (the rotation
        angle; for an approach the angle between the z axis and the direction) of an ``ok``
        answer, and of the pre-check; at most pi / 2.
    name
        What the user called it, for messages (``--orientation``, ``--tasks[3].approach``).
    """

    quaternion: np.ndarray | None = None
    approach: np.ndarray | None = None
    tolerance_rad: float = math.radians(ORIENTATION_TOLERANCE_DEG)
    name: str = "orientation"

    def __post_init__(self) -> None:
        if (self.quaternion is None) == (self.approach is None):
            raise InputError(
                f"{self.name}", None, "exactly one of an orientation (quaternion) and an approach"
            )
        if self.quaternion is not None:
            quat = as_vector(f"{self.name}", self.quaternion, 4)
            if abs(np.linalg.norm(quat) - 1.0) > QUATERNION_NORM_TOL:
                raise InputError(
                    f"{self.name}", quat.tolist(), "a unit quaternion QW,QX,QY,QZ (norm 1)"
                )
            object.__setattr__(self, "quaternion", _frozen(quat / np.linalg.norm(quat)))
        else:
            axis = as_vector(f"{self.name}", self.approach, 3)
            if not np.linalg.norm(axis) > 1e-9:
                raise InputError(f"{self.name}", axis.tolist(), "a non-zero direction X,Y,Z")
            object.__setattr__(self, "approach", _frozen(axis / np.linalg.norm(axis)))
        tol = self.tolerance_rad
        if not (isinstance(tol, int | float) and np.isfinite(tol) and 0 < tol <= math.pi / 2):
            raise InputError(
                f"{self.name} tolerance", tol, "an angle in (0, 90] deg (in rad: (0, pi/2])"
            )
        object.__setattr__(self, "tolerance_rad", float(tol))

    @property
    def kind(self) -> str:
        """``orientation`` (the whole rotation) or ``approach`` (the z axis only)."""
        return "orientation" if self.quaternion is not None else "approach"

    @property
    def target_name(self) -> str:
        """The name of the target that goes with it, for messages (``--tasks[3].target``)."""
        if "." in self.name:
            return self.name.rsplit(".", 1)[0] + ".target"
        return "--target" if self.name.startswith("--") else "target"

    @property
    def rows(self) -> int:
        """The number of terminal equations: 3 for a rotation, 2 for an approach."""
        return ROWS[self.kind]

    @cached_property
    def rotation(self) -> np.ndarray | None:
        """The asked rotation (3, 3) (None for an approach)."""
        return None if self.quaternion is None else quaternion_matrix(self.quaternion)

    @cached_property
    def parameters(self) -> np.ndarray:
        """The rows' parameters (9,): R_t column-major, or (e1, e2, d) for an approach."""
        if self.quaternion is not None:
            frame = self.rotation
        else:
            frame = np.column_stack([*across(self.approach), self.approach])
        return np.ascontiguousarray(frame.reshape(-1, order="F"))

    def error(self, rotation: np.ndarray) -> float:
        """The angle (rad) between the asked orientation and the tip's ``rotation`` (3, 3)."""
        if self.quaternion is not None:
            return float(np.linalg.norm(pin.log3(self.rotation.T @ rotation)))
        z = rotation[:, 2]
        return float(np.arctan2(np.linalg.norm(np.cross(z, self.approach)), z @ self.approach))

    def to_dict(self) -> dict[str, object]:
        """Plain data: what was asked (``orientation`` or ``approach``) and its tolerance."""
        asked = self.quaternion if self.quaternion is not None else self.approach
        return {self.kind: asked.tolist(), "orientation_tolerance_rad": self.tolerance_rad}


def asked_orientation(
    quaternion: object = None,
    approach: object = None,
    tolerance_deg: object = ORIENTATION_TOLERANCE_DEG,
    name: str = "--orientation",
    tolerance_name: str = "--orientation-tolerance",
) -> HandOrientation | None:
    """The asked orientation of a query's values (None when neither is given).

    ``quaternion`` (w, x, y, z) or ``approach`` (x, y, z) as the user gave them (a list, say),
    ``tolerance_deg`` in (0, 90] deg; ``name`` and ``tolerance_name`` the options or keys that
    gave them, for messages.
    """
    if quaternion is None and approach is None:
        return None
    if quaternion is not None and approach is not None:
        raise InputError(name, "both an orientation and an approach", "one of them")
    if not (
        isinstance(tolerance_deg, int | float)
        and not isinstance(tolerance_deg, bool)
        and np.isfinite(tolerance_deg)
        and 0 < tolerance_deg <= 90
    ):
        raise InputError(tolerance_name, tolerance_deg, "an angle in (0, 90] deg")
    return HandOrientation(quaternion, approach, math.radians(tolerance_deg), name)


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def orientation_error(arm: ArmModel, q_end: np.ndarray, asked: HandOrientation) -> float:
    """The angle (rad) of the asked orientation from the tip's at ``q_end`` (n,) rad.

    By pinocchio's forward kinematics of the arm model (not the solvers' CasADi chain).
    """
    return asked.error(arm.tip_rotation(q_end))


def residual_expr(kind: str, rotation, frame):
    """The terminal rows c_o (3 or 2) of the tip's ``rotation`` (3, 3), CasADi SX or MX.

    ``frame`` (3, 3) the parameters (:attr:`HandOrientation.parameters` reshaped column-major):
    R_t, or (e1, e2, d) as columns for an approach.
    """
    if kind == "orientation":
        e = frame.T @ rotation
        skew = ca.vertcat(e[2, 1] - e[1, 2], e[0, 2] - e[2, 0], e[1, 0] - e[0, 1])
        return 2.0 * skew / (1.0 + ca.trace(e))
    z = rotation[:, 2]
    e1, e2, d = frame[:, 0], frame[:, 1], frame[:, 2]
    return 2.0 * ca.vertcat(ca.dot(e1, z), ca.dot(e2, z)) / (1.0 + ca.dot(d, z))


def precheck_seeds(arm: ArmModel, count: int = PRECHECK_SEEDS) -> np.ndarray:
    """Initial postures (S, n) rad of the pre-check: rest, mid-range, deterministic draws."""
    rng = np.random.default_rng(1)
    lo = np.where(np.isfinite(arm.lower), arm.lower, -np.pi)
    hi = np.where(np.isfinite(arm.upper), arm.upper, np.pi)
    seeds = np.vstack([arm.rest_posture, 0.5 * (lo + hi), rng.uniform(lo, hi, (count, arm.n))])
    return np.clip(seeds, lo, hi)


def reach_bound(arm: ArmModel) -> tuple[np.ndarray, float]:
    """A ball (centre (3,) m, radius m) that holds the tip at every posture of the arm.

    The first joint's origin (fixed in the base frame) and the sum of the chain's segment
    lengths from it to the tip frame: the triangle inequality along the chain.
    """
    model = arm.model
    centre = np.array(model.jointPlacements[1].translation)
    joint = model.frames[arm.tip_id].parentJoint
    length = float(np.linalg.norm(model.frames[arm.tip_id].placement.translation))
    while joint > 1:
        length += float(np.linalg.norm(model.jointPlacements[joint].translation))
        joint = model.parents[joint]
    return centre, length


def require_pose(
    arm: ArmModel,
    target: np.ndarray,
    asked: HandOrientation,
    what: str = "--target",
    first: np.ndarray | None = None,
) -> np.ndarray:
    """The pre-check of a hand pose: a posture (n,) rad that takes it, or an InputError.

    A target beyond the chain's length (:func:`reach_bound`) is refused at once; else inverse
    kinematics of the position (to :data:`PRECHECK_TOL_M`) and the orientation (to
    its tolerance) inside the joint limits, from ``first`` (n,) or (S, n) rad when given
    (postures likely near one that takes it: the reach's guess of its end posture, its start
    posture), then from the :func:`precheck_seeds` (:func:`primopt.ik.reachable_pose`).

    Raises
    ------
    InputError
        Naming ``what``, the pose and how near the closest posture found came.
    """
    kw = {"rotation": asked.rotation} if asked.kind == "orientation" else {"axis": asked.approach}
    centre, radius = reach_bound(arm)
    beyond = float(np.linalg.norm(np.asarray(target, dtype=float) - centre)) - radius
    if beyond > PRECHECK_TOL_M:  # no posture at all comes nearer: no inverse kinematics
        raise InputError(
            f"{what} with {asked.name}",
            np.round(target, 4).tolist(),
            f"a hand position the arm {arm.name} can reach (base frame {arm.base_frame}: "
            f"{beyond * 1e3:.0f} mm beyond the {radius:.3f} m of its chain)",
        )
    seeds = precheck_seeds(arm)  # the solves clip a first posture into the limits
    best = reachable_pose(
        arm.model,
        arm.tip_id,
        target,
        seeds if first is None else np.vstack([first, seeds]),
        tol=PRECHECK_TOL_M,
        angle_tol=asked.tolerance_rad,
        **kw,
    )
    if best.converged:
        return np.array(best.q)
    asked_value = (asked.quaternion if asked.kind == "orientation" else asked.approach).tolist()
    raise InputError(
        f"{what} with {asked.name}",
        f"{np.round(target, 4).tolist()} {asked.kind} {np.round(asked_value, 4).tolist()}",
        f"a hand pose the arm {arm.name} takes inside its joint limits (base frame "
        f"{arm.base_frame}; closest found {best.error_m * 1e3:.1f} mm and "
        f"{math.degrees(best.angle_error_rad):.1f} deg away)",
    )
