"""The balance check of a movement, by pinocchio on the full model: CoM and ZMP margins.

Independent of the rows the solvers impose (:mod:`primopt.balance.rows`, CasADi on the
reduced model): the URDF is loaded again whole, its root link (the pelvis) on a free-flyer
joint held at the origin, every joint at the arm's locked values or the movement's angles.

- The centre of mass: pinocchio's ``centerOfMass`` of that model, every link counted.
- The zero-moment point: the pelvis does not move (the feet are fixed, the legs locked), so
  the ground's wrench on the feet is the free-flyer's generalised force of pinocchio's
  ``rnea`` (gravity along the world's -z); the ZMP is the point of the ground about which
  its moment has no component along the ground, ``p = (-n_2, n_1) / f_3`` in the ground
  frame (n the moment about the ground origin): the multibody ZMP, angular momentum included.

The ZMP is judged on the movement as the robot executes it: the quintic spline export times
(:class:`primopt.jointpath.JointPath`, the arm's position limits kept as export keeps them),
its velocities and accelerations analytic, on its dense phase grid (every sample and
:data:`primopt.jointpath.DENSE_PER_INTERVAL` points between consecutive ones), so that an
``ok`` here is the ZMP the export's trajectory has. The CoM is judged at the samples (the
margin the solvers' rows impose there).

Each margin is the smallest of the distances inside the support polygon's nearest edge
(:meth:`primopt.balance.support.SupportPolygon.margin`).

May use: numpy, pinocchio, :mod:`primopt.arm`, :mod:`primopt.balance.support`,
:mod:`primopt.jointpath`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from primopt.arm import ArmModel, frame_id
from primopt.balance.support import SupportPolygon
from primopt.jointpath import JointPath

#: Round-off allowed on the asked CoM margin of an ``ok`` movement, m.
MARGIN_TOL_M = 1e-6


@dataclass(frozen=True)
class BalanceReport:
    """A movement's balance: the smallest CoM and ZMP margins, m, and the asked margin, m."""

    com_margin_m: float
    zmp_margin_m: float
    asked_margin_m: float

    @property
    def ok(self) -> bool:
        """Whether the CoM kept the asked margin and the ZMP stayed inside the polygon."""
        return self.com_margin_m >= self.asked_margin_m - MARGIN_TOL_M and self.zmp_margin_m >= 0.0

    def to_dict(self) -> dict[str, float]:
        """``com_margin_m``, ``zmp_margin_m`` and ``balance_margin_m`` (the asked one)."""
        return {
            "com_margin_m": self.com_margin_m,
            "zmp_margin_m": self.zmp_margin_m,
            "balance_margin_m": self.asked_margin_m,
        }


class FullRobot:
    """The arm's whole URDF on a free-flyer root held at the origin (pinocchio, numeric).

    Parameters
    ----------
    arm
        The arm: its URDF, its joints and the values of its locked joints.
    """

    def __init__(self, arm: ArmModel) -> None:
        self.arm = arm
        self.model = pin.buildModelFromXML(arm.spec.urdf, pin.JointModelFreeFlyer())
        self.data = self.model.createData()
        self._base = frame_id(self.model, arm.base_frame)
        self._q = pin.neutral(self.model)
        for name, value in arm.locked.items():
            self._set(self._q, self._joint(name), value)
        self._arm_joints = [self._joint(name) for name in arm.joint_names]
        self._arm_v = np.array([joint.idx_v for joint in self._arm_joints], dtype=int)

    def _joint(self, name: str) -> pin.JointModel:
        """The full model's joint ``name``."""
        return self.model.joints[self.model.getJointId(name)]

    @staticmethod
    def _set(q: np.ndarray, joint: pin.JointModel, value: float) -> None:
        if joint.nq == 2:  # a continuous joint: (cos, sin)
            q[joint.idx_q : joint.idx_q + 2] = np.cos(value), np.sin(value)
        else:
            q[joint.idx_q] = value

    def configuration(self, q: np.ndarray) -> np.ndarray:
        """The full model's configuration at the arm's posture ``q`` (n,) rad."""
        full = self._q.copy()
        for joint, value in zip(self._arm_joints, q, strict=True):
            self._set(full, joint, float(value))
        return full

    def _tangent(self, qd: np.ndarray) -> np.ndarray:
        """The full model's velocity (or acceleration) of the arm's joints' ``qd`` (n,)."""
        out = np.zeros(self.model.nv)
        out[self._arm_v] = qd
        return out

    def base_placement(self, q_full: np.ndarray) -> pin.SE3:
        """The arm's base frame in the world at the full model's configuration ``q_full``."""
        pin.framesForwardKinematics(self.model, self.data, q_full)
        return self.data.oMf[self._base]

    def centre_of_mass(self, q: np.ndarray) -> np.ndarray:
        """The robot's centre of mass (3,) m in the base frame at the arm's posture ``q``."""
        q_full = self.configuration(q)
        com = pin.centerOfMass(self.model, self.data, q_full)
        return self.base_placement(q_full).actInv(np.asarray(com))

    def ground_wrench(
        self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The feet's wrench from the ground: force (3,) N, moment (3,) N*m about the base origin.

        In the base frame, for the arm's joints at ``q``, ``qd``, ``qdd`` (n,) (rad, /s, /s^2).
        """
        q_full = self.configuration(q)
        tau = pin.rnea(self.model, self.data, q_full, self._tangent(qd), self._tangent(qdd))
        base = self.base_placement(q_full)
        wrench = base.actInv(pin.Force(np.asarray(tau[:6])))  # free-flyer's frame = the world
        return np.array(wrench.linear), np.array(wrench.angular)


def zmp(support: SupportPolygon, force: np.ndarray, moment: np.ndarray) -> np.ndarray:
    """The zero-moment point (2,) m in the ground frame of a ground wrench in the base frame.

    ``force`` (3,) N and ``moment`` (3,) N*m about the base origin
    (:meth:`FullRobot.ground_wrench`).
    """
    about_origin = moment - np.cross(support.origin, force)
    f, n = support.axes.T @ force, support.axes.T @ about_origin
    return np.array([-n[1], n[0]]) / f[2]


def com_margin(robot: FullRobot, support: SupportPolygon, q: np.ndarray) -> float:
    """The smallest margin (m) of the CoM projection over the postures ``q`` (J, n) rad."""
    com = np.array([robot.centre_of_mass(qj) for qj in np.atleast_2d(q)])
    return float(support.margin(support.ground(com)[:, :2]).min())


def zmp_path(
    robot: FullRobot, support: SupportPolygon, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray
) -> np.ndarray:
    """The ZMP (P, 2) m in the ground frame of the joints at ``q``, ``qd``, ``qdd`` (P, n).

    Angles, velocities and accelerations in rad, rad/s, rad/s^2 (the pelvis still).
    """
    samples = zip(np.atleast_2d(q), np.atleast_2d(qd), np.atleast_2d(qdd), strict=True)
    return np.array([zmp(support, *robot.ground_wrench(*s)) for s in samples])


def executed_path(arm: ArmModel, t: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, ...]:
    """The movement ``q`` (J, n) rad at times ``t`` (J,) s as export executes it.

    Its quintic spline (:class:`primopt.jointpath.JointPath` with the arm's position limits)
    on the dense phase grid, at the samples' duration. Returns the times (P,) s and q, qd,
    qdd (P, n) rad, rad/s, rad/s^2 there.
    """
    path = JointPath(t, q, arm.lower, arm.upper)
    duration = path.source_duration
    s, q_s, dq_ds, d2q_ds2 = path.dense()
    return t[0] + s * duration, q_s, dq_ds / duration, d2q_ds2 / duration**2


def balance_report(
    robot: FullRobot,
    support: SupportPolygon,
    t: np.ndarray,
    q: np.ndarray,
    margin: float,
) -> BalanceReport:
    """The balance of the movement ``q`` (J, n) rad at times ``t`` (J,) s, asked ``margin`` m.

    The CoM at the samples; the ZMP along the executed spline (:func:`executed_path`).
    """
    t, q = np.asarray(t, dtype=float), np.asarray(q, dtype=float)
    _, *executed = executed_path(robot.arm, t, q)
    lowest = float(support.margin(zmp_path(robot, support, *executed)).min())
    return BalanceReport(com_margin(robot, support, q), lowest, float(margin))
