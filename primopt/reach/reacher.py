"""Reach queries: new movements as weighted sums of primitives (the paper's section IV).

For a start posture q1 and a hand target H_f, find the weights alpha (K) of the movement
``q_hj = q_h1 + sum_k alpha_k phi^k_hj`` whose hand path f(q_j) follows the minimum-jerk
straight path g(tau_j) from H_1 = f(q_1) to H_f, under the joint limits at every sample:

    minimize  E = sum_j sqrt(|f(q_j) - g(tau_j)|^2 + eps^2)   (the paper's Eq. 5, smoothed)
          or  E = sum_j |f(q_j) - g(tau_j)|^2                  (the squared form)
    s.t.      lower <= q_j <= upper (6(J-1) rows, linear in alpha; 6(J-3) from rest to rest)
              f(q_J) = H_f                                     (optional, ``exact_target``)

Two solvers, from the weights of the nearest database task:

``gn`` (default)
    A constrained Gauss-Newton (SQP) loop. Each iteration linearises the residuals
    r_j = f(q_j) - g_j and the terminal constraint and solves the convex QP
    ``min 1/2 d'(J'WJ + mu I)d + (J'Wr)'d  s.t.  C d = -c,  A(alpha + d) in [lower, upper]``,
    W = 2 I for the squared objective and the iteratively reweighted least-squares weights
    ``1/sqrt(|r_j|^2 + eps^2)`` (the Gauss-Newton of the sum of norms) for the paper's; near
    a solution (an accepted step's decrease below 1 % of E) the distances' own curvature
    replaces that majoriser (J'(I - r r'/e^2)J / e: smaller along each residual), which ends
    the reweighting's linear tail (the iterations saved: docs/benchmarks.md). The
    step is accepted on the ratio of actual to predicted decrease of the merit
    ``E + rho |c|`` (with a second-order correction of c against the Maratos effect), and
    ``mu`` (Levenberg damping, Nielsen's update) adapts to it. The limits are linear in alpha,
    so every iterate stays inside them. The QP is solved by a working-set KKT solve warm-
    started from the previous iteration's active limit rows, accepted only when its KKT
    conditions hold (every row feasible, every multiplier of the right sign); otherwise by
    DAQP (the dual active-set solver, its own package). Once the objective is stationary the
    remaining terminal error is removed by Newton steps on c alone. When the terminal
    linearisation cannot be met inside the limits, a restoration phase minimises |c|^2 inside
    the limits: if it cannot reach the target the result (the closest found) is
    ``infeasible``. Each iterate's Gauss-Newton model (the hand and its Jacobian at the J
    samples, the weights W, objective, gradient, terminal residual and the rows whose A'A is
    J'WJ) is one call of CasADi-generated C compiled once and called
    through ctypes (:class:`primopt.reach.kinematics.ReachModel`). The solver is
    generic (:mod:`primopt.solvers`): the reacher states the problem
    (:class:`primopt.reach.problem.ReachProblem`, from its public :class:`ReachData`) and
    reads the solver's result.

    The objective is flat along the arm's self-motions (J'WJ is badly conditioned,
    docs/benchmarks.md), so both solvers need many iterations to converge tightly;
    ``gn_tol`` sets where GN stops. The objective is not convex: from the same warm start GN
    and Ipopt usually end at the same optimum but sometimes at different ones (either may be
    the better).
``ipopt``
    The same NLP solved by Ipopt with its exact Hessian (the reference the tests check GN
    against; slower than GN, docs/benchmarks.md):
    :mod:`primopt.reach.ipopt` builds it (the
    Hessian from the linear structure q(alpha), compiled functions, the limit rows in rounds
    of a working set). ``iterations`` counts Ipopt's over all rounds.

The objective's terms are written once in :mod:`primopt.reach.objective`; the GN model
(:mod:`primopt.reach.kinematics`) and the Ipopt NLP (:mod:`primopt.reach.ipopt`) are derived
from them.

A query may also ask for the hand's end orientation (:class:`HandOrientation`: a whole
rotation, or an approach direction of the tip's z axis): its rows c_o(q_J) = 0
(:mod:`primopt.handpose`) join the terminal equations of both solvers, after a
pre-check by inverse kinematics that refuses at once (an :class:`~primopt.errors.InputError`)
a pose the arm cannot take inside its limits; an answer is ``ok`` only when pinocchio's forward
kinematics of its end posture is within the asked tolerance of the orientation. The path
objective stays the hand position's: the orientation is constrained at the end only
(docs/reach.md).

A query may also ask the whole arm to keep a clearance from a scene's obstacles and from the
robot's own body (:class:`AskedClearance`): linear rows on the weights, re-linearised in
rounds, join the limit rows of both solvers (:mod:`primopt.reach.clearance`); rounds that end
not ``ok`` are tried again from source movements whose own path keeps the clearance
(:meth:`Reacher.detour_starts`); an answer is
``ok`` only when coal's distances on a dense resampling of it keep the clearance. The rounds
and the detour starts are in :mod:`primopt.reach.rounds`.

A standing robot's balance (:attr:`ReachSettings.balance_margin`, :mod:`primopt.balance`):
the whole robot's CoM margins to its feet's support polygon ``m(q_j) >= M`` at samples
2..J (a start posture below M is refused) and, for a query with its duration, the
zero-moment point's ``m_z(q_p, qd_p, qdd_p) >= M`` along the spline export executes through
the samples, at the check's points (:meth:`StandingBalance.reach_maps`: its angles, velocities
and accelerations linear in the samples, so in the weights). The
Ipopt path imposes them as nonlinear rows; the Gauss-Newton path as linear rows on the
weights, the margins linearised at the warm start, then again at the answer while an
answer's margins fall short or its solve stopped at :data:`ROUND_MAX_ITER` iterations (at
most :data:`BALANCE_ROUNDS` solves, each from the last answer, the last one without that
limit). Before any solve, inverse kinematics with the CoM rows refuses a target that no
posture inside the limits reaches with the margin (:meth:`Reacher.require_balanced`). An
answer is ``ok`` only if pinocchio's ``centerOfMass`` of the full model keeps the margin at
every sample (``com_margin_m``), and, over its duration (given, or
:meth:`Reacher.check_balance` once known), if its zero-moment point stays inside the
polygon (``zmp_margin_m``; docs/balance.md).

The path a robot runs is the spline through the samples (:mod:`primopt.jointpath`): its
joint position limits between samples and, for a query with its duration, the URDF's joint
velocity limits join the limit rows of both solvers (:class:`PathRows`: linear rows on the
Bernstein coefficients of its pieces, exact bounds of the continuous path). An answer is
``ok`` only if the spline's own extrema keep them (:func:`path_check`, JSON ``velocity_*``,
``path_limit_margin_rad``); one that cannot keep the velocity limits at its duration is
``infeasible`` with a ``limits_failure`` naming the joint, its speed, its limit and the
shortest duration that would hold (:meth:`Reacher._why_not`).

A narrower joint range (:attr:`ReachSettings.joint_range`, :mod:`primopt.reach.joint_range`:
for a human model the range the recorded people used) joins the limit rows of both solvers;
a query the usual starts do not answer ``ok`` inside it is solved again from a start ending
on the target inside it (:meth:`Reacher.range_start`, by inverse kinematics in the box),
then inside it widened (the same starts), then within the arm's limits alone.

A least path ratio (:attr:`ReachSettings.path_ratio_floor`, :mod:`primopt.reach.floor`: for
a human model the recorded people's 10 % at the reach's distance): an ``ok`` answer whose hand
path is shorter than it is solved again from itself with the floor's row linearised at it,
in rounds, and the last ``ok`` answer kept.

A reacher is built with :class:`ReachSettings` (:mod:`primopt.reach.settings`) and answers
with :class:`ReachResult` (:mod:`primopt.reach.result`, which also says which of two answers
is kept); both are served from here too.

May use: casadi, numpy, :mod:`primopt.solvers`, :mod:`primopt.scene`,
:mod:`primopt.reach.clearance`, :mod:`primopt.reach.capsules`, :mod:`primopt.reach.kinematics`,
:mod:`primopt.reach.ipopt`, :mod:`primopt.reach.objective`, :mod:`primopt.reach.problem`,
:mod:`primopt.reach.path_limits`,
:mod:`primopt.reach.orientation`, :mod:`primopt.handpose`, :mod:`primopt.reach.defaults`,
:mod:`primopt.reach.prior`, :mod:`primopt.reach.likeness`, :mod:`primopt.tasks.placement`,
:mod:`primopt.reach.joint_range`, :mod:`primopt.reach.pace`, :mod:`primopt.reach.bow`,
:mod:`primopt.reach.floor`, :mod:`primopt.reach.settings`, :mod:`primopt.reach.result`,
:mod:`primopt.reach.rounds` (the clearance rounds), :mod:`primopt.ik` (the joint range's start),
:mod:`primopt.balance` (the CoM and ZMP rows, their check, the pre-check),
:mod:`primopt.arm`, :mod:`primopt.primitives`, :mod:`primopt.metrics`, :mod:`primopt.movement`,
:mod:`primopt.errors`.
"""

from __future__ import annotations

import copy
import functools
import time
from dataclasses import replace

import casadi as ca
import numpy as np

from primopt.arm import ArmModel, layouts_agree
from primopt.balance.check import MARGIN_TOL_M, com_margin
from primopt.balance.standing import StandingBalance
from primopt.errors import DatabaseError, InputError
from primopt.handpose import HandOrientation, orientation_error, require_pose
from primopt.ik import reachable
from primopt.metrics import min_jerk_profile
from primopt.movement import CONVERGED_STATUSES, as_vector, check_duration
from primopt.primitives import Primitives
from primopt.reach import rounds
from primopt.reach.bow import PathBow
from primopt.reach.capsules import CapsuleKinematics
from primopt.reach.clearance import MAX_ROWS as CLEARANCE_MAX_ROWS
from primopt.reach.clearance import AskedClearance
from primopt.reach.defaults import PRIOR_WEIGHTS
from primopt.reach.floor import ROUNDS as FLOOR_ROUNDS
from primopt.reach.floor import RatioFloor
from primopt.reach.ipopt import ReachNLP
from primopt.reach.joint_range import WIDER_MARGIN_RAD
from primopt.reach.kinematics import ReachKinematics, ReachModel
from primopt.reach.likeness import LikenessRanges, report
from primopt.reach.objective import OBJECTIVES, REFERENCES, ReachObjective
from primopt.reach.orientation import OrientationRows
from primopt.reach.pace import Pace
from primopt.reach.path_limits import PathRows, path_check
from primopt.reach.prior import DEFAULT_SCALES, WeightPrior
from primopt.reach.problem import ReachData, ReachProblem, joined_rows
from primopt.reach.result import ReachResult
from primopt.reach.result import better as _better
from primopt.reach.rounds import DETOUR_CANDIDATES as DETOUR_CANDIDATES
from primopt.reach.rounds import DETOUR_PROGRESS as DETOUR_PROGRESS
from primopt.reach.rounds import SCENES_KEPT as SCENES_KEPT
from primopt.reach.rounds import QueryClearance
from primopt.reach.settings import PRIORS, SOLVERS, ReachSettings
from primopt.scene.bodies import ArmBodies
from primopt.solvers import CONVERGED, UNREACHABLE, GaussNewton, GaussNewtonOptions
from primopt.tasks.placement import unreachable

__all__ = [
    "OBJECTIVES",
    "PRIORS",
    "HandOrientation",
    "PRIOR_WEIGHTS",
    "REFERENCES",
    "SOLVERS",
    "ReachData",
    "ReachProblem",
    "ReachResult",
    "ReachSettings",
    "Reacher",
]

#: Gauss-Newton solves of a balanced query at most (the CoM margins linearised anew each).
BALANCE_ROUNDS = 4
#: Iteration limit of a balanced query's Gauss-Newton solves but the last: rows linearised
#: far from the answer are linearised again sooner (docs/benchmarks.md).
ROUND_MAX_ITER = 100

#: Random postures inside the end posture's box (a fixed seed) that seed the inverse
#: kinematics of :meth:`Reacher.range_start`, after the starts' end postures, q0 and its middle.
RANGE_IK_SEEDS = 6

#: Joint limits are imposed this far inside (rad), so that a converged result never has a
#: negative margin after a solver's constraint tolerance.
_INSIDE = 1e-7


class Reacher:
    """Builds the reach problem once for an arm, a primitives set and settings; answers queries.

    Parameters
    ----------
    arm
        The arm model; its joint layout must be the primitives' (names or roles, order and
        count, :func:`primopt.arm.layouts_agree`); another URDF of that layout (another
        person's arm, another robot) is accepted.
    primitives
        Whole-trajectory primitives (not ``per_joint``).
    settings
        K, objective, terminal constraint, solver.
    prior
        A weight prior of K weights already fitted to ``primitives`` (e.g. with their groups,
        :meth:`WeightPrior.fit`), used instead of fitting one with the settings' scales.
    """

    def __init__(
        self,
        arm: ArmModel,
        primitives: Primitives,
        settings: ReachSettings | None = None,
        prior: WeightPrior | None = None,
    ) -> None:
        settings = settings or ReachSettings()
        if primitives.per_joint:
            raise InputError("primitives", "per_joint", "whole-trajectory primitives")
        _check_layout(arm, primitives)
        if settings.k > primitives.k_max:
            raise InputError("k", settings.k, f"a number of primitives in [1, {primitives.k_max}]")
        if primitives.phi.shape[1] != arm.n:
            raise InputError("primitives", primitives.phi.shape[1], f"{arm.n} joints")
        if settings.joint_range is not None and len(settings.joint_range) != arm.n:
            raise InputError("joint_range", len(settings.joint_range), f"{arm.n} joints")
        self.arm, self.primitives, self.settings = arm, primitives, settings
        self.prior = None
        if settings.prior == "task":
            scales = settings.prior_scales or DEFAULT_SCALES
            groups = primitives.groups if settings.start_offset else None
            self.prior = prior or WeightPrior.fit(primitives, settings.k, scales, groups)
        #: w / v_k (K,) of the prior's term ``sum_k w (alpha_k - m_k)^2 / v_k``; None without
        self.prior_scale = (
            None if self.prior is None else settings.prior_weight / self.prior.variance
        )
        margin = settings.balance_margin
        #: The standing robot's balance asked of every answer, or None.
        self.balance = None if margin is None else StandingBalance(arm, margin)
        self._build()

    # ------------------------------------------------------------------------------ building
    def _build(self) -> None:
        arm, p, s = self.arm, self.primitives, self.settings
        k, n, j = s.k, arm.n, p.samples
        # the first sample of every primitive (and of the mean) is a displacement from q1,
        # zero up to the PCA's round-off (~1e-14 rad): made exactly zero, so that a start on
        # a joint limit is not a violation of it; primitives from rest to rest also have a
        # zero first and last step (primopt.rest), made exact the same way
        phi, mean = p.phi[:k].copy(), p.mean.copy()
        if np.max(np.abs(phi[:, :, 0]), initial=0.0) < 1e-9 and np.max(np.abs(mean[:, 0])) < 1e-9:
            phi[:, :, 0], mean[:, 0] = 0.0, 0.0
        if p.rest_to_rest:
            ends = np.concatenate([phi, mean[None]])[:, :, [1, -1]]
            step = float(np.max(np.abs(ends - np.concatenate([phi, mean[None]])[:, :, [0, -2]])))
            if step > 1e-9:
                raise DatabaseError(
                    f"primitives marked rest_to_rest have a first or last step of {step:.3g} "
                    "rad (at most 1e-9 when they start and end at rest): a corrupt file"
                )
            phi[:, :, 1], mean[:, 1] = phi[:, :, 0], mean[:, 0]
            phi[:, :, -2], mean[:, -2] = phi[:, :, -1], mean[:, -1]
        self._phi_k, self._mean_k = phi, mean
        #: The samples (0-based) whose joint limits are rows on the weights: every one but
        #: the start (q1 itself) and, for primitives from rest to rest, its copy at sample 2
        #: and the copy of the last posture at sample J - 1.
        self.row_samples = np.r_[2 : j - 2, j - 1] if p.rest_to_rest else np.arange(1, j)
        #: The objective's terms, from which the GN model and the Ipopt NLP are derived.
        self.objective = ReachObjective(
            s.objective,
            s.eps,
            min_jerk_profile(np.linspace(0.0, 1.0, j)),
            s.reference,
            self.prior_scale,
            s.reference_bow,
            None if s.reference_timing is None else Pace(s.reference_timing).at(j),
            None if s.reference_ratio is None else PathBow.of_parameters(s.reference_ratio),
        )
        alpha = ca.SX.sym("alpha", k)
        par = ca.SX.sym("p", n + 3 + (0 if self.prior is None else k))
        q, ref = self._path(alpha, par)
        hand = arm.fk.map(j)(q)  # (3, J)
        self._trajectory = ca.Function("trajectory", [alpha, par], [q.T, hand.T, ref.T])
        #: The least path ratio's rows (:class:`RatioFloor`), or None.
        self.floor = None
        if s.path_ratio_floor is not None:
            path = lambda a, x: arm.fk.map(j)(self._path(a, x)[0])  # noqa: E731
            floor = PathBow.of_parameters(s.path_ratio_floor)
            self.floor = RatioFloor(floor, path, k, par.size1())
        # joint limits at the row samples: row i n + h is joint h at row_samples[i], linear
        # in alpha; the bounds of a query subtract q1
        moving = self.row_samples
        rows = np.ascontiguousarray(phi[:, :, moving].transpose(2, 1, 0).reshape(-1, k))
        mean_rows = mean[:, moving].T.reshape(-1)
        mask = np.ones(j)
        if s.exact_target:
            mask[-1] = 0.0  # the last residual is the constraint, not part of the GN model
        data = ReachData(
            arm=arm,
            objective=self.objective,
            exact_target=s.exact_target,
            phi=np.ascontiguousarray(phi.transpose(2, 1, 0)),  # (J, n, K)
            basis=np.ascontiguousarray(phi.reshape(k, n * j)),  # alpha @ -> (n*J)
            mean=np.ascontiguousarray(mean.T),  # (J, n)
            block_weights=mask,
            rows=rows,
            row_lower=np.tile(arm.lower + _INSIDE, len(moving)) - mean_rows,
            row_upper=np.tile(arm.upper - _INSIDE, len(moving)) - mean_rows,
        )
        data = replace(data, path=PathRows(arm, data.phi, data.mean))
        #: The number of joint limit rows of a query: the samples' and the spline's.
        self.limit_row_count = len(data.rows) + len(data.path.rows)
        if s.joint_range is not None:
            bounds = np.array(s.joint_range)
            data = replace(
                data,
                joint_range=bounds,
                range_row_lower=np.tile(bounds[:, 0] + _INSIDE, len(moving)) - mean_rows,
                range_row_upper=np.tile(bounds[:, 1] - _INSIDE, len(moving)) - mean_rows,
            )
        #: The generic GN solver of :meth:`problem` (None for ``solver="ipopt"``).
        self.gauss_newton: GaussNewton | None = None
        #: The Ipopt NLP: built here for ``solver="ipopt"``, on the first fallback for ``gn``.
        self._nlp: ReachNLP | None = None
        #: The Ipopt NLPs with an asked orientation's rows or room for clearance rows, by
        #: (orientation kind or None, clearance), built on first use.
        self._pose_nlps: dict[tuple[str | None, bool], ReachNLP] = {}
        #: The arm's capsules (:class:`primopt.scene.ArmBodies`), on the first clearance.
        self._bodies: ArmBodies | None = None
        #: Their batched kinematics (:class:`primopt.reach.capsules.CapsuleKinematics`), too.
        self._capsules: CapsuleKinematics | None = None
        #: What depends only on an asked scene (its self pairs, the check's geometry), by
        #: :attr:`AskedClearance.key`: made once for a batch of queries on one scene.
        self._scenes: dict[str, QueryClearance] = {}
        #: The last target asked of :meth:`_within_reach` and whether IK reaches it.
        self._target_reached: tuple[bytes, bool] | None = None
        #: The terminal rows of an asked orientation, by kind, built on first use.
        self._orientation_rows: dict[str, OrientationRows] = {}
        if s.solver == "ipopt":
            self._nlp = self._build_ipopt(s.max_iter)
            #: The reach problem's public data (:class:`ReachData`).
            self.data = data
        else:
            self.data = self._build_gn(data)
        #: The likeness report's recorded ranges (:class:`LikenessRanges`), on first use.
        self._ranges: LikenessRanges | None = None
        #: The copies of this reacher with a wider joint range (:meth:`_stages`), on the
        #: first query that needs them; [] for such a copy.
        self._wide: list[tuple[str, Reacher]] | None = None
        #: The copy without the velocity limits (:meth:`_why_not`), on the first it needs.
        self._free: Reacher | None = None

    def _path(self, alpha, par):
        """Postures q (n, J) rad and reference path g (3, J) m as CasADi expressions (SX or MX).

        ``alpha`` (K,) the weights; ``par`` the parameters: q0 (n) rad, target (3) m and,
        with a prior, its mean (K).
        """
        n, k, j = self.arm.n, self.settings.k, self.primitives.samples
        q1, target = par[:n], par[n : n + 3]
        basis = ca.DM(self._phi_k.reshape(k, n * j).T)  # (n*J, K), joint-major
        offset = ca.DM(self._mean_k.reshape(-1))

        def postures(weights):
            return ca.repmat(q1, 1, j) + ca.reshape(offset + basis @ weights, j, n).T

        if self.settings.reference == "prior":
            h_m = self.arm.fk.map(j)(postures(par[n + 3 :]))
            ref = self.objective.reference_expr(h_m, h_m[:, -1], target)
        else:
            h1 = self.arm.fk(q1)
            ref = self.objective.reference_expr(ca.repmat(h1, 1, j), h1, target)
        return postures(alpha), ref

    def _build_ipopt(
        self, max_iter: int, orientation: OrientationRows | None = None, extra_rows: int = 0
    ) -> ReachNLP:
        """The reach NLP for Ipopt (:mod:`primopt.reach.ipopt`), ``max_iter`` per round.

        With ``orientation``, the NLP with an asked orientation's rows of its kind; with
        ``extra_rows``, room for that many clearance rows after the limit rows.
        """
        return ReachNLP(
            self.arm,
            self._path,
            self._phi_k,
            objective=self.objective,
            exact_target=self.settings.exact_target,
            n_rows=self.limit_row_count + extra_rows,
            max_iter=max_iter,
            compile=self.settings.ipopt_compile,
            orientation=orientation,
            balance=self.balance,
        )

    def orientation_rows(self, kind: str) -> OrientationRows:
        """The terminal rows of an asked orientation of ``kind`` for the arm (built once)."""
        if kind not in self._orientation_rows:
            self._orientation_rows[kind] = OrientationRows(self.arm, kind)
        return self._orientation_rows[kind]

    def _nlp_for(
        self, orientation: HandOrientation | None, max_iter: int, clearance: bool = False
    ) -> ReachNLP:
        """The Ipopt NLP of a query, built on first use.

        With the asked orientation's rows, and room for the clearance rows with ``clearance``.
        """
        if orientation is None and not clearance:
            if self._nlp is None:
                self._nlp = self._build_ipopt(max_iter)
            return self._nlp
        key = (None if orientation is None else orientation.kind, clearance)
        if key not in self._pose_nlps:
            rows = None if orientation is None else self.orientation_rows(orientation.kind)
            extra = CLEARANCE_MAX_ROWS + FLOOR_ROUNDS if clearance else 0  # and the floor rows
            self._pose_nlps[key] = self._build_ipopt(max_iter, rows, extra)
        return self._pose_nlps[key]

    def _build_gn(self, data: ReachData) -> ReachData:
        """The Gauss-Newton parts: the compiled kinematics and model, the solver."""
        s = self.settings
        points = ReachKinematics(self.arm, self.primitives.samples)
        model = ReachModel(self.arm, data.phi, data.block_weights, self.objective)
        # a step may overshoot a limit row by half of the _INSIDE margin (then it is shortened);
        # the equations' secant curvature with a prior only: without one the objective is flat
        # along some weights and the secant's estimate slowed GN down there and stopped it
        # short of Ipopt's optimum (docs/benchmarks.md)
        options = GaussNewtonOptions(
            max_iter=s.max_iter, tol=s.gn_tol, overshoot=0.5 * _INSIDE, secant=s.prior != "none"
        )
        self.gauss_newton = GaussNewton(options)
        self.gauss_newton.prepare(s.k, self.limit_row_count, data.equalities)
        return replace(data, points=points, model=model)

    # ------------------------------------------------------------------------------ queries
    def warm_start(self, q0: np.ndarray, target: np.ndarray) -> np.ndarray:
        """Weights (K,) to start from: the prior mean, or the nearest source movement's.

        Without a prior, the weights of the source movement whose task is nearest to (q0,
        target). Distance: joint-space distance of the start postures (rad) plus 10 x the distance
        of the targets (m), so that 1 cm of target counts like 0.1 rad of posture.
        """
        if self.prior is not None:
            return self.prior.mean(q0, target)
        return self._nearest(q0, target)

    def _task_distances(self, q0: np.ndarray, target: np.ndarray) -> np.ndarray:
        """The distance (M,) of each source movement's task from (q0, target) (see warm_start)."""
        p = self.primitives
        return np.linalg.norm(p.task_q0 - q0, axis=1) + 10.0 * np.linalg.norm(
            p.task_target - target, axis=1
        )

    def _nearest(self, q0: np.ndarray, target: np.ndarray) -> np.ndarray:
        """Weights (K,) of the source movement whose task is nearest (see warm_start)."""
        p = self.primitives
        d = self._task_distances(q0, target)
        if not np.any(np.isfinite(d)):
            return np.zeros(self.settings.k)
        return np.array(p.coefficients[int(np.nanargmin(d)), : self.settings.k])

    def postures(self, q0: np.ndarray, alpha: np.ndarray) -> np.ndarray:
        """The joint path (J, n) rad of weights ``alpha`` (K,) from ``q0`` (n,) rad."""
        k, n = self.settings.k, self.arm.n
        return q0 + self._mean_k.T + (alpha @ self._phi_k.reshape(k, -1)).reshape(n, -1).T

    def parameters(
        self, q0: np.ndarray, target: np.ndarray, prior_mean: np.ndarray | None = None
    ) -> np.ndarray:
        """The parameters of the reacher's CasADi functions: q0, target (and the prior mean)."""
        if self.prior is None:
            return np.concatenate([q0, target])
        if prior_mean is None:
            prior_mean = self.prior.mean(q0, target)
        return np.concatenate([q0, target, prior_mean])

    def trajectory(
        self,
        alpha: np.ndarray,
        q0: np.ndarray,
        target: np.ndarray,
        prior_mean: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Postures (J, n) rad, hand (J, 3) m and reference path (J, 3) m of weights ``alpha``.

        Evaluated by the reacher's CasADi function (the NLP's own expressions) for start
        ``q0`` (n,) rad and ``target`` (3,) m; ``prior_mean`` (K,) the prior mean of the query
        (computed when the reacher has a prior and it is not given; ignored without a prior).
        """
        par = self.parameters(q0, target, prior_mean)
        q, hand, ref = (np.array(a) for a in self._trajectory(alpha, par))
        return q, hand, ref

    def limit_rows(self, q0: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The joint limits at :attr:`row_samples` as rows on the weights: (A, lower, upper).

        ``lower <= A alpha <= upper`` (A (n S, K) for S row samples, bounds in rad) for start
        ``q0`` (n,) rad; row ``i n + h`` is joint h at sample ``row_samples[i]``; imposed
        1e-7 rad inside the limits.
        """
        return self.data.limit_rows(q0)

    def problem(
        self,
        q0: np.ndarray,
        target: np.ndarray,
        prior_mean: np.ndarray | None = None,
        orientation: HandOrientation | None = None,
        clearance: tuple[np.ndarray, np.ndarray] | None = None,
        balanced_at: np.ndarray | None = None,
        duration: float | None = None,
    ) -> ReachProblem:
        """The GN problem of one query (:class:`ReachProblem`; needs ``solver="gn"``).

        ``prior_mean`` (K,) the prior mean of the query when the reacher has a prior (computed
        when not given); ``orientation`` an asked end orientation of the hand, or None;
        ``clearance`` clearance rows (A, lower) m, or None;
        ``balanced_at`` (K,) the weights at which the balance rows are linearised (with a
        balance; None: without its rows): the CoM rows at samples 2..J and, with a
        ``duration`` (s), the ZMP rows along the spline through the samples. ``duration``
        also bounds the joint velocity rows on that spline (:class:`PathRows`; None: they
        are unbounded).
        """
        if self.settings.solver != "gn":
            raise InputError("solver", self.settings.solver, "gn (the GN problem's data)")
        if self.prior is not None and prior_mean is None:
            prior_mean = self.prior.mean(q0, target)
        rows = None if orientation is None else self.orientation_rows(orientation.kind)
        extra = None
        if self.balance is not None and balanced_at is not None:
            postures = self.postures(q0, balanced_at)
            extra = self.balance.rows.linear_rows(
                postures[1:], self.data.phi[1:], balanced_at, self.balance.margin
            )
            if duration is not None:
                zmp = self.balance.zmp_linear_rows(postures, self.data.phi, balanced_at, duration)
                extra = joined_rows(extra, zmp)
        return ReachProblem(
            self.data,
            q0,
            target,
            prior_mean,
            orientation,
            rows,
            clearance,
            extra_rows=extra,
            duration=duration,
        )

    def solve(
        self,
        q0: object,
        target: object,
        warm: np.ndarray | None = None,
        *,
        orientation: HandOrientation | None = None,
        clearance: AskedClearance | None = None,
        duration: float | None = None,
    ) -> ReachResult:
        """Answer one query: start posture ``q0`` (n,) rad, hand target ``target`` (3,) m.

        ``duration`` the movement's duration (s), or None. With a balance, its ZMP rows join
        the CoM rows of both solvers and every answer's ZMP is checked over it
        (``zmp_margin_m``, :meth:`check_balance`); without a duration, the CoM rows alone.
        With a balance the target is pre-checked first
        (:meth:`primopt.balance.standing.StandingBalance.require_reachable`: inverse
        kinematics with the CoM rows): a target no posture inside the joint limits reaches
        with the CoM margin kept raises an :class:`InputError` at once.

        ``clearance`` the asked clearance from a scene's obstacles and the robot's own body
        (:class:`AskedClearance`), or None: a start or a target nearer than it to an obstacle
        raises an :class:`InputError` at once; the answer is ``ok`` only when the
        independent check of its whole movement keeps it (:mod:`primopt.reach.clearance`).

        ``orientation`` an asked end orientation of the hand (:class:`HandOrientation`), or
        None. It is pre-checked first (:func:`primopt.handpose.require_pose`): a pose
        the arm cannot take inside its joint limits raises an :class:`InputError` at once; the
        answer is ``ok`` only within its tolerance (pinocchio's forward kinematics).

        From ``warm`` if given, else from :meth:`warm_start`. With a prior, a result that is
        not ``ok`` from the prior mean is solved again from the nearest source task's
        weights, and the better of the two kept (``ok``, else the one that keeps an asked
        clearance or comes less short of it, else the smaller final error): the
        restoration of a target far from the prior's movement can end in a local minimum of
        the terminal error (a reachable target then declared out of reach: seen on Table I
        queries, docs/benchmarks.md). With a clearance, an answer still not ``ok`` is solved
        again from the detour starts (:meth:`detour_starts`, :attr:`ReachSettings.detour_starts`:
        clear source movements, the rows of every point held from the first solve), the better
        kept. A GN answer still ``failed``, or ``infeasible`` on a
        target the arm reaches (:meth:`falls_back`), then falls back on the Ipopt path from
        the same starts (:attr:`ReachSettings.fallback`), whose answer is kept when it is
        better by the same rule (``ok``, else the clearance kept or less short of it, else not
        ``failed``, else the smaller final error). With a joint range, an answer still not
        ``ok`` is solved once more from :meth:`range_start` (unless ``warm`` is given), the
        better kept. ``solve_ms`` and ``iterations`` count every attempt.
        """
        q0 = self.arm.check_posture("q0", q0)
        target = as_vector("target", target, 3)
        if warm is not None:
            warm = as_vector("warm", warm, self.settings.k)
        if orientation is not None and not isinstance(orientation, HandOrientation):
            raise InputError("orientation", orientation, "a HandOrientation or None")
        if clearance is not None and not isinstance(clearance, AskedClearance):
            raise InputError("clearance", clearance, "an AskedClearance or None")
        if duration is not None:
            duration = check_duration("duration", duration)
        if self.balance is not None:
            self.balance.check_start(q0)
        start = time.perf_counter()  # from the pre-check, the prior mean or the nearest task on
        asked: dict[str, object] = {} if orientation is None else {"orientation": orientation}
        if duration is not None:
            asked["duration"] = duration
        if clearance is not None and clearance.active:
            asked["clearance"] = self._query_clearance(clearance, q0, target)
        m = None if self.prior is None else self.prior.mean(q0, target)
        par = np.concatenate([q0, target] if m is None else [q0, target, m])
        x0 = warm if warm is not None else (self._nearest(q0, target) if m is None else m)
        if self.balance is not None:  # a target no balanced posture reaches: refused at once
            self.require_balanced(q0, target, x0)
        if orientation is not None:  # first from the end posture of the first start, then q0
            firsts = np.vstack([self.postures(q0, x0)[-1], q0])
            require_pose(self.arm, target, orientation, orientation.target_name, firsts)
        retry = warm is None and m is not None
        result = self._starts(self._attempt, q0, target, par, m, x0, retry, asked)
        if "clearance" in asked and result.status != "ok" and self._within_reach(result):
            result = rounds.detours(self, result, q0, target, par, m, asked)
        if self.falls_back(result):
            other = self._starts(self._fallback_attempt, q0, target, par, m, x0, retry, asked)
            iterations = result.iterations + other.iterations
            if _better(other, result):
                result = replace(other, solver="ipopt (fallback)")
            result.iterations = iterations
        if result.status != "ok" and warm is None and self.data.joint_range is not None:
            result = self._from_range_start(result, q0, target, par, m, x0, asked)
        again = {"orientation": orientation, "clearance": clearance, "duration": duration}
        if self.data.joint_range is not None:  # the query solved again by wider stages
            result = self._within_arm_limits(result, q0, target, warm, **again)
        if result.status != "ok" and duration is not None:
            result = self._why_not(result, q0, target, warm, **again)
        if self.settings.likeness:
            result.likeness = self.likeness(result)
        result.solve_ms = 1e3 * (time.perf_counter() - start)
        return result

    def _why_not(self, result: ReachResult, q0, target, warm, **asked) -> ReachResult:
        """``result`` (not ``ok``), saying so when the velocity limits are why.

        The query (``asked``: its keywords of :meth:`solve`) is solved again by a copy of this
        reacher whose velocity rows are unbounded (its compiled parts shared). Its answer
        ``ok`` but for the velocity limits: ``result`` is kept and its ``limits_failure``
        names the joint that breaks its limit, its speed, the limit and the shortest duration
        that keeps them (:meth:`primopt.reach.path_limits.LimitsCheck.failure`); its answer
        ``ok`` within them (the rows held the solver off it): that answer. Nothing for an arm
        without velocity limits.
        """
        path = self.data.path
        if not self.data.speed_limits or path is None or path.velocity_rows == 0:
            return result
        if self._free is None:
            self._free = copy.copy(self)
            self._free.data = replace(self.data, speed_limits=False)
            self._free._wide = [] if self._wide == [] else None  # a stage's copy: none either
        other = self._free.solve(q0, target, warm, **asked)
        iterations = result.iterations + other.iterations
        if other.status == "ok":
            failure = other.path_limits["limits_failure"]
            if failure is None:
                result = other
            else:
                said = f"no answer keeps the joint velocity limits: without them, {failure}"
                result.path_limits = {**result.path_limits, "limits_failure": said}
        result.iterations = iterations
        return result

    def _within_arm_limits(self, result: ReachResult, q0, target, warm, **asked) -> ReachResult:
        """``result`` (solved inside the joint range) or, if not ``ok``, a wider stage's answer.

        The query (``asked``: its keywords of :meth:`solve`) is solved again by copies of this
        reacher (their compiled parts shared), the range widened by
        :data:`~primopt.reach.joint_range.WIDER_MARGIN_RAD`, then the arm's limits alone,
        until one answers ``ok``; the better answer is kept at each (``ok``, else the
        clearance kept or less short of it, else the better status, else the smaller final
        error) and ``limits`` names its stage: ``joint range``, ``wider joint range``, ``arm``.
        """
        result = replace(result, limits="joint range")
        iterations = result.iterations
        for limits, stage in self._stages() if result.status != "ok" else []:
            other = stage.solve(q0, target, warm, **asked)
            iterations += other.iterations
            if _better(other, result):
                result = replace(other, limits=limits)
            if result.status == "ok":
                break
        result.iterations = iterations
        return result

    def _stages(self) -> list[tuple[str, Reacher]]:
        """The copies of :meth:`_within_arm_limits` by their ``limits`` name, made once."""
        if self._wide is None:
            d, wider = self.data, WIDER_MARGIN_RAD
            stages = {
                "wider joint range": replace(
                    d,
                    joint_range=d.joint_range + np.array([-wider, wider]),
                    range_row_lower=d.range_row_lower - wider,
                    range_row_upper=d.range_row_upper + wider,
                ),
                "arm": replace(d, joint_range=None, range_row_lower=None, range_row_upper=None),
            }
            self._wide = []
            for limits, data in stages.items():
                stage = copy.copy(self)
                stage._free, stage._wide, stage.data = None, [], data  # no stage of its own
                stage._target_reached = None  # its own limits
                self._wide.append((limits, stage))
        return self._wide

    def require_balanced(self, q0: np.ndarray, target: np.ndarray, x0: np.ndarray) -> None:
        """The pre-check with balance of a query from ``q0`` (n,) rad to ``target`` (3,) m.

        Inverse kinematics with the CoM rows
        (:meth:`primopt.balance.standing.StandingBalance.require_reachable`) from the end
        posture of the warm start ``x0`` (K,) (the thorough search: then ``q0`` and the
        rest posture too); an InputError if no posture is found.
        """
        seeds = np.vstack([self.postures(q0, x0)[-1], q0, self.arm.rest_posture])
        self.balance.require_reachable(target, seeds)

    def _within_reach(self, result: ReachResult) -> bool:
        """Whether ``result``'s target may be reached: not ``infeasible``, or reached by IK.

        Inverse kinematics inside the joint limits (:func:`unreachable`, the CLI's pre-check),
        with a joint range inside the end posture's box that the solvers' rows give
        (:meth:`ReachData.end_bounds`, as :meth:`range_start`'s): a target out of the arm's
        reach (or out of the range's: a wider stage answers it) is not tried again.
        """
        if result.status != "infeasible":
            return True
        # a query asks it before its detours and its fallback
        key = result.target.tobytes() + result.q0.tobytes()
        if self._target_reached is None or self._target_reached[0] != key:
            box = None if self.data.joint_range is None else self.data.end_bounds(result.q0)
            far = unreachable(self.arm, result.target[None, :], 0.0, bounds=box)
            self._target_reached = (key, not far)
        return self._target_reached[1]

    def falls_back(self, result: ReachResult) -> bool:
        """Whether a GN ``result`` is solved again by Ipopt (:attr:`ReachSettings.fallback`).

        ``failed``, or ``infeasible`` while inverse kinematics finds a posture inside the joint
        limits with the hand on the query's target (:func:`unreachable`, the CLI's pre-check:
        a target it finds out of reach is not tried again).
        """
        if self.settings.solver != "gn" or not self.settings.fallback:
            return False
        return result.status in ("infeasible", "failed") and self._within_reach(result)

    def _starts(self, attempt, q0, target, par, m, x0, retry: bool, asked: dict) -> ReachResult:
        """``attempt`` from ``x0`` and, if ``retry`` and not ``ok``, from the nearest task.

        ``asked`` the attempt's ``orientation``, ``clearance`` and ``duration`` keywords.
        """
        result = attempt(q0, target, par, m, x0, **asked)
        if retry and result.status != "ok":
            again = attempt(q0, target, par, m, self._nearest(q0, target), **asked)
            iterations = result.iterations + again.iterations
            if _better(again, result, by_status=False):
                result = again
            result.iterations = iterations
        return result

    def _from_range_start(self, result, q0, target, par, m, x0, asked: dict) -> ReachResult:
        """``result`` (not ``ok`` inside the joint range), or the answer from :meth:`range_start`.

        One attempt of the settings' solver from it when inverse kinematics finds a posture
        inside the range on the target, the better answer kept (``ok``, else the clearance
        kept or less short of it, else the smaller final error).
        """
        x = self.range_start(q0, target, x0)
        if x is None:
            return result
        other = self._attempt(q0, target, par, m, x, **asked)
        iterations = result.iterations + other.iterations
        if _better(other, result, by_status=False):
            result = other
        result.iterations = iterations
        return result

    def range_start(self, q0: np.ndarray, target: np.ndarray, x0: np.ndarray) -> np.ndarray | None:
        """Weights (K,) near ``x0`` whose end posture is one inside the range on ``target``.

        Inverse kinematics of the hand on ``target`` (3,) m (:func:`primopt.ik.reachable`,
        damped least squares clamped to a box) inside the end posture's bounds from start
        ``q0`` (n,) rad (:meth:`ReachData.end_bounds`: the arm's limits and the joint range
        widened to q0), seeded from the end postures of the movements of ``x0`` (K,) and of
        the nearest task, q0, the box's middle and :data:`RANGE_IK_SEEDS` random postures in
        it; its posture q* made the end of ``x0``'s movement by the least change of the
        weights in the prior's metric (w / v_k, unit without a prior): least squares on the
        end sample's rows of the primitives. None when no seed's posture reaches the target
        within ``final_tol_m``.
        """
        lower, upper = self.data.end_bounds(q0)
        ends = [self.postures(q0, x)[-1] for x in (x0, self._nearest(q0, target))]
        random = np.random.default_rng(0).uniform(lower, upper, (RANGE_IK_SEEDS, self.arm.n))
        seeds = np.clip(np.vstack([*ends, q0, 0.5 * (lower + upper), random]), lower, upper)
        ik = reachable(
            self.arm.model,
            self.arm.tip_id,
            target,
            seeds,
            tol=self.settings.final_tol_m,
            bounds=(lower, upper),
        )
        if not ik.converged:
            return None
        scale = np.ones(self.settings.k) if self.prior is None else self.prior_scale**-0.5
        step = np.linalg.lstsq(self.data.phi[-1] * scale, ik.q - ends[0], rcond=None)[0]
        return x0 + scale * step

    def detour_starts(self, q0, target, asked, self_pairs=(), columns=None) -> np.ndarray:
        """Weights (S, K) of clear source movements (:func:`primopt.reach.rounds.detour_starts`)."""
        return rounds.detour_starts(self, q0, target, asked, self_pairs, columns)

    def _attempt(
        self, q0, target, par, m, x0, orientation=None, clearance=None, duration=None, hold=""
    ) -> ReachResult:
        """One solve from weights ``x0`` by the settings' solver (``solve_ms`` left unset).

        With ``clearance`` (a :class:`~primopt.reach.rounds.QueryClearance`), in rounds of
        clearance rows (:func:`primopt.reach.rounds.cleared`, ``hold`` one of
        :data:`primopt.reach.rounds.HOLDS` for a detour start, "" otherwise); with
        ``duration`` (s, a balance's), the ZMP rows over it.
        """
        once = self._ipopt_attempt if self.settings.solver == "ipopt" else self._gn_attempt
        floored = self._floored(once)
        return rounds.cleared(
            self, floored, q0, target, par, m, x0, orientation, clearance, duration, hold
        )

    def _fallback_attempt(
        self, q0, target, par, m, x0, orientation=None, clearance=None, duration=None
    ) -> ReachResult:
        """One solve by the Ipopt path (GN's fallback), in rounds of clearance rows if asked."""
        once = self._floored(self._ipopt_attempt)
        return rounds.cleared(self, once, q0, target, par, m, x0, orientation, clearance, duration)

    def _floored(self, once):
        """``once`` (a solve of :meth:`_attempt`'s signature), with the path ratio's floor.

        Without a floor, ``once`` itself. With one, an ``ok`` answer whose hand path is
        shorter than the floor's length (:meth:`RatioFloor.goal`) is solved again from its
        weights with the floor's row linearised at them after the ``extra`` rows and the rows
        of the rounds before, at most :data:`primopt.reach.floor.ROUNDS` times while each
        answer is ``ok`` and short; the last ``ok`` answer is kept (the first one if none of
        the rounds is), with the floor's ratio.
        """
        floor = self.floor
        if floor is None:
            return once

        @functools.wraps(once)
        def attempt(q0, target, par, m, x0, orientation=None, extra=None, duration=None):
            result = once(q0, target, par, m, x0, orientation, extra, duration)
            start = self.arm.hand(q0)
            goal = floor.goal(start, target)
            iterations, trial = result.iterations, result
            rows = (np.zeros((0, self.settings.k)), np.zeros(0)) if extra is None else extra
            for _ in range(FLOOR_ROUNDS):
                if trial.status != "ok" or floor.met(trial.hand, goal):
                    break
                # the rows of the rounds before are kept: the length is not linear in the
                # weights, and a round's answer can meet its row on the other side of the bow
                a, lower = floor.row(trial.alpha, par, goal)
                rows = (np.vstack([rows[0], a]), np.concatenate([rows[1], lower]))
                trial = once(q0, target, par, m, trial.alpha, orientation, rows, duration)
                iterations += trial.iterations
                if trial.status == "ok":
                    result = trial
            distance = float(np.linalg.norm(target - start))
            ratio = float(floor.bow.ratio(distance))
            return replace(result, iterations=iterations, path_ratio_floor=ratio)

        return attempt

    def _gn_attempt(
        self,
        q0: np.ndarray,
        target: np.ndarray,
        par: np.ndarray,
        m: np.ndarray | None,
        x0,
        orientation: HandOrientation | None = None,
        extra: tuple[np.ndarray, np.ndarray] | None = None,
        duration: float | None = None,
    ) -> ReachResult:
        """One GN solve from weights ``x0``; ``extra`` clearance rows (A, lower) or None.

        ``duration`` (s) that of the ZMP rows with a balance, or None (the CoM rows alone).
        """
        balanced_at = None if self.balance is None else x0
        problem = self.problem(q0, target, m, orientation, extra, balanced_at, duration)
        cap = None if self.balance is None else ROUND_MAX_ITER
        out = self.gauss_newton.solve(problem, x0, max_iter=cap)
        iterations = out.iterations
        for last in range(BALANCE_ROUNDS - 2, -1, -1):  # the margins linearised at the answer
            q = problem.postures(out.x)
            if self.balance is None or (
                self._rows_margin(q, duration) >= 0 and out.status != "max_iter"
            ):
                break
            problem = self.problem(q0, target, m, orientation, extra, out.x, duration)
            out = self.gauss_newton.solve(problem, out.x, max_iter=cap if last else None)
            iterations += out.iterations
        out = replace(out, iterations=iterations)
        q = problem.postures(out.x)  # the same numbers without the SX virtual machine
        hand, ref = self.data.points.tip(q), problem.ref
        verdict = (out.status in CONVERGED, out.status in UNREACHABLE)
        paths = (q, hand, ref)
        return self._result(q0, target, m, out, verdict, paths, "gn", orientation, duration)

    def _ipopt_attempt(
        self,
        q0: np.ndarray,
        target: np.ndarray,
        par: np.ndarray,
        m: np.ndarray | None,
        x0,
        orientation: HandOrientation | None = None,
        extra: tuple[np.ndarray, np.ndarray] | None = None,
        duration: float | None = None,
    ) -> ReachResult:
        """One Ipopt solve from weights ``x0``; its NLP built on the first call if needed.

        ``extra`` clearance rows (A, lower) or None; ``duration`` (s) that of the ZMP rows
        with a balance, or None (the CoM rows alone).
        """
        nlp = self._nlp_for(orientation, self.settings.fallback_max_iter, extra is not None)
        pose = {} if orientation is None else {"pose": orientation.parameters}
        rows = joined_rows(self.data.path_rows(q0, duration), extra)
        out = nlp.solve(par, x0, *rows, **pose, duration=duration)
        converged = out.status in CONVERGED_STATUSES
        unreachable = out.status in ("Infeasible_Problem_Detected", "Restoration_Failed")
        q, hand, ref = (np.array(a) for a in self._trajectory(out.x, par))
        paths = (q, hand, ref)
        return self._result(
            q0, target, m, out, (converged, unreachable), paths, "ipopt", orientation, duration
        )

    def _result(
        self, q0, target, m, out, verdict, paths, solver: str, orientation=None, duration=None
    ) -> ReachResult:
        """The result of one attempt: its status by the reach rules, errors, margin, costs.

        ``out`` the solver's end (``x``, ``status``, ``iterations``); ``verdict`` (converged,
        unreachable); ``paths`` the postures (J, n) rad, hand and reference (J, 3) m;
        ``orientation`` the asked end orientation (its error by pinocchio's forward kinematics);
        ``duration`` (s) the movement's, for its ZMP check with a balance (None: the CoM's).
        """
        alpha, solver_status, iterations = out.x, out.status, out.iterations
        (converged, unreachable), (q, hand, ref) = verdict, paths
        final = float(np.linalg.norm(hand[-1] - target))
        margin = float(np.min(np.minimum(q - self.arm.lower, self.arm.upper - q)))
        angle = None if orientation is None else orientation_error(self.arm, q[-1], orientation)
        oriented = angle is None or angle <= orientation.tolerance_rad
        balance, balanced = None, True
        if self.balance is not None and duration is not None:  # pinocchio, not the rows
            checked = self.balance.report(np.linspace(0.0, duration, len(q)), q)
            balance, balanced = checked.to_dict(), checked.ok
        elif self.balance is not None:
            lowest = com_margin(self.balance.robot, self.balance.support, q)
            balance = {"com_margin_m": lowest, "balance_margin_m": self.balance.margin}
            balanced = lowest >= self.balance.margin - MARGIN_TOL_M
        path, kept = None, True
        if duration is not None:  # the spline export runs, by its extrema, not the rows
            checked = path_check(self.arm, q, duration)
            path = {**checked.to_dict(), "limits_failure": checked.failure()}
            kept = checked.position_ok and (checked.velocity_ok or not self.data.speed_limits)
        return ReachResult(
            status=self.status(
                converged, unreachable, final, margin, oriented and balanced and kept
            ),
            k=self.settings.k,
            final_error_m=final,
            max_path_error_m=float(np.max(np.linalg.norm(hand - ref, axis=1))),
            solve_ms=float("nan"),
            iterations=iterations,
            alpha=alpha,
            q=q,
            hand=hand,
            reference=ref,
            joint_limit_margin_rad=margin,
            solver_status=solver_status,
            cost=self.path_cost(hand, ref),
            prior_cost=self.prior_term(alpha, m),
            q0=np.array(q0, dtype=float),
            target=np.array(target, dtype=float),
            solver=solver,
            orientation=orientation,
            final_orientation_error_rad=angle,
            balance=balance,
            path_limits=path,
        )

    @property
    def bodies(self) -> ArmBodies:
        """The arm's capsules (:meth:`primopt.scene.ArmBodies.of`), built on first use."""
        if self._bodies is None:
            self._bodies = ArmBodies.of(self.arm)
        return self._bodies

    @property
    def capsules(self) -> CapsuleKinematics:
        """The capsules' batched kinematics (compiled once), built on first use."""
        if self._capsules is None:
            self._capsules = CapsuleKinematics(self.bodies)
        return self._capsules

    def _query_clearance(self, asked: AskedClearance, q0, target) -> QueryClearance:
        """The clearance of one query (:func:`primopt.reach.rounds.query_clearance`)."""
        return rounds.query_clearance(self._scenes, self.capsules, self.arm, asked, q0, target)

    def _rows_margin(self, q: np.ndarray, duration: float | None = None) -> float:
        """How far (m) the balance rows' margins of ``q`` (J, n) rad exceed the asked.

        The CoM's at samples 2..J and, with a ``duration`` (s), the ZMP's along the spline.
        """
        lowest = float(np.array(self.balance.rows.margins.map(len(q) - 1)(q[1:].T)).min())
        if duration is not None:
            lowest = min(lowest, float(self.balance.zmp_values(q, duration).min()))
        return lowest - self.balance.margin + MARGIN_TOL_M

    def check_balance(self, result: ReachResult, duration: float) -> None:
        """Add the zero-moment point of ``result`` over ``duration`` s to its balance.

        ``zmp_margin_m`` (pinocchio on the full model, :mod:`primopt.balance.check`); an
        ``ok`` answer whose ZMP leaves the support polygon becomes ``failed``. Nothing
        without a balance.
        """
        if self.balance is None or result.balance is None:
            return
        t = np.linspace(0.0, duration, len(result.q))
        report = self.balance.report(t, result.q)
        result.balance = report.to_dict()
        if result.status == "ok" and not report.ok:
            result.status = "failed"

    def likeness(self, result: ReachResult) -> dict[str, object]:
        """The human-likeness report of ``result`` (:func:`primopt.reach.likeness.report`).

        Against the 10-90 % ranges of the primitives' recorded source movements, read from
        their databases on the first call (:meth:`LikenessRanges.from_sources`).
        """
        if self._ranges is None:
            self._ranges = LikenessRanges.from_sources(self.primitives.sources, self.arm)
        return report(result.q, result.hand, self.arm.lower, self.arm.upper, self._ranges)

    def path_cost(self, hand: np.ndarray, ref: np.ndarray) -> float:
        """The objective E over all J samples of a hand path (J, 3) m: m or m^2."""
        return self.objective.path_cost(hand, ref)

    def prior_term(self, alpha: np.ndarray, m: np.ndarray | None) -> float:
        """The prior's term ``sum_k w (alpha_k - m_k)^2 / v_k`` at weights ``alpha`` (0 if none)."""
        return self.objective.prior_cost(alpha, m)

    def status(
        self,
        converged: bool,
        unreachable: bool,
        final: float,
        margin: float,
        oriented: bool = True,
    ) -> str:
        """A result's status by the reach rules: ``ok``, ``infeasible`` or ``failed``.

        ``ok`` when the solver ``converged``, the joint limit ``margin`` (rad) is >= 0, the
        end orientation is within an asked one's tolerance and an asked balance kept
        (``oriented``) and, with
        ``exact_target``, the ``final`` hand error (m) is at most ``final_tol_m``;
        ``infeasible`` when the solver found the target ``unreachable`` or converged
        otherwise inside the limits; ``failed`` else.
        """
        exact = self.settings.exact_target
        close = not exact or final <= self.settings.final_tol_m
        if converged and margin >= 0 and oriented and close:
            return "ok"
        if unreachable or (converged and margin >= 0):
            return "infeasible"
        return "failed"


def _check_layout(arm: ArmModel, primitives: Primitives) -> None:
    """Refuse primitives whose joint layout is not the arm's (:func:`layouts_agree`).

    The layout, not the URDF's hash, decides: primitives of one person drive another's arm
    model, those of several people (mixed models) too, and a robot's those of another robot
    with the same joints. Files that record no layout fall back on the model hash.
    """
    layout = primitives.joints
    if layout is None:
        if primitives.model_sha256 != arm.urdf_sha256:
            raise DatabaseError(
                "the primitives record no joint layout (or their sources disagree on it) and "
                f"were extracted for model sha256 {primitives.model_sha256}; the arm model "
                f"{arm.name} has sha256 {arm.urdf_sha256} and joints {arm.joint_names}"
            )
    elif not layouts_agree(layout, arm.joint_names):
        raise DatabaseError(
            f"the primitives are for joints {layout}; the arm model {arm.name} has "
            f"{arm.joint_names} (the layouts must agree in names or roles, order and count)"
        )
