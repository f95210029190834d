"""The balance rows: the whole robot's centre of mass inside the shrunk support polygon.

The centre of mass c(q) of every link of the robot, the locked ones included, is written
once in CasADi (:meth:`primopt.dynamics.SymbolicChain.centre_of_mass` of the arm's reduced
model: its universe body carries the links the arm leaves, at their locked values), projected
on the ground (:class:`primopt.balance.support.SupportPolygon`'s frame) and turned into the
margins to the polygon's edges, one row per edge:

    m(q) = b - N E' (c(q) - o) >= M        (E = (e1, e2) the ground axes, o its origin)

for a margin M. The optimal-control problem imposes them at every collocation point, the
reach at every sample (the Ipopt NLP's rows, and their values and Jacobians for the
Gauss-Newton path).

The zero-moment point z(q, qd, qdd) of the whole robot is written once too, from the ground's
wrench on the feet: the total rate of change of every body's momentum minus its weight
(:meth:`primopt.dynamics.SymbolicChain.base_wrench`, gravity 9.81 m/s^2 down the ground's
normal), angular momentum included (the multibody ZMP, not the cart-table approximation):
``z = (-n_2, n_1) / f_3`` in the ground frame, n the moment about the ground's origin; its
margins ``b - N z >= M`` are the ZMP rows of the optimal-control problem and of the reach
(:mod:`primopt.balance.standing` gives them the rates of the spline export executes).

May use: casadi, numpy, :mod:`primopt.arm`, :mod:`primopt.balance.support`.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from primopt.arm import ArmModel
from primopt.balance.support import SupportPolygon

#: Gravity's acceleration, m/s^2 (pinocchio's, that of the check).
GRAVITY = 9.81


class BalanceRows:
    """The margins of the CoM projection to the support polygon's edges, in CasADi.

    Parameters
    ----------
    arm
        The arm (its reduced model, the locked links' masses on its universe body).
    support
        The support polygon of its feet.
    """

    def __init__(self, arm: ArmModel, support: SupportPolygon) -> None:
        self.arm, self.support, self.rows = arm, support, len(support.offsets)
        q = ca.SX.sym("q", arm.n)
        com = arm.symbolic.centre_of_mass(q)
        #: ``centre_of_mass(q) -> c`` (3,) m in the base frame.
        self.centre_of_mass = ca.Function("centre_of_mass", [q], [com], ["q"], ["com"])
        ground = ca.DM(support.axes[:, :2]).T @ (com - ca.DM(support.origin))
        margins = ca.DM(support.offsets) - ca.DM(support.normals) @ ground
        #: ``margins(q) -> m`` (E,) m: each edge's distance from the CoM projection inside.
        self.margins = ca.Function("com_margins", [q], [margins], ["q"], ["m"])
        #: ``margins_jacobian(q) -> d m / d q`` (E, n) m/rad.
        self.margins_jacobian = ca.Function(
            "com_margins_jacobian", [q], [ca.jacobian(margins, q)], ["q"], ["J"]
        )
        qd, qdd = ca.SX.sym("qd", arm.n), ca.SX.sym("qdd", arm.n)
        up = support.axes[:, 2]
        force, moment = arm.symbolic.base_wrench(q, qd, qdd, -GRAVITY * up)
        axes, origin = ca.DM(support.axes), ca.DM(support.origin)
        f, n = axes.T @ force, axes.T @ (moment - ca.cross(origin, force))
        point = ca.vertcat(-n[1], n[0]) / f[2]
        #: ``zmp(q, qd, qdd) -> z`` (2,) m: the zero-moment point in the ground frame.
        self.zmp = ca.Function("zmp", [q, qd, qdd], [point], ["q", "qd", "qdd"], ["zmp"])
        zmp_margins = ca.DM(support.offsets) - ca.DM(support.normals) @ point
        #: ``zmp_margins(q, qd, qdd) -> m`` (E,) m: each edge's distance from the ZMP inside.
        self.zmp_margins = ca.Function(
            "zmp_margins", [q, qd, qdd], [zmp_margins], ["q", "qd", "qdd"], ["m"]
        )
        state = ca.vertcat(q, qd, qdd)
        #: ``zmp_margins_jacobian(q, qd, qdd) -> d m / d (q, qd, qdd)`` (E, 3n).
        self.zmp_margins_jacobian = ca.Function(
            "zmp_margins_jacobian",
            [q, qd, qdd],
            [ca.jacobian(zmp_margins, state)],
            ["q", "qd", "qdd"],
            ["J"],
        )
        self._maps: dict[int, tuple[ca.Function, ca.Function]] = {}
        self._zmp_maps: dict[int, tuple[ca.Function, ca.Function]] = {}

    def values(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Margins (J, E) m and their Jacobians (J, E, n) m/rad at postures ``q`` (J, n) rad."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        count = len(q)
        if count not in self._maps:
            self._maps[count] = (self.margins.map(count), self.margins_jacobian.map(count))
        margins, jacobian = self._maps[count]
        values = np.array(margins(q.T)).T
        jac = np.array(jacobian(q.T)).reshape(self.rows, count, self.arm.n)
        return values, jac.transpose(1, 0, 2)

    def zmp_values(
        self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, jacobian: bool = True
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """ZMP margins (J, E) m and their Jacobians (J, E, 3n) wrt (q, qd, qdd) at J states.

        ``q``, ``qd``, ``qdd`` (J, n) rad, rad/s, rad/s^2; without ``jacobian``, None for it.
        """
        count = len(q)
        if count not in self._zmp_maps:
            self._zmp_maps[count] = (
                self.zmp_margins.map(count),
                self.zmp_margins_jacobian.map(count),
            )
        margins, derivative = self._zmp_maps[count]
        values = np.array(margins(q.T, qd.T, qdd.T)).T
        if not jacobian:
            return values, None
        jac = np.array(derivative(q.T, qd.T, qdd.T)).reshape(self.rows, count, 3 * self.arm.n)
        return values, jac.transpose(1, 0, 2)

    def linear_rows(
        self, q: np.ndarray, phi: np.ndarray, x: np.ndarray, margin: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The margins >= ``margin`` (m) linearised at weights ``x`` (K,): (A, lower, upper).

        ``q`` (S, n) rad the postures at x, ``phi`` (S, n, K) their derivatives wrt the
        weights (q_j linear in them); rows ``lower <= A x' <= upper`` (A (E S, K), sample
        after sample, upper infinite) on the weights x'.
        """
        return linearised(*self.values(q), phi, x, margin)


def linearised(
    values: np.ndarray, jac: np.ndarray, phi: np.ndarray, x: np.ndarray, margin: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Margins >= ``margin`` (m) linearised at weights ``x`` (K,): rows (A, lower, upper).

    ``values`` (S, E) m the margins at S samples, ``jac`` (S, E, d) their Jacobians wrt the
    samples' d state variables, ``phi`` (S, d, K) the states' derivatives wrt the weights
    (linear in them); rows ``lower <= A x' <= upper`` (A (E S, K), sample after sample,
    upper infinite).
    """
    rows = np.einsum("sed,sdk->sek", jac, phi).reshape(-1, phi.shape[2])
    lower = margin - values.reshape(-1) + rows @ x
    return rows, lower, np.full(len(lower), np.inf)
