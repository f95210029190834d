"""Recursive Newton-Euler kinematics and dynamics of a revolute chain in CasADi SX.

The chain is read from a ``pin.Model`` (joint placements, axes from each joint's motion
subspace, body inertias, gravity), so the symbolic expressions and pinocchio's numeric
algorithms describe the same arm. Spatial quantities follow pinocchio's (Featherstone's)
convention: a motion is (linear, angular) at the frame origin, expressed in the body frame.
May use: numpy, casadi, pinocchio, :mod:`primopt.errors`.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pinocchio as pin

from primopt.errors import ModelError

Vec = ca.SX


def _cross(a: Vec, b: Vec) -> Vec:
    return ca.cross(a, b)


def _rotation(axis: np.ndarray, angle: ca.SX) -> ca.SX:
    """Rotation matrix about a unit ``axis`` by ``angle`` (Rodrigues), shape (3, 3)."""
    k = ca.SX(
        np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    )
    return ca.SX.eye(3) + ca.sin(angle) * k + (1.0 - ca.cos(angle)) * (k @ k)


class SymbolicChain:
    """Symbolic kinematics and inverse dynamics of the revolute chain of ``model``.

    Parameters
    ----------
    model
        A pinocchio model whose joints are all 1-DOF revolute joints.
    tip_id
        Index of the tip (hand) frame in ``model.frames``.
    """

    def __init__(self, model: pin.Model, tip_id: int) -> None:
        self.n = model.nq
        self.parents = [int(p) for p in model.parents]
        self.placements = [
            (np.array(m.rotation), np.array(m.translation)) for m in model.jointPlacements
        ]
        self.axes = [np.zeros(3)]
        for j in range(1, model.njoints):
            jmodel = model.joints[j]
            jdata = jmodel.createData()
            jmodel.calc(jdata, np.zeros(jmodel.nq))
            s = np.array(jdata.S).reshape(6)
            if np.linalg.norm(s[:3]) > 1e-12 or abs(np.linalg.norm(s[3:]) - 1.0) > 1e-9:
                raise ModelError(f"joint {model.names[j]!r} is not revolute (motion subspace {s})")
            self.axes.append(s[3:])
        self.inertias = [
            (float(i.mass), np.array(i.lever), np.array(i.inertia)) for i in model.inertias
        ]
        self.gravity = np.array(model.gravity.linear)
        frame = model.frames[tip_id]
        self.tip_joint = int(frame.parentJoint)
        self.tip_placement = (
            np.array(frame.placement.rotation),
            np.array(frame.placement.translation),
        )

    def _joint_transforms(self, q: ca.SX) -> list[tuple[ca.SX, ca.SX]]:
        """Per joint j: (R, p) of joint frame j in its parent's frame, for angles ``q``."""
        out: list[tuple[ca.SX, ca.SX]] = [(ca.SX.eye(3), ca.SX.zeros(3))]
        for j in range(1, len(self.parents)):
            rot, trans = self.placements[j]
            out.append((ca.SX(rot) @ _rotation(self.axes[j], q[j - 1]), ca.SX(trans)))
        return out

    def world_poses(self, q: ca.SX) -> list[tuple[ca.SX, ca.SX]]:
        """Per joint j (0: the universe): rotation (3, 3) and position (3,) m in the world."""
        local = self._joint_transforms(q)
        world: list[tuple[ca.SX, ca.SX]] = [local[0]]
        for j in range(1, len(self.parents)):
            rp, pp = world[self.parents[j]]
            rj, pj = local[j]
            world.append((rp @ rj, pp + rp @ pj))
        return world

    def centre_of_mass(self, q: ca.SX) -> ca.SX:
        """The centre of mass (3,) m in the world of every body, the universe's included.

        The universe's body holds what is fixed to the world (in a reduced model, the links
        of the locked joints next to it), which pinocchio's ``centerOfMass`` leaves out.
        """
        moments, total = ca.SX.zeros(3), 0.0
        for (rot, pos), (mass, lever, _) in zip(self.world_poses(q), self.inertias, strict=True):
            moments += mass * (pos + rot @ ca.SX(lever))
            total += mass
        return moments / total

    def tip_pose(self, q: ca.SX) -> tuple[ca.SX, ca.SX]:
        """Tip frame rotation (3, 3) and position (3,) m in the world (base) frame."""
        rj, pj = self.world_poses(q)[self.tip_joint]
        return rj @ ca.SX(self.tip_placement[0]), pj + rj @ ca.SX(self.tip_placement[1])

    def tip_position(self, q: ca.SX) -> ca.SX:
        """Tip frame position in the world (base) frame, shape (3,), m."""
        return self.tip_pose(q)[1]

    def _body_forces(
        self, q: ca.SX, qd: ca.SX, qdd: ca.SX, gravity: np.ndarray
    ) -> tuple[list[tuple[ca.SX, ca.SX]], list[tuple[ca.SX, ca.SX]]]:
        """RNEA's forward pass: per joint, its transform and the force that moves its body.

        Per joint j (0: the universe) its transform in its parent's frame, and the spatial
        force (linear N, angular N*m, in body j's frame) that moves body j alone,
        ``I a + v x* I v`` with the base accelerating by ``-gravity`` (m/s^2) (the universe's
        own body left at zero).
        """
        nb = len(self.parents)
        local = self._joint_transforms(q)
        vel: list[tuple[ca.SX, ca.SX]] = [(ca.SX.zeros(3), ca.SX.zeros(3))]
        acc: list[tuple[ca.SX, ca.SX]] = [(ca.SX(-gravity), ca.SX.zeros(3))]
        force: list[tuple[ca.SX, ca.SX]] = [(ca.SX.zeros(3), ca.SX.zeros(3))]
        for j in range(1, nb):
            rot, trans = local[j]
            rt = rot.T
            s = ca.SX(self.axes[j])
            vp, wp = vel[self.parents[j]]
            ap, alp = acc[self.parents[j]]
            w = rt @ wp + s * qd[j - 1]
            v = rt @ (vp + _cross(wp, trans))
            # spatial acceleration: X a_parent + S qdd + v x (S qd)
            sqd = s * qd[j - 1]
            al = rt @ alp + s * qdd[j - 1] + _cross(w, sqd)
            a = rt @ (ap + _cross(alp, trans)) + _cross(v, sqd)
            vel.append((v, w))
            acc.append((a, al))
            mass, com, inertia = self.inertias[j]
            c = ca.SX(com)
            # momentum h = I v and its derivative f = I a + v x* (I v)
            p_lin = mass * (v + _cross(w, c))
            p_ang = ca.SX(inertia) @ w + _cross(c, p_lin)
            f_lin = mass * (a + _cross(al, c))
            f_ang = ca.SX(inertia) @ al + _cross(c, f_lin)
            f_lin = f_lin + _cross(w, p_lin)
            f_ang = f_ang + _cross(w, p_ang) + _cross(v, p_lin)
            force.append((f_lin, f_ang))
        return local, force

    def rnea(self, q: ca.SX, qd: ca.SX, qdd: ca.SX, *, gravity: bool = True) -> ca.SX:
        """Joint torques ``M(q) qdd + C(q, qd) qd + g(q)``, shape (n,), N*m.

        ``gravity=False`` drops the gravity term whatever the model says.
        """
        nb = len(self.parents)
        g = self.gravity if gravity else np.zeros(3)
        local, force = self._body_forces(q, qd, qdd, g)
        tau = [ca.SX(0)] * (nb - 1)
        for j in range(nb - 1, 0, -1):
            f_lin, f_ang = force[j]
            tau[j - 1] = ca.dot(ca.SX(self.axes[j]), f_ang)
            p = self.parents[j]
            if p > 0:
                rot, trans = local[j]
                fl = rot @ f_lin
                fa = rot @ f_ang + _cross(trans, fl)
                force[p] = (force[p][0] + fl, force[p][1] + fa)
        return ca.vertcat(*tau)

    def base_wrench(
        self, q: ca.SX, qd: ca.SX, qdd: ca.SX, gravity: np.ndarray
    ) -> tuple[ca.SX, ca.SX]:
        """The wrench the fixed base exerts on the whole chain, under ``gravity`` (3,) m/s^2.

        Force (3,) N and moment (3,) N*m about the world origin, in the world frame.

        The total rate of change of every body's momentum minus its weight, the universe's
        body (what is fixed to the world) included: for a robot whose base is held by its
        feet, the ground's wrench on the feet.
        """
        mass0, lever0, _ = self.inertias[0]
        total_f = -mass0 * ca.SX(gravity)
        total_n = _cross(ca.SX(lever0), total_f)
        _, force = self._body_forces(q, qd, qdd, np.asarray(gravity, dtype=float))
        for (rot, pos), (f_lin, f_ang) in zip(self.world_poses(q)[1:], force[1:], strict=True):
            fl = rot @ f_lin
            total_f += fl
            total_n += rot @ f_ang + _cross(pos, fl)
        return total_f, total_n
