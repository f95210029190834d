"""Compiled kinematics of the arm's capsules: their ends and Jacobians at many postures at once.

The clearance rows take the capsules' ends at every point of a path, and the Jacobians of
witness points on them; pinocchio's forward kinematics is one Python call per posture.
:class:`CapsuleKinematics` states the ends of the moving capsules (the joint poses of
:class:`primopt.dynamics.SymbolicChain`, the same chain as pinocchio's) and their Jacobian
wrt q as CasADi functions of one posture, mapped over a batch of postures and compiled once
(:class:`primopt.reach.kinematics.Compiled`); any number of postures runs as batches. The
locked links' capsules do not move: their ends are those of :meth:`ArmBodies.path_ends`.

A point p on capsule c's axis, ``p = (1 - t) a + t b``, moves as ``(1 - t) J_a + t J_b``
(the capsule is rigid on its joint: a point's Jacobian is affine in the point), which is how
:meth:`CapsuleKinematics.point_jacobians` gives the rows' witness points' Jacobians.

May use: casadi, numpy, :mod:`primopt.reach.kinematics`, :mod:`primopt.scene`.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from primopt.reach.kinematics import Compiled
from primopt.scene.bodies import ArmBodies
from primopt.scene.symbolic import capsule_ends

#: Postures per compiled call.
BATCH = 64
#: gcc flags of the compiled capsule kinematics.
_CFLAGS = ("-O2",)


class CapsuleKinematics:
    """The capsules' ends (P, C, 2, 3) m and their Jacobians wrt q at postures (P, n) rad.

    Parameters
    ----------
    bodies
        The arm's capsules.
    batch
        Postures per compiled call (a path of more runs as several).
    """

    def __init__(self, bodies: ArmBodies, batch: int = BATCH) -> None:
        arm = bodies.arm
        n, self.batch, self.bodies = arm.n, batch, bodies
        self.moving = bodies.moving
        q = ca.SX.sym("q", n)
        placed = capsule_ends(bodies, q)
        ends = ca.densify(ca.vertcat(*(e for c in self.moving for e in placed[c])))  # (6 C_m,)
        jac = ca.densify(ca.vec(ca.jacobian(ends, q)))  # column-major (6 C_m, n)
        functions = [
            ca.Function(name, [q], [out]).map(f"primopt_capsule_{name}", "serial", batch, [], [])
            for name, out in (("ends", ends), ("jacobians", jac))
        ]
        self._input = np.zeros((batch, n))
        outputs = [[np.zeros((batch, int(f.size1_out(0))))] for f in functions]
        self._code = Compiled(
            "capsule_points", functions, [[self._input]] * 2, outputs, _CFLAGS, "capsule kinematics"
        )
        self._fixed = bodies.path_ends(arm.rest_posture[None, :])[0]  # the locked ones' ends

    @property
    def compiled(self) -> bool:
        """Whether the capsules run as compiled code (else through CasADi)."""
        return self._code.compiled

    def _batched(self, i: int, path: np.ndarray) -> np.ndarray:
        """Function i at every posture of ``path`` (P, n), batch by batch: (P, outputs)."""
        path = np.asarray(path, dtype=float)
        out = np.empty((len(path), self._code.outputs[i][0].shape[1]))
        for start in range(0, len(path), self.batch):
            chunk = path[start : start + self.batch]
            self._input[: len(chunk)] = chunk
            self._input[len(chunk) :] = chunk[-1]
            out[start : start + len(chunk)] = self._code.call(i)[0][: len(chunk)]
        return out

    def path_ends(self, path: np.ndarray) -> np.ndarray:
        """The capsules' ends (P, C, 2, 3) m along postures ``path`` (P, n) rad."""
        out = np.empty((len(path), len(self.bodies.capsules), 2, 3))
        out[:, self.moving] = self._batched(0, path).reshape(len(path), len(self.moving), 2, 3)
        out[:, self.bodies.fixed] = self._fixed[self.bodies.fixed]
        return out

    def end_jacobians(self, path: np.ndarray) -> np.ndarray:
        """The ends' Jacobians (P, C, 2, 3, n) m/rad along ``path`` (P, n) rad (0: locked)."""
        n = self.bodies.arm.n
        raw = self._batched(1, path).reshape(len(path), n, -1, 2, 3)  # column-major: q last
        out = np.zeros((len(path), len(self.bodies.capsules), 2, 3, n))
        out[:, self.moving] = np.moveaxis(raw, 1, -1)
        return out

    def point_jacobians(
        self,
        path: np.ndarray,
        capsule: np.ndarray,
        points: np.ndarray,
        at: np.ndarray | None = None,
    ) -> np.ndarray:
        """The Jacobians d p / d q (N, 3, n) of points (N, 3) m on capsules (N,) at (N, n) rad.

        Each point on its capsule's axis (a witness point); a locked capsule's do not move.
        With ``at`` (N,), the points' postures are ``path[at]`` (each of ``path`` once).
        """
        path = np.asarray(path, dtype=float)
        if at is None:
            unique, at = np.unique(path, axis=0, return_inverse=True)
            at = at.reshape(-1)
        else:
            unique = path
        ends = self.path_ends(unique)[at, capsule]  # (N, 2, 3)
        jac = self.end_jacobians(unique)[at, capsule]  # (N, 2, 3, n)
        axis = ends[:, 1] - ends[:, 0]
        length2 = np.einsum("ij,ij->i", axis, axis)
        t = np.einsum("ij,ij->i", points - ends[:, 0], axis) / np.maximum(length2, 1e-24)
        t = np.clip(np.where(length2 > 1e-24, t, 0.0), 0.0, 1.0)[:, None, None]
        return (1.0 - t) * jac[:, 0] + t * jac[:, 1]
