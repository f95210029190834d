"""A constrained Gauss-Newton (SQP) solver of :class:`~primopt.solvers.problem.ResidualProblem`.

Each iteration linearises the residuals and the equations at x and solves the convex QP

    min 1/2 d'(J'WJ + P + mu I)d + (J'Wr + p)'d   s.t.  C d = -c,  A(x + d) in [lower, upper]

(W the blocks' Gauss-Newton weights, P and p the prior's curvature and gradient) by
:class:`~primopt.solvers.qp.BoundedQP`. For the ``norm`` loss W is the reweighting's, a
majoriser of the distances (robust far from a solution, linear convergence near one); once an
accepted step decreases the merit by less than ``full_from`` of the objective, the steps use
the distances' own curvature (:attr:`~primopt.solvers.problem.Model.full_hess`) until one is
rejected. The step is accepted on the ratio of actual to
predicted decrease of the merit ``f + rho |c|`` (with a second-order correction of c against
the Maratos effect) and ``mu`` (Levenberg damping, Nielsen's update) adapts to it. The QP's
Hessian also holds a secant estimate of the equations' curvature ``sum_i lambda_i d2 c_i``
(BFGS on the change of the equations' gradients along each accepted step, the structured
secant of Dennis, Gay and Welsch), the part of the Lagrangian's Hessian Gauss-Newton leaves
out. The rows are linear, so every iterate stays inside them (a start outside first takes
the model's QP step into them); a step
shorter than the distance from the iterate to the nearest row bound is the equations' KKT
step alone, with no row to check (that distance is carried across accepted steps). Once
the objective is stationary the remaining equation error is removed by Newton steps on c
alone (the polish). When the linearised equations cannot be met inside the rows, a
restoration phase minimises |c|^2 inside them: if it cannot meet them the result (the closest
found) is ``converged_elastic``.

Statuses: ``converged``, ``converged_elastic`` (stationary at the closest point to c = 0),
``max_iter``, ``step_rejected``, ``stalled`` (no predicted descent left with c not met) and
``limits_infeasible`` (the rows admit no point).

Progress is reported through an optional callback, called once per iteration with an
:class:`Iteration` (:class:`SolverLog` prints them, as crocoddyl's ``CallbackVerbose``).

May use: numpy, :mod:`primopt.solvers.problem`, :mod:`primopt.solvers.qp`, the standard
library.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TextIO

import numpy as np

from primopt.solvers.problem import (
    Model,
    ResidualProblem,
    block_terms,
    gauss_newton_model,
    prior_value,
)
from primopt.solvers.qp import BoundedQP, DenseDAQP, solve

#: Statuses of a solution that stopped stationary (the equations met, or as nearly as the
#: rows allow: ``converged_elastic``).
CONVERGED = ("converged", "converged_elastic")
#: Statuses that say the equations cannot be met inside the rows.
UNREACHABLE = ("converged_elastic", "limits_infeasible")


@dataclass(frozen=True)
class GaussNewtonOptions:
    """Settings of :class:`GaussNewton`.

    Parameters
    ----------
    max_iter
        Iteration limit (restoration iterations included).
    tol
        Stationarity: the objective decrease predicted by the next step relative to the
        objective.
    c_tol
        |c| below which the equations count as met (c's unit).
    polish_from
        |c| below which a stationary iterate is polished onto c = 0.
    acceptable_iter
        Iterations in a row within 100 x ``tol`` (with |c| <= ``polish_from``) that count
        as stationary, as Ipopt's acceptable level: the slow slide along a flat valley.
    row_tol
        Feasibility tolerance of a QP solution on the rows (A x's unit).
    overshoot
        How far past a row's bound a QP step may reach before it is shortened (ratio test);
        a problem whose bounds sit a margin inside hard limits sets it below that margin.
    full_from
        Merit decrease of an accepted step, relative to the objective, below which the steps
        use the loss's full curvature (:attr:`Model.full_hess`) instead of the reweighting's
        (a majoriser: linear convergence near a solution); a rejected full step goes back to
        the reweighting's. 0: never.
    secant
        Whether the QP's Hessian also holds a secant (BFGS) estimate of the equations'
        curvature ``sum_i lambda_i d2 c_i`` (:class:`_Secant`), which Gauss-Newton's leaves
        out: without it the steps slide along curved equations with large multipliers at a
        linear rate.
    """

    max_iter: int = 500
    tol: float = 1e-6
    c_tol: float = 1e-9
    polish_from: float = 1e-4
    acceptable_iter: int = 15
    row_tol: float = 1e-10
    overshoot: float = 5e-8
    full_from: float = 1e-2
    secant: bool = True


@dataclass(frozen=True)
class Iteration:
    """One iteration's record, as the callback receives it.

    ``phase`` ``sqp`` or ``restoration``; ``cost`` the objective and ``constraint`` |c| at
    the iterate the step starts from; ``step`` |d| (NaN when no step was computed); ``mu``
    the damping the step was computed with; ``accepted`` whether x moved.
    """

    iteration: int
    phase: str
    cost: float
    constraint: float
    step: float
    mu: float
    accepted: bool


@dataclass
class SolverResult:
    """The solution x (K,), its status, the iterations and (if asked) their trace."""

    x: np.ndarray
    status: str
    iterations: int
    trace: list[Iteration] = field(default_factory=list)


class SolverLog:
    """A callback that prints one line per iteration (as crocoddyl's ``CallbackVerbose``).

    Parameters
    ----------
    stream
        Where to print (default: standard output).
    every
        Header every this many lines.
    """

    HEADER = f"{'iter':>5} {'phase':<11} {'cost':>12} {'|c|':>10} {'|d|':>10} {'mu':>9} acc"

    def __init__(self, stream: TextIO | None = None, every: int = 20) -> None:
        self.stream, self.every, self.lines = stream, every, 0

    def __call__(self, it: Iteration) -> None:
        """Print the iteration ``it``."""
        out = self.stream or sys.stdout
        if self.lines % self.every == 0:
            print(self.HEADER, file=out)
        self.lines += 1
        print(
            f"{it.iteration:>5} {it.phase:<11} {it.cost:>12.6e} {it.constraint:>10.3e} "
            f"{it.step:>10.3e} {it.mu:>9.2e} {'yes' if it.accepted else 'no'}",
            file=out,
        )


def _norm(v: np.ndarray) -> float:
    """|v| of a vector: what ``np.linalg.norm`` computes (sqrt of the dot), without its checks."""
    return math.sqrt(v @ v)


class _Damping:
    """Levenberg-Marquardt damping ``mu`` with Nielsen's update, shared by both loops.

    ``mu`` is relative to the largest diagonal entry of the Hessian it damps; ``floor`` the
    least ``mu`` a rejection leaves.
    """

    def __init__(self, mu: float, floor: float = 0.0) -> None:
        self.mu, self.nu, self.floor = mu, 2.0, floor

    def damped(self, hess: np.ndarray, eye: np.ndarray) -> np.ndarray:
        """``hess + mu max(diag hess) I`` (the QP's Hessian)."""
        top = max(float(hess.diagonal().max()), 1e-300)
        return hess + (self.mu + 1e-12) * top * eye

    def reject(self) -> None:
        """A rejected step: damp more."""
        self.mu = max(self.mu * self.nu, self.floor)
        self.nu *= 2.0

    def accept(self, ratio: float) -> None:
        """An accepted step of ``ratio`` actual to predicted decrease: damp less."""
        self.mu *= max(1.0 / 3.0, 1.0 - (2.0 * ratio - 1.0) ** 3)
        self.nu = 2.0


class _Secant:
    """A quasi-Newton estimate (K, K) of the equations' curvature ``sum_i lambda_i d2 c_i``.

    Gauss-Newton's Hessian leaves that term of the Lagrangian's out; where the multipliers
    are large (rows pushing the path against its target) its steps slide along the curved
    equations at a linear rate. Each accepted step s updates the estimate by BFGS on the
    secant ``y = (C(x + s) - C(x))' lambda`` (the structured secant of Dennis, Gay and
    Welsch), skipped where ``s' y`` is not positive: it stays positive semidefinite.
    """

    def __init__(self, k: int) -> None:
        self.m = np.zeros((k, k))

    def update(self, s: np.ndarray, y: np.ndarray) -> None:
        """BFGS on the step s (K,) and the change y (K,) of the equations' gradient term."""
        sy = float(s @ y)
        if not sy > 1e-10 * _norm(s) * _norm(y):
            return
        ms = self.m @ s
        sms = float(s @ ms)
        if sms > 0.0:
            self.m -= np.outer(ms, ms) / sms
        self.m += np.outer(y, y) / sy


class GaussNewton:
    """The constrained Gauss-Newton/SQP solver (see the module docstring).

    Built once, it solves many problems; it keeps the DAQP QP solver of each problem shape.
    """

    def __init__(self, options: GaussNewtonOptions | None = None) -> None:
        self.options = options or GaussNewtonOptions()
        self._daqp: dict[tuple[int, int], DenseDAQP] = {}
        self._scales: tuple[np.ndarray, np.ndarray | None, np.ndarray] | None = None

    def row_scales(self, rows: np.ndarray) -> tuple[np.ndarray | None, np.ndarray]:
        """The rows' non-zero mask (None when all are) and 1 / |A_i| of those rows.

        Kept for the last rows array seen (problems of one family share theirs); a copy of its
        numbers, so that the array changing in place is seen.
        """
        if self._scales is None or not np.array_equal(self._scales[0], rows):
            norms = np.sqrt(np.einsum("ij,ij->i", rows, rows))
            keep = norms > 0.0  # a zero row is never within reach of a step
            self._scales = (rows.copy(), None if keep.all() else keep, 1.0 / norms[keep])
        return self._scales[1], self._scales[2]

    def prepare(self, size: int, rows: int, equalities: int) -> DenseDAQP:
        """The DAQP solver of problems of ``size`` variables, ``rows`` rows, ``equalities``."""
        key = (size, rows + equalities)
        if key not in self._daqp:
            self._daqp[key] = DenseDAQP(*key)
        return self._daqp[key]

    def solve(
        self,
        problem: ResidualProblem,
        x0: np.ndarray,
        *,
        callback: Callable[[Iteration], None] | None = None,
        trace: bool = False,
        max_iter: int | None = None,
    ) -> SolverResult:
        """Solve ``problem`` from x0 (K,): its :class:`SolverResult`.

        ``callback`` receives each :class:`Iteration`; with ``trace`` they are also kept in
        the result's ``trace``; ``max_iter`` this solve's iteration limit (None: the
        options').
        """
        return _Run(self, problem, callback, trace).run(x0, max_iter)


class _Run:
    """The state of one solve: the problem, the QP's working set, the trace."""

    def __init__(self, solver: GaussNewton, problem, callback, trace: bool) -> None:
        self.p, self.o = problem, solver.options
        self.k = problem.size
        self.exact = problem.equalities > 0
        self.rows, self.lower, self.upper = problem.rows, problem.lower, problem.upper
        daqp = solver.prepare(self.k, len(self.rows), problem.equalities)
        self.qp = BoundedQP(self.rows, problem.equalities, self.o.row_tol, daqp)
        self.eye = np.eye(self.k)
        # the problem keeps ResidualProblem's model: it is assembled here from its Jacobians
        self._own_model = type(problem).model is ResidualProblem.model
        self.prior_hess = None
        if self._own_model and problem.prior is not None:
            self.prior_hess = np.diag(2.0 * problem.prior.scale)
        self._slack_at, self._slack = None, None  # the rows' slack at the iterate x
        # the distance from x to the nearest row bound (a lower bound of it), and 1 / |A_i|
        self._room_at, self._room = None, 0.0
        self._room_slack = 0.0  # the round-off of x + d the distance also gives up per step
        self._fast: tuple[np.ndarray, float] | None = None  # a fast step and its length
        self._keep, self._inv_norm = solver.row_scales(self.rows)
        # the problem keeps ResidualProblem's objective: merit keeps its block terms
        self._own_objective = type(problem).objective is ResidualProblem.objective
        self._terms: tuple[bytes, tuple[float, np.ndarray]] | None = None
        self.trace: list[Iteration] = []
        self.report = None
        if callback is not None or trace:

            def report(it: Iteration) -> None:
                if trace:
                    self.trace.append(it)
                if callback is not None:
                    callback(it)

            self.report = report

    def model(self, x: np.ndarray) -> Model:
        if not self._own_model:
            return self.p.model(x)
        terms = None
        if self._terms is not None and self._terms[0] == x.tobytes():
            terms = self._terms[1]  # the residuals' terms at the accepted trial point
        return gauss_newton_model(self.p, x, self.prior_hess, terms)

    def merit(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        if not self._own_objective:
            return self.p.objective(x)
        # what ResidualProblem.objective computes, keeping the block terms for the model
        res, c = self.p.residuals(x)
        terms = block_terms(self.p, res)
        self._terms = (x.tobytes(), terms)
        return terms[0] + prior_value(self.p, x), c

    def log(self, it, phase, cost, c, d, mu, accepted) -> None:
        if self.report is not None:
            step = float("nan") if d is None else _norm(d)
            cn = _norm(c) if self.exact else 0.0
            self.report(Iteration(it, phase, float(cost), cn, step, float(mu), accepted))

    def result(self, x, status, it) -> SolverResult:
        return SolverResult(x, status, it, self.trace)

    # ------------------------------------------------------------------------ the loop
    def run(self, x: np.ndarray, max_iter: int | None = None) -> SolverResult:
        o = self.o
        x = np.array(x, dtype=float)
        ax = self.rows @ x
        if np.any(ax < self.lower - o.row_tol) or np.any(ax > self.upper + o.row_tol):
            d = self._enter(x, (self.lower - ax, self.upper - ax))
            if d is None:
                return self.result(x, "limits_infeasible", 0)
            x = x + d
        cost, c, hess, grad, cjac, full_hess = self.model(x)
        rho, status, it, restorations, calm = 0.0, "max_iter", 0, 0, 0
        damping = _Damping(1e-8, floor=1e-12)
        max_iter, tol = max_iter or o.max_iter, o.tol
        full = False  # the steps use the loss's full curvature (Model.full_hess)
        curve = _Secant(self.k) if self.exact and o.secant else None
        while it < max_iter:
            it += 1
            mu = damping.mu
            base = full_hess if full else hess
            qp_hess = damping.damped(base if curve is None else base + curve.m, self.eye)
            step = self._step(qp_hess, grad, cjac, c, x) if mu <= 1e6 else None
            if step is None:
                # the linearised equations cannot be met inside the rows, or only by steps
                # the merit rejects however damped: restoration towards c = 0
                self.log(it, "sqp", cost, c, None, mu, False)
                restorations += 1
                if restorations > 3 or not self.exact:
                    status = "step_rejected"
                    break
                x, reached, used = self._restore(x, max_iter - it, it)
                it += used
                if not reached:
                    status = "converged_elastic" if it < max_iter else "max_iter"
                    break
                cost, c, hess, grad, cjac, full_hess = self.model(x)
                damping, full = _Damping(1e-8, floor=1e-12), False
                curve = _Secant(self.k) if curve is not None else None
                continue
            d, lam = step
            if not self.exact:
                cnorm = cnew = 0.0
            else:
                cnorm = _norm(c)
                cnew = _norm(c + cjac @ d)
                rho = max(rho, 1.5 * _norm(lam) + 1e-8)
            model_gain = -(grad @ d + 0.5 * d @ qp_hess @ d)
            if model_gain < 0 and cnorm > cnew:  # the penalty must pay for the objective
                rho = max(rho, -2.0 * model_gain / (cnorm - cnew))
            phi = cost + rho * cnorm
            pred = model_gain + rho * (cnorm - cnew)
            # acceptable (as Ipopt's acceptable level): acceptable_iter iterations in a row
            # within 100 x tol, the slow slide along a flat valley
            loose = abs(model_gain) <= 100.0 * tol * max(cost, 1e-12)
            calm = calm + 1 if loose and cnorm <= o.polish_from else 0
            if abs(model_gain) <= tol * max(cost, 1e-12) or calm >= o.acceptable_iter:
                if cnorm <= o.c_tol:
                    self.log(it, "sqp", cost, c, d, mu, False)
                    status = "converged"
                    break
                polished = self._polish(x, qp_hess, cjac, c) if cnorm <= o.polish_from else None
                if polished is not None:
                    self.log(it, "sqp", cost, c, polished - x, mu, True)
                    x, status = polished, "converged"
                    break
            if pred <= 1e-300:  # no descent left (round-off)
                self.log(it, "sqp", cost, c, d, mu, False)
                status = "converged" if cnorm <= o.c_tol else "stalled"
                break
            trial = x + d
            ct, cc = self.merit(trial)
            actual = phi - ct - rho * _norm(cc)
            if actual < 1e-4 * pred and self.exact:
                corrected = self._second_order(qp_hess, cjac, cc, x, d)
                if corrected is not None:
                    other = x + corrected
                    ct, cc = self.merit(other)
                    soc = phi - ct - rho * _norm(cc)
                    if soc >= 1e-4 * pred:
                        d, actual, trial = corrected, soc, other
            ratio = actual / pred
            if ratio < 1e-4:  # rejected: damp more (a full step: the reweighting's again)
                self.log(it, "sqp", cost, c, d, mu, False)
                if full:
                    full = False
                else:
                    damping.reject()
                continue
            self.log(it, "sqp", cost, c, d, mu, True)
            damping.accept(ratio)
            full = actual <= o.full_from * max(cost, 1e-12)
            if self._room_at is x:  # every row bound is at most |d| nearer
                length = self._fast[1] if self._fast and self._fast[0] is d else _norm(d)
                self._room -= (1.0 + 1e-9) * length + self._room_slack
                self._room_at = trial
            x = trial
            before = cjac
            cost, c, hess, grad, cjac, full_hess = self.model(x)
            full = full and full_hess is not None
            if curve is not None:
                curve.update(d, (cjac - before).T @ lam)
        return self.result(x, status, it)

    def _enter(self, x: np.ndarray, slack) -> np.ndarray | None:
        """A step d (K,) from a start x outside the rows to inside them; None if none is.

        The model's QP step at x (its objective and equations linearised) inside the rows:
        the least step in the identity metric can land far up the objective's valley (a
        round of new rows whose start misses them); else the model's step without the
        equations; else the least step.
        """
        cost, c, hess, grad, cjac, _ = self.model(x)
        qp_hess = _Damping(1e-8).damped(hess, self.eye)
        tries = [(qp_hess, grad, cjac, -c)] if self.exact else []
        tries += [(qp_hess, grad, None, None), (self.eye, np.zeros(self.k), None, None)]
        for h, g, ceq, beq in tries:
            d = self.qp.daqp(h, g, slack, ceq, beq)
            if d is not None:
                return d[0]
        return None

    def _restore(self, x, budget: int, it: int) -> tuple[np.ndarray, bool, int]:
        """Minimise |c|^2 inside the rows (Levenberg-Marquardt): the closest point.

        Returns the point, whether it meets the equations to ``polish_from`` (then the main
        loop goes on from it), and the iterations used.
        """
        cost, c, _, _, cjac, _ = self.model(x)
        damping, used = _Damping(1e-6), 0
        while used < budget:
            used += 1
            mu = damping.mu
            f = float(c @ c)
            if np.sqrt(f) <= self.o.polish_from:
                self.log(it + used, "restoration", cost, c, None, mu, False)
                return x, True, used
            qp_hess = damping.damped(cjac.T @ cjac, self.eye)
            grad = cjac.T @ c
            slack = self._slack_of(x)
            d = self.qp.working_set(qp_hess, grad, None, None, slack)
            if d is None:
                d = self.qp.daqp(qp_hess, grad, slack, None, None)
            if d is None:
                self.log(it + used, "restoration", cost, c, None, mu, False)
                return x, False, used
            d = self._inside(d[0], slack, self.qp.row_values)
            pred = -(2.0 * grad @ d + d @ qp_hess @ d)
            if pred <= self.o.tol * f:
                self.log(it + used, "restoration", cost, c, d, mu, False)
                return x, False, used
            _, c1 = self.merit(x + d)
            ratio = (f - float(c1 @ c1)) / pred
            if ratio < 1e-4:
                self.log(it + used, "restoration", cost, c, d, mu, False)
                damping.reject()
                if damping.mu > 1e6:
                    return x, False, used
                continue
            self.log(it + used, "restoration", cost, c, d, mu, True)
            damping.accept(ratio)
            x = x + d
            cost, c, _, _, cjac, _ = self.model(x)
        return x, False, used

    def _polish(self, x, hess, cjac, c, steps: int = 6):
        """Meet the equations to ``c_tol`` from a stationary x: Newton steps on c alone.

        Once the objective has converged the remaining equation error is removed by minimum-
        norm (in the QP metric) corrections, which converge quadratically, instead of by
        further SQP steps that also slide along the flat valley of the objective. None when
        a correction would leave the rows or it does not converge.
        """
        for _ in range(steps):
            out = self._second_order(hess, cjac, c, x, np.zeros(self.k))
            if out is None:
                return None
            x = x + out
            _, c, _, _, cjac, _ = self.model(x)
            if _norm(c) <= self.o.c_tol:
                return x
        return None

    def _second_order(self, hess, cjac, c1, x, d):
        """The step d plus a second-order correction of the equation residual c(x + d).

        The correction -H^-1 C'(C H^-1 C')^-1 c(x + d) removes the curvature of the
        equations that makes a full SQP step look worse on the merit (the Maratos effect).
        None when it would leave the rows.
        """
        try:
            hc = solve(hess, cjac.T)
            dc = -hc @ solve(cjac @ hc, c1)
        except np.linalg.LinAlgError:
            return None
        out = d + dc
        ax = self.rows @ (x + out)
        tol = self.o.row_tol
        if (ax < self.lower - tol).any() or (ax > self.upper + tol).any():
            return None
        return out

    def _step(self, hess, grad, cjac, c, x):
        """The QP step d and the equation multipliers; None when the QP is infeasible.

        Without equations the QP has only the rows and is always feasible (d = 0 is, the
        iterates being inside the rows).
        """
        ceq, beq = (cjac, -c) if self.exact else (None, None)
        if self._room_at is x and not len(self.qp.active):
            step = self.qp.equality_step(hess, grad, ceq, beq)
            if step is not None:
                self._fast = (step[0], _norm(step[0]))
                if self._fast[1] < self._room:
                    return step  # no row within reach: the QP's solution, every row met
        slack = self._slack_of(x)
        d = self.qp.solve(hess, grad, ceq, beq, slack)
        if d is None:
            return None
        return self._inside(d[0], slack, self.qp.row_values), d[1]

    def _slack_of(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The rows' slack (lower - A x, upper - A x) at x, kept while x stays (rejected steps).

        Also the distance from x to the nearest row bound, ``min_i gap_i / |A_i|``: a step
        shorter than that reaches no row (the iterates are inside them, to ``row_tol``).
        """
        if self._slack_at is not x:
            ax = self.rows @ x
            lo, hi = self.lower - ax, self.upper - ax
            self._slack_at, self._slack = x, (lo, hi)
            gap = np.minimum(hi, -lo)
            gap = gap if self._keep is None else gap[self._keep]
            room = float((gap * self._inv_norm).min()) if len(gap) else math.inf
            self._room_at, self._room = x, (1.0 - 1e-9) * room
            # while the distance lasts, |x + d| <= |x| + room: the round-off of each x + d
            self._room_slack = 1e-14 * (1.0 + _norm(x) + min(room, 1e300))
        return self._slack

    def _inside(self, d: np.ndarray, slack, ad: np.ndarray | None = None) -> np.ndarray:
        """d, shortened if needed (ratio test) so that x + d stays inside the rows.

        The rows are met to ``row_tol``; a QP solution (DAQP's tolerance is ~1e-8) may
        overshoot them by more: it is shortened to reach at most ``overshoot`` past them.
        ``ad`` A d of the QP's working-set solution (``row_values``) when it has one.
        """
        if ad is None:
            ad = self.rows @ d
        elif not len(self.qp.active) and self.o.row_tol <= self.o.overshoot:
            return d  # a working-set solution with no active row meets every row to row_tol
        lo, hi = slack[0] - self.o.overshoot, slack[1] + self.o.overshoot
        over = (ad > hi) | (ad < lo)
        if not over.any():
            return d
        t = np.where(ad[over] > 0, hi[over], lo[over]) / ad[over]
        return d * float(np.clip(np.min(t), 0.0, 1.0))
