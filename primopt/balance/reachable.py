"""The reach's pre-check with balance: a posture on the target whose CoM keeps the margin.

A standing robot reaches a target only if some posture inside its joint limits puts the
hand on it with the whole robot's CoM the asked margin M (m) inside the feet (at rest the
ZMP is the CoM). :class:`BalancedReach` looks for one, cheapest test first:

1. the reach sphere (:func:`primopt.handpose.reach_bound`): the hand stays within the sum
   of the chain's segment lengths (m) of its first joint's origin; a target farther is
   refused at once (a bound, no search);
2. the plain inverse kinematics (:func:`primopt.ik.reachable`, damped least squares, from
   the first seed, at most :data:`PLAIN_MAX_ITER` iterations) whose posture is kept if its
   CoM margin is;
3. the closest balanced posture: Ipopt on the posture q (n) rad,

       minimize |f(q) - target|^2 + w |q - seed|^2   s.t.  lower <= q <= upper,  m(q) >= M

   (the CoM rows of :mod:`primopt.balance.rows`; feasible from any balanced seed, so no
   restoration phase) from each seed and the plain solve's posture; the target is refused
   when none ends on it.

``thorough`` runs the former search instead (the plain solve from every seed, then Ipopt
with the hand on the target as equality rows from every seed and the plain postures), to
compare verdicts. Every posture found is checked independently: its hand by pinocchio's
forward kinematics within :data:`HAND_TOL_M`, its CoM margin by pinocchio on the full model
(:func:`primopt.balance.check.com_margin`).

May use: casadi, numpy, :mod:`primopt.arm`, :mod:`primopt.ik`, :mod:`primopt.errors`,
:mod:`primopt.balance.rows`, :mod:`primopt.balance.check`, :mod:`primopt.handpose`.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from primopt.arm import ArmModel
from primopt.balance.check import MARGIN_TOL_M, FullRobot, com_margin
from primopt.balance.rows import BalanceRows
from primopt.errors import InputError
from primopt.handpose import reach_bound
from primopt.ik import reachable

#: Largest distance (m) of the hand from the target of a posture that reaches it.
HAND_TOL_M = 1e-4
#: Ipopt's iteration limit of one balanced solve.
MAX_ITER = 100
#: The plain inverse kinematics' iteration limit before the closest balanced posture.
PLAIN_MAX_ITER = 15
#: Weight (1/rad^2 in m^2) of the closest balanced posture's pull to its seed.
SEED_WEIGHT = 1e-8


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
        closest = {
            "x": q,
            "p": par,
            "f": ca.sumsqr(arm.fk(q) - par[:3]) + SEED_WEIGHT * ca.sumsqr(q - par[3:]),
            "g": rows.margins(q),
        }
        opts = {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False}
        opts = {**opts, "ipopt.max_iter": MAX_ITER}
        self._solver = ca.nlpsol("balanced_ik", "ipopt", nlp, {**opts, "ipopt.tol": 1e-9})
        self._closest = ca.nlpsol(
            "closest_balanced", "ipopt", closest, {**opts, "ipopt.tol": 1e-12}
        )
        self._lbg = np.concatenate([np.zeros(3), np.full(rows.rows, self.margin)])
        self._ubg = np.concatenate([np.zeros(3), np.full(rows.rows, np.inf)])
        self.centre, self.radius = reach_bound(arm)

    def kept(self, q: np.ndarray, target: np.ndarray) -> bool:
        """Whether posture ``q`` (n,) rad has the hand on ``target`` (3,) m and keeps the margin.

        By pinocchio (forward kinematics and the full model's CoM), not the rows.
        """
        inside = np.all(q >= self.arm.lower) and np.all(q <= self.arm.upper)
        on_target = np.linalg.norm(self.arm.hand(q) - target) <= HAND_TOL_M
        balanced = com_margin(self.robot, self.rows.support, q) >= self.margin - MARGIN_TOL_M
        return bool(inside and on_target and balanced)

    def posture(
        self, target: np.ndarray, seeds: np.ndarray, thorough: bool = False
    ) -> np.ndarray | None:
        """A posture (n,) rad reaching ``target`` (3,) m with the margin, or None if none found.

        ``seeds`` (S, n) rad the initial postures, tried in order; ``thorough``: the former
        search (the module's docstring).
        """
        seeds = np.clip(np.atleast_2d(seeds), self.arm.lower, self.arm.upper)
        if thorough:
            return self._thorough(target, seeds)
        if np.linalg.norm(target - self.centre) > self.radius + HAND_TOL_M:
            return None
        plain = reachable(
            self.arm.model,
            self.arm.tip_id,
            target,
            seeds[:1],
            tol=HAND_TOL_M,
            max_iter=PLAIN_MAX_ITER,
        )
        if plain.converged and self.kept(plain.q, target):
            return plain.q
        starts = [plain.q if plain.converged else seeds[0]]
        return self._first_kept(self._closest, target, starts, self._lbg[3:], self._ubg[3:])

    def _thorough(self, target: np.ndarray, seeds: np.ndarray) -> np.ndarray | None:
        """The former search: plain IK from every seed, then the equality-row Ipopt."""
        found = []
        for seed in seeds:
            plain = reachable(self.arm.model, self.arm.tip_id, target, seed[None], tol=HAND_TOL_M)
            if plain.converged and self.kept(plain.q, target):
                return plain.q
            if plain.converged:
                found.append(plain.q)
        return self._first_kept(self._solver, target, [*found, *seeds], self._lbg, self._ubg)

    def _first_kept(self, solver, target, starts, lbg, ubg) -> np.ndarray | None:
        """The first posture ``solver`` ends at from ``starts`` that :meth:`kept`, or None."""
        for seed in starts:
            sol = solver(
                x0=seed,
                p=np.concatenate([target, seed]),
                lbx=self.arm.lower,
                ubx=self.arm.upper,
                lbg=lbg,
                ubg=ubg,
            )
            q = np.clip(np.array(sol["x"]).ravel(), self.arm.lower, self.arm.upper)
            if self.kept(q, target):
                return q
        return None

    def require(
        self, target: np.ndarray, seeds: np.ndarray, name: str = "target", thorough: bool = False
    ) -> None:
        """Refuse (InputError naming ``name``) a ``target`` (3,) m no balanced posture reaches."""
        if self.posture(target, seeds, thorough) is None:
            raise InputError(
                name,
                np.round(target, 4).tolist(),
                f"a target the hand reaches inside the joint limits with the centre of mass "
                f"{self.margin} m inside the feet (inverse kinematics with balance found no "
                f"such posture)",
            )
