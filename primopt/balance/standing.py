"""A standing robot's balance as a movement's solvers and checks need it, built once per arm.

What an asked ``--balance-margin`` M brings together for an arm whose robot stands on its
feet: the support polygon (:mod:`primopt.balance.support`), the CoM rows the solvers impose
(:mod:`primopt.balance.rows`), the independent check of a movement by pinocchio on the
full model (:mod:`primopt.balance.check`) and the reach's pre-check of a target
(:mod:`primopt.balance.reachable`).

May use: numpy, casadi, :mod:`primopt.arm`, :mod:`primopt.balance.support`,
:mod:`primopt.balance.rows`, :mod:`primopt.balance.check`, :mod:`primopt.balance.reachable`,
:mod:`primopt.errors`, :mod:`primopt.jointpath` (the executed spline as linear maps).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from primopt.arm import ArmModel
from primopt.balance.check import (
    BalanceReport,
    FullRobot,
    balance_report,
    com_margin,
    rate_matrix,
)
from primopt.balance.reachable import BalancedReach
from primopt.balance.rows import BalanceRows, linearised
from primopt.balance.support import support_polygon
from primopt.errors import InputError
from primopt.jointpath import dense_maps

#: Points of the OCP's ZMP and joint-limit rows between two consecutive samples, on the
#: spline export executes (:meth:`StandingBalance.spline_path`); the check judges
#: :data:`primopt.jointpath.DENSE_PER_INTERVAL` of them.
SPLINE_ROWS_PER_INTERVAL = 4


class StandingBalance:
    """The balance asked of an arm's movements: the CoM ``margin`` m inside the feet.

    Parameters
    ----------
    arm
        The arm (its robot stands on the feet its URDF gives, legs locked).
    margin
        The asked margin M, m, in [0, the polygon's largest margin) (an InputError naming
        that range otherwise).
    name
        What the user called the margin, for messages.
    """

    def __init__(self, arm: ArmModel, margin: float, name: str = "--balance-margin") -> None:
        self.support = support_polygon(arm)
        self.margin = self.support.check_margin(margin, name)
        self.rows = BalanceRows(arm, self.support)
        self.robot = FullRobot(arm)
        self._reach: BalancedReach | None = None

    def require_reachable(self, target: np.ndarray, seeds: np.ndarray) -> None:
        """Refuse (InputError) a ``target`` (3,) m that no balanced posture reaches.

        Inverse kinematics with the CoM rows (:class:`BalancedReach`, built on first use:
        the reach sphere, the plain solve, the closest balanced posture) from ``seeds``
        (S, n) rad.
        """
        if self._reach is None:
            self._reach = BalancedReach(self.rows.arm, self.rows, self.robot, self.margin)
        self._reach.require(target, seeds)

    def report(self, t: np.ndarray, q: np.ndarray) -> BalanceReport:
        """The balance of the movement ``q`` (J, n) rad at times ``t`` (J,) s (pinocchio)."""
        return balance_report(self.robot, self.support, t, q, self.margin)

    def zmp_margins(self, q: ca.MX, duration: ca.MX) -> ca.MX:
        """The ZMP margins (E, P) m of the postures ``q`` (n, P) rad, equally spaced in time.

        The postures span [0, ``duration``] s; their velocities and accelerations are the
        check's finite differences of them (:func:`primopt.balance.check.rate_matrix`): where
        the postures are the movement's samples, the ZMP the check computes.
        """
        qd, qdd = self.symbolic_rates(q, duration)
        return self.rows.zmp_margins.map(int(q.shape[1]))(q, qd, qdd)

    @staticmethod
    def spline_path(
        samples: ca.MX, duration: ca.MX, per_interval: int = SPLINE_ROWS_PER_INTERVAL
    ) -> tuple[ca.MX, ca.MX, ca.MX]:
        """The spline export executes through ``samples`` (n, J) rad over ``duration`` s.

        Its angles, velocities and accelerations (n, P) rad, rad/s, rad/s^2 at the points of
        :func:`primopt.jointpath.dense_maps` (``per_interval`` between consecutive samples,
        the samples included), linear in the samples: the unrepaired
        :class:`~primopt.jointpath.JointPath`, which is what export executes while its
        spline keeps the position limits.
        """
        _, maps = dense_maps(int(samples.shape[1]), per_interval)
        q, dq, d2q = (samples @ ca.DM(m.T) for m in maps)
        return q, dq / duration, d2q / duration**2

    def spline_zmp_margins(self, samples: ca.MX, duration: ca.MX) -> tuple[ca.MX, ca.MX]:
        """The ZMP margins (E, P) m along the spline of ``samples`` (n, J) rad, and its q (n, P).

        The spline of :meth:`spline_path` over ``duration`` s, the ZMP with its analytic
        rates (as the check computes it, :func:`primopt.balance.check.executed_path`).
        """
        q, qd, qdd = self.spline_path(samples, duration)
        return self.rows.zmp_margins.map(int(q.shape[1]))(q, qd, qdd), q

    @staticmethod
    def symbolic_rates(q: ca.MX, duration: ca.MX) -> tuple[ca.MX, ca.MX]:
        """The check's finite-difference velocities and accelerations (n, P) of ``q`` (n, P).

        The postures equally spaced over [0, ``duration``] s (rad/s, rad/s^2).
        """
        count = int(q.shape[1])
        step = duration / (count - 1)
        rates = ca.sparsify(ca.DM(rate_matrix(count).T))  # banded: sparse rows
        qd = q @ rates / step
        return qd, qd @ rates / step

    def rates(self, q: np.ndarray, duration: float) -> tuple[np.ndarray, np.ndarray]:
        """Velocities (J, n) rad/s and accelerations (J, n) rad/s^2 of postures ``q`` (J, n).

        The postures equally spaced over ``duration`` s; the check's finite differences
        (:func:`primopt.balance.check.rate_matrix`).
        """
        rates = _rates(len(q), duration)
        qd = rates @ q
        return qd, rates @ qd

    def zmp_values(self, q: np.ndarray, duration: float) -> np.ndarray:
        """The ZMP margins (J, E) m of the movement ``q`` (J, n) rad over ``duration`` s."""
        return self.rows.zmp_values(q, *self.rates(q, duration), jacobian=False)[0]

    def zmp_linear_rows(
        self, q: np.ndarray, phi: np.ndarray, x: np.ndarray, duration: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The ZMP margins >= the margin linearised at weights ``x`` (K,): (A, lower, upper).

        ``q`` (J, n) rad the movement's samples at x over ``duration`` s, ``phi`` (J, n, K)
        their derivatives wrt the weights (q linear in them, so its finite-difference
        velocities and accelerations too); rows at every sample (A (E J, K)), upper infinite.
        """
        qd, qdd = self.rates(q, duration)
        rates = _rates(len(q), duration)
        phi_d = np.einsum("ij,jnk->ink", rates, phi)
        state = np.concatenate([phi, phi_d, np.einsum("ij,jnk->ink", rates, phi_d)], axis=1)
        return linearised(*self.rows.zmp_values(q, qd, qdd), state, x, self.margin)

    def check_start(self, q0: np.ndarray, name: str = "q0") -> None:
        """Refuse (InputError) a start posture ``q0`` (n,) rad whose CoM is below the margin."""
        margin = com_margin(self.robot, self.support, q0)
        if margin < self.margin:
            raise InputError(
                name,
                np.round(q0, 4).tolist(),
                f"a posture whose centre of mass is {self.margin} m inside the feet "
                f"(its CoM margin: {margin:.4f} m)",
            )


def _rates(count: int, duration: float) -> np.ndarray:
    """The finite differences (count, count) of ``count`` samples over ``duration`` s, /s."""
    return rate_matrix(count) * ((count - 1) / duration)
