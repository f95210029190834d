"""Reach queries: new movements as weighted sums of primitives (the paper's section IV).

For a start posture q1 and a hand target H_f, find the weights alpha (K) of the movement
``q_hj = q_h1 + sum_k alpha_k phi^k_hj`` whose hand path f(q_j) follows the minimum-jerk
straight path g(tau_j) from H_1 = f(q_1) to H_f, under the joint limits at every sample:

    minimize  E = sum_j sqrt(|f(q_j) - g(tau_j)|^2 + eps^2)   (the paper's Eq. 5, smoothed)
          or  E = sum_j |f(q_j) - g(tau_j)|^2                  (the squared form)
    s.t.      lower <= q_j <= upper (6J rows, linear in alpha)
              f(q_J) = H_f                                     (optional, ``exact_target``)

The NLP is built once per primitives file, K and settings, with q1 and H_f as parameters, and
solved by Ipopt from the weights of the nearest database task.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from primopt.arm import ArmModel
from primopt.errors import DatabaseError, InputError
from primopt.movement import as_vector
from primopt.primitives import Primitives

OBJECTIVES = ("paper", "squared")

#: Joint limits are imposed this far inside (rad), so that a converged result never has a
#: negative margin after Ipopt's constraint tolerance.
_INSIDE = 1e-7


@dataclass(frozen=True)
class ReachSettings:
    """Settings of a reach query.

    Parameters
    ----------
    k
        Number of primitives K.
    objective
        ``paper`` (sum of distances, smoothed by ``eps``) or ``squared``.
    exact_target
        Impose f(q_J) = H_f as a hard constraint.
    eps
        Smoothing of the paper's distances, m.
    final_tol_m
        Largest final hand error (m) of a result with status ``ok`` when ``exact_target``.
    max_iter
        Ipopt's iteration limit.
    """

    k: int = 20
    objective: str = "paper"
    exact_target: bool = True
    eps: float = 1e-4
    final_tol_m: float = 1e-4
    max_iter: int = 500

    def __post_init__(self) -> None:
        if not (isinstance(self.k, int) and self.k >= 1):
            raise InputError("k", self.k, "a positive number of primitives")
        if self.objective not in OBJECTIVES:
            raise InputError("objective", self.objective, f"one of {', '.join(OBJECTIVES)}")
        if not (np.isfinite(self.eps) and self.eps > 0):
            raise InputError("eps", self.eps, "a positive smoothing distance in m")


@dataclass
class ReachResult:
    """The movement found for one query (JSON-ready through :meth:`to_dict`).

    ``status`` is ``ok``, ``infeasible`` (target outside the reachable set under the limits:
    the closest result found is returned) or ``failed`` (the solver stopped otherwise).
    ``q`` (J, n) rad, ``hand`` (J, 3) m, ``reference`` (J, 3) m the minimum-jerk path.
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

    def to_dict(self) -> dict[str, object]:
        """Plain-data form (the CLI's JSON keys)."""
        return {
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
        }


class Reacher:
    """Builds the reach NLP once for an arm, a primitives set and settings; answers queries.

    Parameters
    ----------
    arm
        The arm model; it must be the model the primitives were extracted for.
    primitives
        Whole-trajectory primitives (not ``per_joint``).
    settings
        K, objective, terminal constraint.
    """

    def __init__(
        self, arm: ArmModel, primitives: Primitives, settings: ReachSettings | None = None
    ) -> None:
        settings = settings or ReachSettings()
        if primitives.per_joint:
            raise InputError("primitives", "per_joint", "whole-trajectory primitives")
        if primitives.model_sha256 != arm.urdf_sha256:
            raise DatabaseError(
                f"the primitives were extracted for model sha256 {primitives.model_sha256}, "
                f"the arm model {arm.name} has sha256 {arm.urdf_sha256}"
            )
        if settings.k > primitives.k_max:
            raise InputError("k", settings.k, f"a number of primitives in [1, {primitives.k_max}]")
        if primitives.phi.shape[1] != arm.n:
            raise InputError("primitives", primitives.phi.shape[1], f"{arm.n} joints")
        self.arm, self.primitives, self.settings = arm, primitives, settings
        self._build()

    def _build(self) -> None:
        arm, p, s = self.arm, self.primitives, self.settings
        k, n, j = s.k, arm.n, p.samples
        alpha = ca.SX.sym("alpha", k)
        par = ca.SX.sym("p", n + 3)
        q1, target = par[:n], par[n:]
        basis = ca.DM(p.phi[:k].reshape(k, n * j).T)  # (n*J, K), joint-major
        flat = ca.DM(p.mean.reshape(-1)) + basis @ alpha
        q = ca.repmat(q1, 1, j) + ca.reshape(flat, j, n).T  # (n, J)
        hand = arm.fk.map(j)(q)  # (3, J)
        tau = np.linspace(0.0, 1.0, j)
        shape = ca.DM(10 * tau**3 - 15 * tau**4 + 6 * tau**5).T  # (1, J)
        h1 = arm.fk(q1)
        ref = ca.repmat(h1, 1, j) + (target - h1) @ shape
        sq = ca.sum1((hand - ref) ** 2)
        cost = ca.sum2(ca.sqrt(sq + s.eps**2)) if s.objective == "paper" else ca.sum2(sq)
        g = [ca.reshape(q[:, 1:], -1, 1)]
        if s.exact_target:
            g.append(hand[:, -1] - target)
        nlp = {"x": alpha, "p": par, "f": cost, "g": ca.vertcat(*g)}
        opts = {
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "print_time": False,
            "ipopt.max_iter": s.max_iter,
            "ipopt.tol": 1e-10,
        }
        self.solver = ca.nlpsol("reach", "ipopt", nlp, opts)
        lower = np.repeat(arm.lower[:, None] + _INSIDE, j - 1, axis=1).T.reshape(-1)
        upper = np.repeat(arm.upper[:, None] - _INSIDE, j - 1, axis=1).T.reshape(-1)
        extra = np.zeros(3 if s.exact_target else 0)
        self.lbg = np.concatenate([lower, extra])
        self.ubg = np.concatenate([upper, extra])
        self._trajectory = ca.Function("trajectory", [alpha, par], [q.T, hand.T, ref.T])

    def warm_start(self, q0: np.ndarray, target: np.ndarray) -> np.ndarray:
        """Weights (K,) of the source movement whose task is nearest to (q0, target).

        Distance: joint-space distance of the start postures (rad) plus 10 x the distance
        of the targets (m), so that 1 cm of target counts like 0.1 rad of posture.
        """
        p = self.primitives
        d = np.linalg.norm(p.task_q0 - q0, axis=1) + 10.0 * np.linalg.norm(
            p.task_target - target, axis=1
        )
        if not np.any(np.isfinite(d)):
            return np.zeros(self.settings.k)
        return np.array(p.coefficients[int(np.nanargmin(d)), : self.settings.k])

    def solve(self, q0: object, target: object, warm: np.ndarray | None = None) -> ReachResult:
        """Answer one query: start posture ``q0`` (n,) rad, hand target ``target`` (3,) m."""
        q0 = self.arm.check_posture("q0", q0)
        target = as_vector("target", target, 3)
        x0 = self.warm_start(q0, target) if warm is None else warm
        par = np.concatenate([q0, target])
        start = time.perf_counter()
        sol = self.solver(x0=x0, p=par, lbg=self.lbg, ubg=self.ubg)
        elapsed = time.perf_counter() - start
        stats = self.solver.stats()
        alpha = np.array(sol["x"]).ravel()
        q, hand, ref = (np.array(a) for a in self._trajectory(alpha, par))
        final = float(np.linalg.norm(hand[-1] - target))
        margin = float(np.min(np.minimum(q - self.arm.lower, self.arm.upper - q)))
        solver_status = str(stats["return_status"])
        return ReachResult(
            status=self._status(solver_status, final, margin),
            k=self.settings.k,
            final_error_m=final,
            max_path_error_m=float(np.max(np.linalg.norm(hand - ref, axis=1))),
            solve_ms=1e3 * elapsed,
            iterations=int(stats["iter_count"]),
            alpha=alpha,
            q=q,
            hand=hand,
            reference=ref,
            joint_limit_margin_rad=margin,
            solver_status=solver_status,
        )

    def _status(self, solver_status: str, final: float, margin: float) -> str:
        converged = solver_status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
        if (
            converged
            and margin >= 0
            and (not self.settings.exact_target or final <= self.settings.final_tol_m)
        ):
            return "ok"
        if solver_status in ("Infeasible_Problem_Detected", "Restoration_Failed") or (
            converged and margin >= 0
        ):
            return "infeasible"
        return "failed"
