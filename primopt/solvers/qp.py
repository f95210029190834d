"""The convex QP of a Gauss-Newton step, warm-started from the previous step's active rows.

    minimize    1/2 d' H d + g' d
    subject to  C d = b                   (E equations, E may be 0)
                lo <= A d <= hi           (M linear rows)

H (K, K) positive definite. :meth:`BoundedQP.solve` first tries the working set of the
previous solve (a few KKT solves, adding the most violated row or dropping a row of
wrong-signed multiplier) and accepts its solution only when every KKT condition holds;
otherwise DAQP (the dual active-set solver, through its own package) solves it over all rows.

May use: numpy, daqp, the standard library.
"""

from __future__ import annotations

import daqp as daqp_qp
import numpy as np

try:  # the LAPACK gesv gufunc behind np.linalg.solve, without its ~7 us of checks
    from numpy.linalg import _umath_linalg

    _GESV = (_umath_linalg.solve1, _umath_linalg.solve)
except (ImportError, AttributeError):  # pragma: no cover - another numpy layout
    _GESV = None


def solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.linalg.solve(a, b)`` for a float (m, m) a and (m,) or (m, r) b: the same call.

    Raises ``np.linalg.LinAlgError`` for a singular a, as ``np.linalg.solve``.
    """
    if _GESV is None:
        return np.linalg.solve(a, b)
    try:
        with np.errstate(invalid="raise", over="ignore", divide="ignore", under="ignore"):
            return _GESV[b.ndim - 1](a, b, signature="dd->d")
    except FloatingPointError as exc:
        raise np.linalg.LinAlgError("Singular matrix") from exc


class BoundedQP:
    """The QPs of one solve over fixed rows A (M, K) with E equations.

    Parameters
    ----------
    rows
        A, shape (M, K).
    equalities
        E, the number of equations of every QP (0 for none).
    row_tol
        Feasibility tolerance of a working-set solution on the rows (A's unit).
    daqp
        A :class:`DenseDAQP` for H (K, K) and constraints (E + M, K) (built once, shared
        by the solves of one problem shape).
    """

    def __init__(self, rows: np.ndarray, equalities: int, row_tol: float, daqp) -> None:
        self.rows, self.equalities, self.row_tol, self.daqp_solver = rows, equalities, row_tol, daqp
        self.k = rows.shape[1]
        self.active = np.zeros(0, dtype=int)  # working set of rows
        self.side = np.zeros(0)  # +1 upper, -1 lower
        #: A d of the last working-set solution (None after a DAQP one): its caller's ratio
        #: test reuses it instead of computing the same product again
        self.row_values: np.ndarray | None = None
        self._kkt_key: tuple | None = None  # the working set the KKT buffers hold
        self._kkt, self._rhs = np.zeros((0, 0)), np.zeros(0)

    def solve(self, hess, grad, ceq, beq, slack):
        """(d, equality multipliers) of the QP, or None when it is infeasible.

        ``ceq``/``beq`` None: no equations; ``slack`` the pair (lo, hi) of the rows' bounds.
        A DAQP solution is refined on its active set (its tolerance is ~1e-8) when that works.
        """
        d = self.working_set(hess, grad, ceq, beq, slack)
        if d is None:
            self.row_values = None
            d = self.daqp(hess, grad, slack, ceq, beq)
            if d is None:
                return None
            d = self.working_set(hess, grad, ceq, beq, slack, tries=1) or d
        return d

    def working_set(self, hess, grad, ceq, beq, slack, tries: int = 6):
        """The QP solution from the previous active rows, if its KKT conditions hold.

        Each try solves the equality-constrained QP of the working set (the equations and the
        active rows at their bounds) by its KKT system, then adds the most violated row or
        drops the active row of wrong-signed multiplier; the first solution that satisfies
        every row and every sign is the QP's (it is convex). None after ``tries``.
        """
        rows = self.rows
        slack_lo, slack_hi = slack
        active, side = self.active, self.side
        neq = 0 if ceq is None else ceq.shape[0]
        for _ in range(tries):
            sol = self._kkt_solve(hess, grad, ceq, beq, slack, active, side)
            if sol is None:
                return None
            d, lam = sol
            ad = rows @ d
            viol = np.maximum(ad - slack_hi, slack_lo - ad)
            if len(active):
                viol[active] = 0.0
            worst = int(viol.argmax())
            if not viol[worst] <= self.row_tol:  # also catches NaN
                if not np.isfinite(viol[worst]):
                    return None
                active = np.append(active, worst)
                side = np.append(side, 1.0 if ad[worst] > slack_hi[worst] else -1.0)
                continue
            if len(active):
                sign = lam[neq:] * side
                drop = int(sign.argmin())
                if sign[drop] < -1e-12 * (1.0 + float(abs(grad).max())):
                    active, side = np.delete(active, drop), np.delete(side, drop)
                    continue
            self.active, self.side, self.row_values = active, side, ad
            return d, lam[:neq]
        return None

    def equality_step(self, hess, grad, ceq, beq):
        """(d, equality multipliers) of the QP without its rows; None when singular.

        The working set's first try when no row is active, for a caller that knows no row
        is within reach of the step.
        """
        return self._kkt_solve(hess, grad, ceq, beq, None, self.active[:0], self.side[:0])

    def _kkt_solve(self, hess, grad, ceq, beq, slack, active, side):
        """(d, multipliers) of the KKT system of working set ``active``; None when singular."""
        k = self.k
        neq = 0 if ceq is None else ceq.shape[0]
        kkt, rhs = self._system(active, neq)
        kkt[:k, :k] = hess
        np.negative(grad, out=rhs[:k])
        if neq:
            kkt[k : k + neq, :k] = ceq
            kkt[:k, k : k + neq] = ceq.T
            rhs[k : k + neq] = beq
        if len(active):
            rhs[k + neq :] = np.where(side > 0, slack[1][active], slack[0][active])
        try:
            sol = solve(kkt, rhs)
        except np.linalg.LinAlgError:
            return None
        return sol[:k], sol[k:]

    def _system(self, active: np.ndarray, neq: int) -> tuple[np.ndarray, np.ndarray]:
        """The KKT matrix and right-hand side buffers of working set ``active``.

        The rows' blocks (A_w and A_w') are written when the working set changes; the
        caller writes the Hessian, the equations and the right-hand side.
        """
        key = (neq, active.tobytes())
        if self._kkt_key != key:
            k, m = self.k, neq + len(active)
            kkt = np.zeros((k + m, k + m))
            if len(active):
                block = self.rows[active]
                kkt[k + neq :, :k] = block
                kkt[:k, k + neq :] = block.T
            self._kkt_key, self._kkt, self._rhs = key, kkt, np.zeros(k + m)
        return self._kkt, self._rhs

    def daqp(self, hess, grad, slack, ceq, beq):
        """The QP solution by DAQP over all rows (None when the QP is infeasible).

        Its active rows become the working set of the next solve.
        """
        e = self.equalities
        self.row_values = None
        out = self.daqp_solver.solve(hess, grad, self.rows, ceq, beq, slack)
        if out is None:
            return None
        d, lam = out
        on = np.flatnonzero(lam[e:] != 0.0)
        self.active, self.side = on, np.sign(lam[e:][on])
        return d, lam[:e]


class DenseDAQP:
    """DAQP for dense H (k, k) and constraints (E + M, k): the E equations over the rows A.

    Called through the daqp package on numpy arrays (CasADi's ``conic`` of the same solver
    spent longer converting the bounds and multipliers than DAQP solving: the p95 tail of
    ``docs/benchmarks.md``), the constraints stacked into one buffer kept across calls.
    """

    def __init__(self, k: int, constraints: int) -> None:
        self.k, self.constraints = k, constraints
        self._stacked = np.zeros((constraints, k))  # C over A, written per call

    def solve(self, hess, grad, rows, ceq, beq, slack):
        """(x, multipliers (E + M,)) of the QP, or None when DAQP finds no solution.

        min 1/2 x'Hx + g'x s.t. C x = b (``ceq``/``beq``; None: the E rows left free) and
        ``slack[0] <= A x <= slack[1]``. A multiplier is positive on an active upper bound,
        negative on a lower one.
        """
        e = self.constraints - rows.shape[0]
        self._stacked[:e], self._stacked[e:] = (0.0 if ceq is None else ceq), rows
        free = np.full(e, np.inf)
        lower = np.concatenate([-free if ceq is None else beq, slack[0]])
        upper = np.concatenate([free if ceq is None else beq, slack[1]])
        sense = np.zeros(self.constraints, dtype=np.int32)
        if ceq is not None:
            sense[:e] = 5  # DAQP's equality constraint
        x, _, flag, info = daqp_qp.solve(hess, grad, self._stacked, upper, lower, sense)
        if flag < 1:
            return None
        return np.asarray(x, dtype=float), np.asarray(info["lam"], dtype=float)
