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
)
from primopt.balance.reachable import BalancedReach
from primopt.balance.rows import BalanceRows, linearised
from primopt.balance.support import support_polygon
from primopt.errors import InputError
from primopt.jointpath import DENSE_PER_INTERVAL, dense_maps

#: Points of the OCP's ZMP and joint-limit rows between two consecutive samples, on the
#: spline export executes (:meth:`StandingBalance.spline_path`); the check judges
#: :data:`primopt.jointpath.DENSE_PER_INTERVAL` of them.
SPLINE_ROWS_PER_INTERVAL = 4
#: Points of the reach's ZMP rows between two consecutive samples, on the same spline: the
#: check's own grid, so that rows that hold are the check's margin.
REACH_ROWS_PER_INTERVAL = DENSE_PER_INTERVAL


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
        self._reach_maps: dict[int, np.ndarray] = {}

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
        return linear_path(samples, duration, dense_maps(int(samples.shape[1]), per_interval)[1])

    def spline_zmp_margins(self, samples: ca.MX, duration: ca.MX) -> tuple[ca.MX, ca.MX]:
        """The ZMP margins (E, P) m along the spline of ``samples`` (n, J) rad, and its q (n, P).

        The spline of :meth:`spline_path` over ``duration`` s, the ZMP with its analytic
        rates (as the check computes it, :func:`primopt.balance.check.executed_path`).
        """
        q, qd, qdd = self.spline_path(samples, duration)
        return self.rows.zmp_margins.map(int(q.shape[1]))(q, qd, qdd), q

    def reach_zmp_margins(
        self, samples: ca.MX, duration: ca.MX, maps: list[ca.MX] | None = None
    ) -> ca.MX:
        """The ZMP margins (E, P) m of the reach's rows: samples (n, J) rad over ``duration`` s.

        At the points of :meth:`reach_maps` on the spline through the samples; ``maps`` those
        three (P, J) matrices as CasADi symbols (an NLP's parameters), or None: the constants.
        """
        maps = self.reach_maps(int(samples.shape[1])) if maps is None else maps
        path = linear_path(samples, duration, maps)
        return self.rows.zmp_margins.map(int(path[0].shape[1]))(*path)

    def reach_maps(self, count: int) -> np.ndarray:
        """The reach's ZMP row points as linear maps (3, P, ``count``) of its samples.

        ``maps[d] @ q`` is the d-th phase derivative, at the P points, of the spline export
        executes through samples q (``count``, n) (:func:`primopt.jointpath.dense_maps`,
        :data:`REACH_ROWS_PER_INTERVAL` points between consecutive samples); the same
        matrices at every duration.
        """
        if count not in self._reach_maps:
            self._reach_maps[count] = dense_maps(count, REACH_ROWS_PER_INTERVAL)[1]
        return self._reach_maps[count]

    def spline_states(self, q: np.ndarray, duration: float) -> tuple[np.ndarray, ...]:
        """The spline of samples ``q`` (J, n) rad over ``duration`` s at the reach's row points.

        Its angles, velocities and accelerations (P, n) rad, rad/s, rad/s^2
        (:meth:`reach_maps`).
        """
        return tuple(m @ q / duration**d for d, m in enumerate(self.reach_maps(len(q))))

    def zmp_values(self, q: np.ndarray, duration: float) -> np.ndarray:
        """The ZMP margins (P, E) m of the movement ``q`` (J, n) rad over ``duration`` s.

        Along the spline export executes, at the reach's row points (:meth:`spline_states`).
        """
        return self.rows.zmp_values(*self.spline_states(q, duration), jacobian=False)[0]

    def zmp_linear_rows(
        self, q: np.ndarray, phi: np.ndarray, x: np.ndarray, duration: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The ZMP margins >= the margin linearised at weights ``x`` (K,): (A, lower, upper).

        ``q`` (J, n) rad the movement's samples at x over ``duration`` s, ``phi`` (J, n, K)
        their derivatives wrt the weights; rows at the reach's points of the spline through
        the samples (:meth:`spline_states`: linear in the samples, so in the weights;
        A (E P, K), point after point), upper infinite.
        """
        maps = self.reach_maps(len(q))
        state = [np.einsum("pj,jnk->pnk", m, phi) / duration**d for d, m in enumerate(maps)]
        values = self.rows.zmp_values(*self.spline_states(q, duration))
        return linearised(*values, np.concatenate(state, axis=1), x, self.margin)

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


def linear_path(samples: ca.MX, duration: ca.MX, maps: object) -> tuple[ca.MX, ...]:
    """The path of ``samples`` (n, J) rad at points ``maps`` (3 matrices (P, J)) of derivatives.

    ``maps[d] @ q`` the d-th phase derivative at the P points (NumPy or CasADi matrices). Its
    angles, velocities and accelerations (n, P) rad, rad/s, rad/s^2 over ``duration`` s.
    """
    matrices = [ca.DM(m) if isinstance(m, np.ndarray) else m for m in maps]
    return tuple(samples @ m.T / duration**d for d, m in enumerate(matrices))
