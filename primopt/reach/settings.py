"""The settings of reach queries: what a reacher is built with.

:class:`ReachSettings` (frozen, checked when made), with which a
:class:`~primopt.reach.reacher.Reacher` is built, holds the number of primitives K, the
objective (``paper``: m, or ``squared``: m^2) and its smoothing ``eps`` (m), the terminal
constraint and its tolerance (m), the solver (:data:`SOLVERS`) and its iteration limits and
tolerance, the weight prior (:data:`PRIORS`) and its weight (the objective's unit) and scales
(rad, m), the reference path's bow, ratio and timing, the least path ratio, the Ipopt
fallback and the detour starts, a standing robot's balance margin (m) and a narrower joint
range (rad).

May use: numpy, :mod:`primopt.errors`, :mod:`primopt.reach.bow`, :mod:`primopt.reach.defaults`,
:mod:`primopt.reach.joint_range`, :mod:`primopt.reach.objective`, :mod:`primopt.reach.pace`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from primopt.errors import InputError
from primopt.reach.bow import PathBow
from primopt.reach.defaults import PRIOR_WEIGHTS
from primopt.reach.joint_range import JointRange
from primopt.reach.objective import check_terms
from primopt.reach.pace import check_profile

SOLVERS = ("gn", "ipopt")
PRIORS = ("none", "task")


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
        Iteration limit of the solver (``ipopt``: of each round, :mod:`primopt.reach.ipopt`).
    solver
        ``gn`` (constrained Gauss-Newton, the default: the faster, docs/benchmarks.md) or
        ``ipopt`` (the exact-Hessian reference).
    prior
        ``task`` (the default): add the learned prior of the weights given the task
        (:mod:`primopt.reach.prior`), ``prior_weight * sum_k (alpha_k - m_k)^2 / v_k``, which pins
        the arm's self-motions near the energy-optimal source movements; the warm start is
        then the prior mean m. ``none``: the paper's objective alone, unchanged.
    prior_weight
        w, in the objective's units (m for ``paper``, m^2 for ``squared``); ``None`` for
        the objective's default (:data:`PRIOR_WEIGHTS`).
    reference
        The hand path g the objective measures distances to: ``min-jerk`` (the paper's: the
        minimum-jerk straight path from H_1 to H_f) or ``prior`` (the hand path of the prior
        mean's movement, its end error spread along the minimum-jerk profile,
        ``g_j = f(q_j(m)) + s(tau_j) (H_f - f(q_J(m)))``: the bowed path and timing of the
        energy-optimal source movements; needs ``prior="task"``).
    reference_bow
        The share of the ``prior`` reference's departure from its own minimum-jerk chord
        that it keeps, in [0, 1] (:attr:`primopt.reach.objective.ReachObjective.bow`): 1 the
        prior movement's hand path as it is; for recorded people
        :data:`primopt.reach.defaults.HUMAN_REFERENCE_BOW` (the CLI's default on their
        primitives when their source databases cannot be read), how much people's measured
        fingertip departs from its chord over what the model's hand does at their recorded
        angles (docs/reach.md).
    reference_ratio
        The recorded people's path ratio at a reach distance, as
        :attr:`primopt.reach.bow.PathBow.parameters` (c, b, lowest D m, highest D m): the
        ``prior`` reference keeps the share of its bow that gives it the ratio
        r(D) = 1 + c D^b of its own straight distance D, in place of ``reference_bow`` (which
        must be 1); None keeps ``reference_bow``. For recorded people (the CLI's default on
        their primitives) the fit over their measured hand paths (docs/reach.md).
    reference_timing
        The covered fraction of its own length at which the reference is at each normalised
        sample, nondecreasing from 0 to 1 (:class:`primopt.reach.pace.Pace`'s ``profile``,
        resampled to the primitives' samples), or None: the reference keeps its own timing.
        For recorded people (the CLI's default on their primitives) the median pace of their
        measured hand paths (docs/reach.md).
    path_ratio_floor
        The least path ratio of an answer at its straight distance D, as
        :attr:`primopt.reach.bow.PathBow.parameters` of a trend r(D) = 1 + c D^b: an ``ok``
        answer whose hand path is shorter than r(D) D is solved again with that length as a
        row (:mod:`primopt.reach.floor`), where the target allows; None: no floor. For
        recorded people (the CLI's default on their primitives, with ``reference="prior"``)
        the 10 % trend of their measured hand paths (docs/reach.md).
    start_offset
        Fit the prior with the primitives' groups when they carry two or more
        (:attr:`primopt.primitives.Primitives.groups`, the people of recorded sources), so that
        its mean carries a person's start-posture offset (:class:`primopt.reach.prior.StartOffset`);
        without groups (robot primitives) it changes nothing.
    prior_scales
        The prior's kernel length scales and noise ratio (l_q rad, l_x m, s); ``None`` for
        :data:`primopt.reach.prior.DEFAULT_SCALES` (chosen on the paper database). Recorded human
        data are noisier: :data:`primopt.reach.prior.RECORDED_SCALES` (docs/reach.md).
    fallback
        ``gn``: a query whose Gauss-Newton answer is ``failed`` (the solver stopped
        otherwise than converged or out of reach: ``max_iter``, ``stalled``,
        ``step_rejected``), or ``infeasible`` for a target the arm reaches inside its joint
        limits (:func:`primopt.tasks.placement.unreachable`, the inverse-kinematics check by
        which the CLI refuses targets out of reach: GN's restoration stopped in a local
        minimum of the terminal error, often on a limit), is solved again by the Ipopt path
        before giving up, from the same starts; the answer says which solver gave it
        (:attr:`primopt.reach.result.ReachResult.solver`). Built once per reacher, on the
        first fallback. An ``infeasible`` answer for a target out of the arm's reach does not
        fall back.
    fallback_max_iter
        Ipopt's iteration limit of each round of the fallback (``max_iter`` is GN's).
    detour_starts
        With a clearance: a query whose rounds end not ``ok`` is solved again (before the
        Ipopt fallback) from the weights of at most this many source movements whose own
        path from the query's start keeps the clearance, nearest task first, each solve's
        rows holding every point on its side of the obstacles
        (:meth:`primopt.reach.reacher.Reacher.detour_starts`); 0: none.
    ipopt_compile
        Compile the Ipopt path's NLP functions (:class:`primopt.reach.ipopt.ReachNLP`'s
        ``compile``: the same iterates, faster ones, after a one-off gcc run per distinct
        NLP); off, CasADi evaluates them (no compile: for a reacher that rarely falls back).
    balance_margin
        A standing robot's balance: the whole robot's CoM kept this far (m) inside its feet's
        support polygon at every sample (:mod:`primopt.balance`; its range, from the
        polygon, checked when the reacher is built); None: no balance rows.
    likeness
        Attach the human-likeness report (:mod:`primopt.reach.likeness`) to every answer,
        against the ranges of the primitives' recorded source movements (the CLI sets it for
        primitives of recorded people).
    joint_range
        A range of the joints narrower than the arm's limits, per joint (lower, upper) rad
        (:class:`primopt.reach.joint_range.JointRange`'s ``bounds``: the range the recorded
        people used, for a human model), or None. Every sample is kept inside it (widened to
        include the start posture) where the target allows (from
        :meth:`primopt.reach.reacher.Reacher.range_start` too when the usual starts miss); a
        query not ``ok`` inside it is answered again inside it widened by
        :data:`~primopt.reach.joint_range.WIDER_MARGIN_RAD`, then within the arm's limits
        alone (:attr:`primopt.reach.result.ReachResult.limits`).
    gn_tol
        ``gn``: stationarity tolerance, the objective decrease predicted by the next step
        relative to the objective. The problem has flat valleys (the arm is redundant for the
        hand path): how closely each tolerance matches Ipopt's cost, and in how many
        iterations, is measured in docs/benchmarks.md.
    """

    k: int = 20
    objective: str = "paper"
    exact_target: bool = True
    eps: float = 1e-4
    final_tol_m: float = 1e-4
    max_iter: int = 500
    solver: str = "gn"
    gn_tol: float = 1e-6
    prior: str = "task"
    prior_weight: float | None = None
    reference: str = "min-jerk"
    reference_bow: float = 1.0
    reference_ratio: tuple[float, float, float, float] | None = None
    reference_timing: tuple[float, ...] | None = None
    path_ratio_floor: tuple[float, float, float, float] | None = None
    prior_scales: tuple[float, float, float] | None = None
    start_offset: bool = True
    fallback: bool = True
    fallback_max_iter: int = 500
    detour_starts: int = 16
    ipopt_compile: bool = True
    likeness: bool = False
    balance_margin: float | None = None
    joint_range: tuple[tuple[float, float], ...] | None = None

    def __post_init__(self) -> None:
        if not (isinstance(self.k, int) and self.k >= 1):
            raise InputError("k", self.k, "a positive number of primitives")
        check_terms(self.objective, self.eps, self.reference)
        if self.solver not in SOLVERS:
            raise InputError("solver", self.solver, f"one of {', '.join(SOLVERS)}")
        if not (np.isfinite(self.gn_tol) and 0 < self.gn_tol < 1):
            raise InputError("gn_tol", self.gn_tol, "a relative tolerance in (0, 1)")
        if self.prior not in PRIORS:
            raise InputError("prior", self.prior, f"one of {', '.join(PRIORS)}")
        if not (isinstance(self.reference_bow, int | float) and 0 <= self.reference_bow <= 1):
            raise InputError("reference_bow", self.reference_bow, "a share in [0, 1]")
        if self.reference_ratio is not None:
            ratio = PathBow.of_parameters(self.reference_ratio)
            if self.reference_bow != 1:
                raise InputError("reference_bow", self.reference_bow, "1 with reference_ratio")
            object.__setattr__(self, "reference_ratio", ratio.parameters)
        if self.path_ratio_floor is not None:
            floor = PathBow.of_parameters(self.path_ratio_floor, "path_ratio_floor")
            object.__setattr__(self, "path_ratio_floor", floor.parameters)
        if self.reference == "prior" and self.prior != "task":
            raise InputError("reference", self.reference, "min-jerk without a prior")
        if self.prior_weight is None:
            object.__setattr__(self, "prior_weight", PRIOR_WEIGHTS[self.objective])
        elif not (np.isfinite(self.prior_weight) and self.prior_weight > 0):
            raise InputError("prior_weight", self.prior_weight, "a positive weight")
        if not (isinstance(self.max_iter, int) and self.max_iter >= 1):
            raise InputError("max_iter", self.max_iter, "a positive iteration limit")
        if not (isinstance(self.detour_starts, int) and self.detour_starts >= 0):
            raise InputError("detour_starts", self.detour_starts, "a number of starts >= 0")
        if not (isinstance(self.fallback_max_iter, int) and self.fallback_max_iter >= 1):
            raise InputError(
                "fallback_max_iter", self.fallback_max_iter, "a positive iteration limit"
            )
        if self.prior_scales is not None:
            scales = tuple(self.prior_scales)
            if len(scales) != 3 or not all(
                isinstance(v, int | float) and np.isfinite(v) and v > 0 for v in scales
            ):
                raise InputError(
                    "prior_scales", self.prior_scales, "three positive numbers (l_q rad, l_x m, s)"
                )
            object.__setattr__(self, "prior_scales", tuple(float(v) for v in scales))
        if self.joint_range is not None:
            object.__setattr__(self, "joint_range", JointRange(self.joint_range).bounds)
        if self.reference_timing is not None:
            timing = check_profile(self.reference_timing, "reference_timing")
            object.__setattr__(self, "reference_timing", tuple(timing.tolist()))
