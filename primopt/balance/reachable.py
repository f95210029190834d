"""The reach's pre-check with balance: a posture on the target whose CoM keeps the margin.

A standing robot reaches a target only if some posture inside its joint limits puts the
hand on it with the whole robot's CoM the asked margin M (m) inside the feet (at rest the
ZMP is the CoM). :class:`BalancedReach` looks for one: first the plain inverse kinematics
(:func:`primopt.ik.reachable`, damped least squares, from the given seeds) whose posture is
kept if its CoM margin is; else Ipopt on the posture q (n) rad,

    minimize |q - seed|^2   s.t.  f(q) = target,  lower <= q <= upper,  m(q) >= M

(the CoM rows of :mod:`primopt.balance.rows`), from the same seeds and the plain solves'
postures. Every posture found is checked independently: its hand by pinocchio's forward
kinematics within :data:`HAND_TOL_M`, its CoM margin by pinocchio on the full model
(:func:`primopt.balance.check.com_margin`).

May use: casadi, numpy, :mod:`primopt.arm`, :mod:`primopt.ik`, :mod:`primopt.errors`,
:mod:`primopt.balance.rows`, :mod:`primopt.balance.check`.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from primopt.arm import ArmModel
from primopt.balance.check import MARGIN_TOL_M, FullRobot, com_margin
from primopt.balance.rows import BalanceRows
from primopt.errors import InputError
from primopt.ik import reachable

#: Largest distance (m) of the hand from the target of a posture that reaches it.
HAND_TOL_M = 1e-4
#: Ipopt's iteration limit of one balanced solve.
MAX_ITER = 100


class BalancedReach:
    """Inverse kinematics of a standing robot's hand with its CoM ``margin`` m inside the feet.

    Parameters
    ----------
    arm
        The arm (its robot stands on its feet, legs locked).
    rows
        Its CoM rows.
    robot
        Its full model, for the independent check of a posture.
    margin
        The asked CoM margin M, m.
    """

    def __init__(self, arm: ArmModel, rows: BalanceRows, robot: FullRobot, margin: float) -> None:
        self.arm, self.rows, self.robot, self.margin = arm, rows, robot, float(margin)
        q, par = ca.SX.sym("q", arm.n), ca.SX.sym("p", 3 + arm.n)  # target m, seed rad
        nlp = {
            "x": q,
            "p": par,
            "f": ca.sumsqr(q - par[3:]),
            "g": ca.vertcat(arm.fk(q) - par[:3], rows.margins(q)),
        }
        opts = {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False}
        self._solver = ca.nlpsol(
            "balanced_ik", "ipopt", nlp, {**opts, "ipopt.max_iter": MAX_ITER, "ipopt.tol": 1e-9}
        )
        self._lbg = np.concatenate([np.zeros(3), np.full(rows.rows, self.margin)])
        self._ubg = np.concatenate([np.zeros(3), np.full(rows.rows, np.inf)])

    def kept(self, q: np.ndarray, target: np.ndarray) -> bool:
        """Whether posture ``q`` (n,) rad has the hand on ``target`` (3,) m and keeps the margin.

        By pinocchio (forward kinematics and the full model's CoM), not the rows.
        """
        inside = np.all(q >= self.arm.lower) and np.all(q <= self.arm.upper)
        on_target = np.linalg.norm(self.arm.hand(q) - target) <= HAND_TOL_M
        balanced = com_margin(self.robot, self.rows.support, q) >= self.margin - MARGIN_TOL_M
        return bool(inside and on_target and balanced)

    def posture(self, target: np.ndarray, seeds: np.ndarray) -> np.ndarray | None:
        """A posture (n,) rad reaching ``target`` (3,) m with the margin, or None if none found.

        ``seeds`` (S, n) rad the initial postures, tried in order.
        """
        seeds = np.clip(np.atleast_2d(seeds), self.arm.lower, self.arm.upper)
        found = []
        for seed in seeds:
            plain = reachable(self.arm.model, self.arm.tip_id, target, seed[None], tol=HAND_TOL_M)
            if plain.converged and self.kept(plain.q, target):
                return plain.q
            if plain.converged:
                found.append(plain.q)
        for seed in [*found, *seeds]:
            sol = self._solver(
                x0=seed,
                p=np.concatenate([target, seed]),
                lbx=self.arm.lower,
                ubx=self.arm.upper,
                lbg=self._lbg,
                ubg=self._ubg,
            )
            q = np.clip(np.array(sol["x"]).ravel(), self.arm.lower, self.arm.upper)
            if self.kept(q, target):
                return q
        return None

    def require(self, target: np.ndarray, seeds: np.ndarray, name: str = "target") -> None:
        """Refuse (InputError naming ``name``) a ``target`` (3,) m no balanced posture reaches."""
        if self.posture(target, seeds) is None:
            raise InputError(
                name,
                np.round(target, 4).tolist(),
                f"a target the hand reaches inside the joint limits with the centre of mass "
                f"{self.margin} m inside the feet (inverse kinematics with balance found no "
                f"such posture)",
            )
