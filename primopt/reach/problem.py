"""One reach query as the generic solver's problem, from the reacher's public data.

:class:`ReachData` is what a :class:`primopt.reach.reacher.Reacher` builds once for an arm,
primitives and settings and hands on (a frozen record, read by anyone: no private attribute
of the reacher is read elsewhere); :class:`ReachProblem` states one query (q0, target, prior
mean and optionally an asked end orientation of the hand) in the terms of
:class:`primopt.solvers.ResidualProblem`, its objective that of
:class:`primopt.reach.objective.ReachObjective`; an asked orientation adds its terminal rows
(:class:`primopt.reach.orientation.OrientationRows`) after the hand's position rows; the
clearance rows of obstacles (linear, re-linearised by the reacher) join the limit rows.

May use: numpy, :mod:`primopt.arm`, :mod:`primopt.errors`, :mod:`primopt.solvers`,
:mod:`primopt.reach.kinematics`, :mod:`primopt.reach.objective`,
:mod:`primopt.reach.orientation`, :mod:`primopt.handpose`, :mod:`primopt.reach.path_limits`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from primopt.arm import ArmModel
from primopt.errors import InputError
from primopt.handpose import HandOrientation
from primopt.reach.kinematics import ReachKinematics, ReachModel
from primopt.reach.objective import ReachObjective
from primopt.reach.orientation import OrientationRows
from primopt.reach.path_limits import PathRows
from primopt.solvers import Model, ResidualProblem


def joined_rows(
    rows: tuple[np.ndarray, np.ndarray, np.ndarray], more: tuple[np.ndarray, ...] | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Linear rows on the weights (A, lower, upper) with ``more`` rows after them.

    ``more`` is (A, lower, upper), or (A, lower) for rows bounded below only (the clearance
    rows), or None (``rows`` as they are).
    """
    if more is None:
        return rows
    a, lower = more[:2]
    upper = more[2] if len(more) == 3 else np.full(len(lower), np.inf)
    return (
        np.vstack([rows[0], a]),
        np.concatenate([rows[1], lower]),
        np.concatenate([rows[2], upper]),
    )


@dataclass(frozen=True, eq=False)
class ReachData:
    """The data of a reacher's queries: the arm, the primitives block, the objective, limits.

    Attributes
    ----------
    arm
        The arm model (n joints).
    objective
        The objective's terms (kind, eps, reference, minimum-jerk profile, prior scale).
    exact_target
        Whether f(q_J) = H_f is an equation (then the last sample is not in the GN model).
    phi
        The first K primitives per sample, shape (J, n, K), rad: d q_j / d alpha.
    basis
        The same, shape (K, n J), joint-major: ``alpha @ basis`` is the displacement.
    mean
        The primitives' mean displacement from q1, shape (J, n), rad.
    block_weights
        Each sample's weight in the GN model, shape (J,) (the last 0 with ``exact_target``).
    rows
        The joint limits at the samples that move with the weights as rows on them, shape
        (n S, K); row ``i n + h`` is joint h at the reacher's ``row_samples[i]`` (samples
        2..J; 3..J-2 and J for primitives from rest to rest, whose sample 2 is the start and
        J - 1 the end).
    row_lower, row_upper
        Their bounds before the start posture is subtracted, shape (n S,), rad (imposed
        inside the arm's limits by the reacher's margin).
    joint_range
        A narrower range of the joints the rows also keep, (n, 2) rad
        (:class:`primopt.reach.joint_range.JointRange`), widened per query to include the
        start posture; None: the arm's limits alone.
    range_row_lower, range_row_upper
        The range's bounds as rows (as ``row_lower``, ``row_upper``); None without a range.
    path
        The limits on the spline export runs through the samples (:class:`PathRows`: the
        position limits between samples, the velocity limits at a query's duration), rows
        after the sample rows (:meth:`path_rows`); None: none.
    speed_limits
        Whether the velocity rows of :attr:`path` are bounded (False: left unbounded, the
        same rows; a reacher that answers without them to say why an answer is not ``ok``).
    points
        The compiled hand (and its Jacobian) at the J samples; None for an Ipopt reacher.
    model
        The compiled Gauss-Newton model (its buffers hold one query at a time); None for an
        Ipopt reacher.
    """

    arm: ArmModel
    objective: ReachObjective
    exact_target: bool
    phi: np.ndarray
    basis: np.ndarray
    mean: np.ndarray
    block_weights: np.ndarray
    rows: np.ndarray
    row_lower: np.ndarray
    row_upper: np.ndarray
    points: ReachKinematics | None = None
    model: ReachModel | None = None
    joint_range: np.ndarray | None = None
    range_row_lower: np.ndarray | None = None
    range_row_upper: np.ndarray | None = None
    path: PathRows | None = None
    speed_limits: bool = True

    @property
    def size(self) -> int:
        """K, the number of weights."""
        return self.phi.shape[2]

    @property
    def equalities(self) -> int:
        """E, the number of terminal equations (3 with ``exact_target``, else 0)."""
        return 3 if self.exact_target else 0

    def limit_rows(self, q0: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The joint limits at the row samples for start ``q0`` (n,) rad: (A, lower, upper).

        ``lower <= A alpha <= upper`` (A (n S, K), bounds in rad); with a
        :attr:`joint_range`, the tighter of the arm's limits and the range widened to ``q0``.
        """
        n = self.arm.n
        lower, upper = self.row_lower.reshape(-1, n), self.row_upper.reshape(-1, n)
        if self.joint_range is not None:
            below = np.minimum(q0 - self.joint_range[:, 0], 0.0)  # a start outside: widened
            above = np.maximum(q0 - self.joint_range[:, 1], 0.0)
            lower = np.maximum(lower, self.range_row_lower.reshape(-1, n) + below)
            upper = np.minimum(upper, self.range_row_upper.reshape(-1, n) + above)
        return self.rows, (lower - q0).reshape(-1), (upper - q0).reshape(-1)

    def end_bounds(self, q0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The box (lower (n,), upper (n,)) rad of the end posture for start ``q0`` (n,) rad.

        :meth:`limit_rows`' bounds of the last sample (the last row sample), as postures.
        """
        n = self.arm.n
        _, lower, upper = self.limit_rows(q0)
        end = q0 + self.mean[-1]
        return lower[-n:] + end, upper[-n:] + end

    def path_rows(
        self, q0: np.ndarray, duration: float | None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`limit_rows` and then :attr:`path`'s rows for a movement of ``duration`` s.

        ``duration`` None (or :attr:`speed_limits` off): the velocity rows unbounded.
        """
        rows = self.limit_rows(q0)
        if self.path is None:
            return rows
        speed = duration if self.speed_limits else None
        return joined_rows(rows, (self.path.rows, *self.path.bounds(q0, speed)))


class ReachProblem(ResidualProblem):
    """One reach query as a :class:`~primopt.solvers.ResidualProblem`.

    Residual blocks r_j = f(q_j(alpha)) - g_j, j = 1..J (m), weighted 1 except the last when
    ``exact_target`` (it is the equation f(q_J) = H_f instead); loss ``norm`` (the paper's)
    or ``squared``; rows: the joint limits at the samples that move, shifted by q0; prior:
    the learned weight prior ``w (alpha_k - m_k)^2 / v_k``. With an asked ``orientation``, its
    terminal rows c_o(q_J) = 0 (3 or 2, :mod:`primopt.reach.orientation`) follow the
    position's in c.

    Parameters
    ----------
    data
        The reacher's data (:attr:`primopt.reach.reacher.Reacher.data`, with its compiled
        parts: a Gauss-Newton reacher's).
    q0
        Start posture, shape (n,), rad.
    target
        Hand target, shape (3,), m.
    prior_mean
        The prior mean m of the query, shape (K,); None without a prior.
    orientation
        The asked end orientation of the hand, or None.
    rows
        Its terminal rows for this arm (of its kind), built once by the reacher; needed with
        ``orientation``.
    clearance
        The clearance rows (A (R, K), lower (R,)) m, ``A alpha >= lower``
        (:class:`primopt.reach.clearance.ClearanceRows`), after the limit rows; or None.
    duration
        The movement's duration (s), that of the velocity rows of ``data.path``
        (:meth:`ReachData.path_rows`); None: those rows unbounded.
    extra_rows
        More linear rows on the weights after the joint limits' (A, lower, upper): a
        standing robot's CoM margins linearised
        (:meth:`primopt.balance.rows.BalanceRows.linear_rows`) and its ZMP margins
        (:meth:`primopt.balance.standing.StandingBalance.zmp_linear_rows`), or None.
    """

    def __init__(
        self,
        data: ReachData,
        q0: np.ndarray,
        target: np.ndarray,
        prior_mean: np.ndarray | None,
        orientation: HandOrientation | None = None,
        rows: OrientationRows | None = None,
        clearance: tuple[np.ndarray, np.ndarray] | None = None,
        extra_rows: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
        duration: float | None = None,
    ) -> None:
        if data.points is None or data.model is None:
            raise InputError("data", "without its compiled parts", "a Gauss-Newton reacher's")
        objective = data.objective
        self.size, self.eps = data.size, objective.eps
        self.loss = objective.loss
        self.equalities = self._position_rows = data.equalities
        self._pose: tuple[OrientationRows, np.ndarray] | None = None
        self._pose_at: tuple[bytes, tuple[np.ndarray, np.ndarray]] | None = None
        if orientation is not None:
            if rows is None or rows.kind != orientation.kind:
                raise InputError("rows", rows, f"the {orientation.kind} rows of the arm")
            self._pose = (rows, orientation.parameters)
            self.equalities += orientation.rows
        limits = joined_rows(data.path_rows(q0, duration), clearance)
        self.rows, self.lower, self.upper = joined_rows(limits, extra_rows)
        self.block_weights = data.block_weights
        self.prior = objective.quadratic_prior(prior_mean)
        self._points, self._basis, self._phi = data.points, data.basis, data.phi
        self._n = data.arm.n
        self._compiled, self._mean = data.model, prior_mean
        self.start = data.mean + q0  # (J, n)
        if objective.reference == "prior":
            h_m = self._points.tip(self.postures(prior_mean))
            self.ref = objective.reference_path(h_m, h_m[-1], target)  # (J, 3)
        else:
            h1 = data.arm.hand(q0)
            self.ref = objective.reference_path(h1, h1, target)

    def postures(self, x: np.ndarray) -> np.ndarray:
        """The joint path (J, n) rad of weights x (K,)."""
        return self.start + (x @ self._basis).reshape(self._n, -1).T

    def residuals(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Hand minus reference (J, 3) m, and c (E,) (its last row, then the orientation rows)."""
        res = self._points.tip(self.postures(x)) - self.ref
        return res, self._with_pose(x, res[-1, : self._position_rows].copy())

    def jacobians(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Residuals (J, 3) m, their Jacobian (J, 3, K), c (E,) and its Jacobian (E, K)."""
        n, phi, e = self._n, self._phi, self._position_rows
        out = self._points.full(self.postures(x))
        res = out[:, :3] - self.ref
        jac = out[:, 3 : 3 + 3 * n].reshape(len(phi), n, 3).transpose(0, 2, 1)  # (J, 3, n)
        jr = jac @ phi  # (J, 3, K): d r_j / d alpha
        c, cjac = self._with_pose(x, res[-1, :e].copy(), jr[-1, :e].copy())
        return res, jr, c, cjac

    def end_posture(self, x: np.ndarray) -> np.ndarray:
        """The last posture q_J (n,) rad of weights x (K,)."""
        return self.start[-1] + self._phi[-1] @ x

    def _with_pose(self, x: np.ndarray, c: np.ndarray, cjac: np.ndarray | None = None):
        """The equations c (and their Jacobian) with the orientation rows after the position's."""
        if self._pose is None:
            return c if cjac is None else (c, cjac)
        rows, parameters = self._pose
        key = x.tobytes()
        if self._pose_at is None or self._pose_at[0] != key:  # the merit's x, then the model's
            self._pose_at = (key, rows.values(self.end_posture(x), parameters))
        c_o, jac_o = self._pose_at[1]
        c = np.concatenate([c, c_o])
        return c if cjac is None else (c, np.vstack([cjac, jac_o @ self._phi[-1]]))

    def _loaded(self) -> ReachModel:
        """The compiled model, holding this query's data."""
        if self._compiled.owner is not self:
            self._compiled.load(self, self.start, self.ref, self._mean)
        return self._compiled

    def objective(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        """The objective and c (E,) at x, from the compiled model (kept for :meth:`model`)."""
        f, c = self._loaded().objective(x)
        return f, self._with_pose(x, c[: self._position_rows])

    def model(self, x: np.ndarray) -> Model:
        """The Gauss-Newton model at x from the compiled call (J'WJ + P = A'A + P)."""
        f, c, cjac, grad, hess, full = self._loaded().model(x)
        e = self._position_rows
        c, cjac = self._with_pose(x, c[:e], cjac[:e])
        return Model(f, c, hess, grad, cjac, full)
