"""The answer of a reach query, and which of two answers is the better.

:class:`ReachResult` is the movement found for one query: its status, the weights alpha (K),
postures (J, n) rad, hand and reference paths (J, 3) m, errors (m), joint limit margin (rad),
cost (m or m^2), solve time (ms), and the checks an asked orientation (rad), clearance (m),
balance (m) or duration (the spline's limits) add; :meth:`ReachResult.to_dict` its JSON keys.
:func:`better` is the rule by which a reacher keeps one of two answers (:data:`RANK` the
statuses' order).

May use: numpy, :mod:`primopt.handpose` (its type).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from primopt.handpose import HandOrientation


@dataclass
class ReachResult:
    """The movement found for one query (JSON-ready through :meth:`to_dict`).

    ``status`` is ``ok``, ``infeasible`` (target outside the reachable set under the limits:
    the closest result found is returned) or ``failed`` (the solver stopped otherwise).
    ``q0`` (n,) rad and ``target`` (3,) m the query; ``q`` (J, n) rad, ``hand`` (J, 3) m,
    ``reference`` (J, 3) m the reference path (minimum-jerk or the prior's); ``cost``
    the objective E of the result (m for ``paper``, m^2 for ``squared``), ``prior_cost``
    the prior's term (0 without a prior): the solver minimises their sum. ``solver`` the
    path that gave the answer: ``gn``, ``ipopt`` or ``ipopt (fallback)`` (GN failed, or was
    infeasible on a target the arm reaches: :attr:`primopt.reach.settings.ReachSettings.fallback`).
    ``likeness`` the human-likeness report (:func:`primopt.reach.likeness.report`) when the
    settings ask for it, else None.
    ``orientation`` the asked end orientation (:class:`HandOrientation`) or None, and
    ``final_orientation_error_rad`` the angle (rad) of the end orientation from it, by
    pinocchio's forward kinematics of the last posture (for an approach: of the tip's z axis
    from the direction); None without. ``clearance`` with an asked clearance: its JSON keys
    (``clearance_m``, ``self_collision``, ``min_clearance_m`` and ``min_clearance_at``,
    ``min_self_clearance_m`` and ``min_self_clearance_at``: the checked least distances, m,
    and where: sample, time in [0, 1], link, obstacle or other link), else None.
    ``balance`` with a standing robot's balance: the asked ``balance_margin_m``, the
    answer's ``com_margin_m`` and, once its duration is known
    (:meth:`primopt.reach.reacher.Reacher.check_balance`), its ``zmp_margin_m`` (m;
    docs/balance.md); else None. ``limits`` with a
    :attr:`primopt.reach.settings.ReachSettings.joint_range`: ``joint range`` (the answer was
    solved inside it), ``wider joint range`` (not ``ok`` inside it: solved inside it widened
    by :data:`~primopt.reach.joint_range.WIDER_MARGIN_RAD`) or ``arm`` (within the arm's
    limits alone); else None. ``path_ratio_floor`` with a
    :attr:`primopt.reach.settings.ReachSettings.path_ratio_floor`: the floor's ratio at the
    query's straight distance (the ``likeness`` block has the answer's own); else None.
    ``path_limits`` with a duration: the check of the spline the robot runs
    (:meth:`primopt.reach.path_limits.LimitsCheck.to_dict`: ``velocity_worst_joint``,
    ``velocity_ratio``, ``path_limit_margin_rad``, ...) and ``limits_failure`` (one line, or
    None); else None.
    """

    status: str
    k: int
    final_error_m: float
    max_path_error_m: float
    solve_ms: float
    iterations: int
    alpha: np.ndarray
    q: np.ndarray
    hand: np.ndarray
    reference: np.ndarray
    joint_limit_margin_rad: float
    solver_status: str
    cost: float = float("nan")
    prior_cost: float = 0.0
    q0: np.ndarray | None = None
    target: np.ndarray | None = None
    solver: str = "gn"
    likeness: dict[str, object] | None = None
    orientation: HandOrientation | None = None
    final_orientation_error_rad: float | None = None
    clearance: dict[str, object] | None = None
    balance: dict[str, float] | None = None
    limits: str | None = None
    path_ratio_floor: float | None = None
    path_limits: dict[str, object] | None = None

    @property
    def clearance_shortfall_m(self) -> float:
        """How far (m) the checked least distance comes nearer than the asked clearance.

        0 when it keeps it or nothing is asked (no ``clearance``); obstacles and the body
        alike (``min_clearance_m``, ``min_self_clearance_m``).
        """
        if self.clearance is None:
            return 0.0
        found = [self.clearance.get(k) for k in ("min_clearance_m", "min_self_clearance_m")]
        least = min((d for d in found if d is not None), default=float("inf"))
        return max(0.0, float(self.clearance["clearance_m"]) - least)

    def to_dict(self) -> dict[str, object]:
        """Plain-data form (the CLI's JSON keys).

        The query's ``q0`` (n,) rad and ``target`` (3,) m come first, when known;
        with an asked orientation, ``orientation`` (w, x, y, z) or ``approach`` (x, y, z), its
        ``orientation_tolerance_rad`` and ``final_orientation_error_rad`` (with an approach also
        as ``final_approach_error_rad``) after ``target``; the clearance keys after ``solver``;
        ``likeness`` last, when there is one.
        """
        task = {
            name: value.tolist()
            for name, value in (("q0", self.q0), ("target", self.target))
            if value is not None
        }
        if self.orientation is not None:
            task |= self.orientation.to_dict()
            task["final_orientation_error_rad"] = self.final_orientation_error_rad
            if self.orientation.kind == "approach":
                task["final_approach_error_rad"] = self.final_orientation_error_rad
        out = task | {
            "status": self.status,
            "k": self.k,
            "final_error_m": self.final_error_m,
            "max_path_error_m": self.max_path_error_m,
            "solve_ms": self.solve_ms,
            "iterations": self.iterations,
            "alpha": self.alpha.tolist(),
            "q": self.q.tolist(),
            "hand": self.hand.tolist(),
            "reference": self.reference.tolist(),
            "joint_limit_margin_rad": self.joint_limit_margin_rad,
            "solver_status": self.solver_status,
            "cost": self.cost,
            "prior_cost": self.prior_cost,
            "solver": self.solver,
            **(self.balance or {}),
            **({} if self.limits is None else {"limits": self.limits}),
            **(
                {} if self.path_ratio_floor is None else {"path_ratio_floor": self.path_ratio_floor}
            ),
            **(self.path_limits or {}),
        }
        if self.clearance is not None:
            out |= self.clearance
        if self.likeness is not None:
            out["likeness"] = self.likeness
        return out


#: Order of the statuses, best first (which of two answers to keep).
RANK = {"ok": 0, "infeasible": 1, "failed": 2}


def better(other: ReachResult, result: ReachResult, by_status: bool = True) -> bool:
    """Whether ``other`` is a better answer than ``result``.

    ``ok`` first; of two answers not ``ok``, the one that keeps the asked clearance, or of
    two that do not, the one less short of it (:attr:`ReachResult.clearance_shortfall_m`:
    an answer through the body is no answer, however near its hand ends); then (with
    ``by_status``) ``infeasible`` before ``failed``; then the smaller final error.
    """

    def rank(answer: ReachResult) -> tuple[float, ...]:
        ok = answer.status == "ok"
        status = RANK[answer.status] if by_status or ok else 1
        return (not ok, answer.clearance_shortfall_m, status, answer.final_error_m)

    return rank(other) < rank(result)
