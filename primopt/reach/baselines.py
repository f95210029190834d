"""Baselines to compare the reach solver against: SLSQP, differential IK and ProMPs.

Each baseline returns a joint trajectory sampled at the J instants of a reach problem,
``t_j = linspace(0, T, J)``:

:func:`slsqp_reach`
    The paper's method as a Python user would redo it (the analogue of Matlab's ``fmincon``):
    ``scipy.optimize.minimize(method="SLSQP")`` over the K primitive weights, on the
    objective and constraints of the :class:`~primopt.reach.reacher.Reacher`'s Ipopt path, with
    finite-difference gradients.
:func:`ik_track`
    A differential inverse-kinematics tracker (``pin-pink`` with the DAQP QP solver) of the
    same minimum-jerk straight hand path, inside the joint limits. No primitives: the
    redundancy is resolved by minimum-norm joint steps. With an asked clearance, pink's
    collision barrier keeps the arm's capsules away from the scene's obstacles.
:class:`ProMPBaseline`
    A probabilistic movement primitive (``movement_primitives.promp.ProMP``) learnt from the
    database's joint trajectories and conditioned on the start posture and on an IK goal
    posture of the target.

May use: numpy, pinocchio, SciPy, pin-pink, movement-primitives (the ``baselines`` extra,
imported where used, checked by :mod:`primopt.extras`), :mod:`primopt.arm`,
:mod:`primopt.database`, :mod:`primopt.errors`, :mod:`primopt.ik`, :mod:`primopt.metrics`,
:mod:`primopt.movement`, :mod:`primopt.scene`, :mod:`primopt.reach.capsules`,
:mod:`primopt.reach.clearance`,
:mod:`primopt.reach.reacher`.
"""

from __future__ import annotations

import time

import numpy as np
import pinocchio as pin

from primopt.arm import ArmModel
from primopt.database import Database
from primopt.errors import InputError, SolverError
from primopt.extras import require
from primopt.ik import solve_ik, solve_pose_ik
from primopt.metrics import min_jerk
from primopt.movement import as_vector
from primopt.reach.capsules import CapsuleKinematics
from primopt.reach.clearance import AskedClearance, PathCheck
from primopt.reach.reacher import Reacher, ReachResult
from primopt.scene import ArmBodies

#: SLSQP's exit mode for a linearised problem whose constraints are incompatible.
_SLSQP_INCOMPATIBLE = 4
#: Entries kept in the SLSQP evaluation cache (the K + 1 points of a gradient and a few more).
_CACHE_SIZE = 256
#: Fitting methods of :class:`ProMPBaseline`.
PROMP_METHODS = ("regression", "imitate")


# ---------------------------------------------------------------------------------- SLSQP
class _ReachNLP:
    """Objective and terminal residual of one reach query, evaluated once per weight vector.

    SLSQP asks for the objective and the constraints at the same points (the iterate, the
    line search points, and the K finite-difference points of each gradient) in separate
    calls: both are computed from one trajectory evaluation and cached.
    """

    def __init__(self, reacher: Reacher, q0: np.ndarray, target: np.ndarray) -> None:
        self.reacher, self.q0, self.target = reacher, q0, target
        self.mean = None if reacher.prior is None else reacher.prior.mean(q0, target)
        self.cache: dict[bytes, tuple[float, np.ndarray]] = {}
        self.evaluations = 0

    def trajectory(self, alpha: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Postures (J, n) rad, hand (J, 3) m and minimum-jerk reference (J, 3) m."""
        return self.reacher.trajectory(alpha, self.q0, self.target, self.mean)

    def prior_term(self, alpha: np.ndarray) -> float:
        """The reacher's weight prior ``w sum_k (alpha_k - m_k)^2 / v_k`` (0 without one)."""
        return self.reacher.prior_term(alpha, self.mean)

    def evaluate(self, alpha: np.ndarray) -> tuple[float, np.ndarray]:
        """NLP objective (with the prior) and terminal residual f(q_J) - target (3,) m."""
        alpha = np.asarray(alpha, dtype=float)
        key = alpha.tobytes()
        if key not in self.cache:
            _, hand, ref = self.trajectory(alpha)
            if len(self.cache) >= _CACHE_SIZE:
                self.cache.clear()
            total = self.reacher.path_cost(hand, ref) + self.prior_term(alpha)
            self.cache[key] = (total, hand[-1] - self.target)
            self.evaluations += 1
        return self.cache[key]


def reach_objective(reacher: Reacher, q0: object, target: object, alpha: object) -> float:
    """The objective of the reacher's Ipopt NLP at weights ``alpha`` (K,).

    The hand objective over all J samples (m for ``paper``, m^2 for ``squared``) plus, when
    the reacher has a weight prior (``reacher.prior``), its term. This is what
    :func:`slsqp_reach` minimises; ``ReachResult.cost`` is the hand objective alone.
    """
    q0 = reacher.arm.check_posture("q0", q0)
    target = as_vector("target", target, 3)
    return _ReachNLP(reacher, q0, target).evaluate(as_vector("alpha", alpha, reacher.settings.k))[0]


def _limit_rows(reacher: Reacher, q0: np.ndarray):
    """The joint limits at the reacher's row samples as a linear constraint on the weights (rad)."""
    from scipy.optimize import LinearConstraint

    return LinearConstraint(*reacher.limit_rows(q0))


def slsqp_reach(
    reacher: Reacher,
    q0: object,
    target: object,
    warm: np.ndarray | None = None,
    *,
    maxiter: int = 500,
    ftol: float = 1e-10,
) -> ReachResult:
    """Answer a reach query with SciPy's SLSQP and finite-difference gradients.

    The NLP is the one of the reacher's Ipopt path (``solver="ipopt"``): the objective
    of ``reacher.settings.objective`` summed over **all** J samples (unlike the GN solver,
    which leaves the constrained last sample out of its model; at a point that meets the
    terminal constraint the two differ by the constant ``eps`` for ``paper``, by 0 for
    ``squared``) plus the reacher's weight prior term when it has one
    (:func:`reach_objective`), the joint limits (imposed ``1e-7`` rad inside, as the
    reacher's) at its row samples as linear inequalities in the weights, and f(q_J) = target
    when ``exact_target``. The gradients of the objective and of the terminal constraint are
    SciPy's default forward differences (absolute step 1.5e-8); the limit rows are linear
    and given with their exact matrix, as ``fmincon`` takes its ``A, b``. The trajectory is
    evaluated by the reacher's CasADi function (:meth:`Reacher.trajectory`).

    SLSQP has no restoration phase: from a warm start far from meeting the terminal
    constraint inside the limits it can stall (``failed``, "Positive directional derivative
    for linesearch") where the GN solver restores feasibility (docs/benchmarks.md, "Figures
    moved out of the reach modules' docstrings").

    Parameters
    ----------
    reacher
        The reach problem (any solver setting: only its data are used).
    q0
        Start posture, shape (n,), rad, inside the limits.
    target
        Hand target, shape (3,), m.
    warm
        Initial weights, shape (K,); default: ``reacher.warm_start(q0, target)`` (as
        :meth:`Reacher.solve`). They need not satisfy the limits.
    maxiter
        SLSQP's iteration limit.
    ftol
        SLSQP's ``ftol`` on the objective divided by its value at the initial weights, i.e.
        a relative tolerance (the ``squared`` objective is ~1e-6 m^2, where an absolute
        1e-10 stops SLSQP far from the optimum).

    Returns
    -------
    ReachResult
        Filled as :meth:`Reacher.solve` fills it: status by the same rules (``ok`` when SLSQP
        reports success, the limits hold and, with ``exact_target``, the final error is at
        most ``final_tol_m``; ``infeasible`` when SLSQP finds the linearised constraints
        incompatible or converges outside those bounds; ``failed`` otherwise),
        ``solve_ms`` the wall time of ``minimize``, ``iterations`` SLSQP's ``nit``,
        ``solver_status`` its message and ``cost`` the hand objective over all J
        samples (without the prior, as :meth:`Reacher.solve` reports it).

    Raises
    ------
    InputError
        If ``q0``, ``target`` or ``warm`` have the wrong size or are not finite, ``q0`` is
        outside the limits, or ``maxiter`` or ``ftol`` are out of range.
    """
    from scipy.optimize import minimize

    q0 = reacher.arm.check_posture("q0", q0)
    target = as_vector("target", target, 3)
    s = reacher.settings
    x0 = reacher.warm_start(q0, target) if warm is None else as_vector("warm", warm, s.k)
    if isinstance(maxiter, bool) or not isinstance(maxiter, int | np.integer) or maxiter < 1:
        raise InputError("maxiter", maxiter, "a positive iteration limit")
    if not (np.isfinite(ftol) and 0 < ftol < 1):
        raise InputError("ftol", ftol, "a relative tolerance in (0, 1)")
    nlp = _ReachNLP(reacher, q0, target)
    scale = 1.0 / max(nlp.evaluate(x0)[0], 1e-300)
    constraints: list[object] = [_limit_rows(reacher, q0)]
    if s.exact_target:
        constraints.append({"type": "eq", "fun": lambda a: nlp.evaluate(a)[1]})
    start = time.perf_counter()
    res = minimize(
        lambda a: scale * nlp.evaluate(a)[0],
        x0,
        method="SLSQP",
        constraints=constraints,
        options={"maxiter": int(maxiter), "ftol": float(ftol)},
    )
    elapsed = time.perf_counter() - start
    alpha = np.array(res.x, dtype=float)
    q, hand, ref = nlp.trajectory(alpha)
    final = float(np.linalg.norm(hand[-1] - target))
    margin = float(np.min(np.minimum(q - reacher.arm.lower, reacher.arm.upper - q)))
    status = reacher.status(bool(res.success), res.status == _SLSQP_INCOMPATIBLE, final, margin)
    return ReachResult(
        status=status,
        k=s.k,
        final_error_m=final,
        max_path_error_m=float(np.max(np.linalg.norm(hand - ref, axis=1))),
        solve_ms=1e3 * elapsed,
        iterations=int(res.nit),
        alpha=alpha,
        q=q,
        hand=hand,
        reference=ref,
        joint_limit_margin_rad=margin,
        solver_status=str(res.message),
        cost=reacher.path_cost(hand, ref),
        q0=np.array(q0, dtype=float),
        target=np.array(target, dtype=float),
    )


# ------------------------------------------------------------------------ differential IK
def _positive_int(name: str, value: object, smallest: int) -> int:
    """Return ``value`` as an int >= ``smallest`` or raise :class:`InputError`."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < smallest:
        raise InputError(name, value, f"an integer >= {smallest}")
    return int(value)


def ik_track(
    arm: ArmModel,
    q0: object,
    target: object,
    duration: float = 1.0,
    samples: int = 100,
    substeps: int = 10,
    *,
    damping: float = 1e-12,
    primal_tol: float = 1e-10,
    clearance: AskedClearance | None = None,
    capsules: CapsuleKinematics | None = None,
    barrier_rate: float = 0.5,
    velocity_limits: bool = False,
) -> np.ndarray:
    """Track the minimum-jerk straight hand path by differential IK inside the joint limits.

    The hand reference is :func:`primopt.metrics.min_jerk` from ``arm.hand(q0)`` to
    ``target`` over ``duration``. Each of the ``substeps`` steps per sample interval
    (``dt = duration / ((samples - 1) substeps)``) solves pink's IK QP

        min |J dq - (g(t + dt) - f(q))|^2 + damping |dq|^2
        s.t. q + dq inside the limits (``pink.limits.ConfigurationLimit``, gain 0.5)

    with a ``pink.tasks.FrameTask`` on the tip frame (position cost 1, orientation cost 0,
    its target orientation the current one) and DAQP, and integrates q + dq. The target of
    each step is the reference at the *end* of the step, so the commanded velocity is the
    feed-forward ``(g(t + dt) - g(t)) / dt`` plus the dead-beat feedback
    ``(g(t) - f(q)) / dt``. The redundancy (n joints for 3 coordinates) is resolved by the
    minimum-norm step (the ``damping`` term); no velocity limits are imposed (the reach
    problem has none) unless ``velocity_limits``. Each integrated posture is clipped into
    the limits, a correction of at most ``primal_tol`` (DAQP's feasibility tolerance on the
    limit rows), so that every sample is inside them exactly.

    Parameters
    ----------
    arm
        A fixed-base arm of revolute joints.
    q0
        Start posture, shape (n,), rad, inside the limits.
    target
        Hand target, shape (3,), m.
    duration
        Movement duration T, s.
    samples
        J, the number of returned samples (t_j = linspace(0, T, J)).
    substeps
        IK steps per sample interval.
    damping
        Tikhonov damping of the joint step (pink's ``damping``), cost per rad^2.
    primal_tol
        DAQP's primal feasibility tolerance, rad (its default, 1e-6, lets a joint pass its
        limit by more than pink's own limit check accepts).
    clearance
        With obstacles (or the self-collision pairs), pink's collision barrier
        (``pink.barriers.SelfCollisionBarrier``, whose pairs may be any of the collision
        model's) on the pairs of :class:`primopt.reach.clearance.PathCheck`: the arm's
        capsules and the scene's obstacles as coal shapes in a pinocchio GeometryModel, its
        ``d_min`` the asked clearance, m. The barrier asks each step to keep
        ``d - d_min >= (1 - barrier_rate) (d_k - d_min)`` to first order; it knows nothing of
        the target, so the hand stops where the obstacle blocks the straight path. Not
        checked here: measure the answer with ``PathCheck.nearest``.
    capsules
        The arm's capsules and their kinematics (default
        :class:`primopt.reach.capsules.CapsuleKinematics` of :meth:`primopt.scene.ArmBodies.of`,
        a reacher's ``capsules`` saves building them); with ``clearance``.
    barrier_rate
        The share in (0, 1] of its distance beyond the clearance that one step may close
        (pink's barrier gain times the step's dt). Its safe-displacement term is off: its
        safe displacement is zero for this barrier, so the term would only damp the steps.
    velocity_limits
        Whether the URDF's joint velocity limits bound the steps too
        (``pink.limits.VelocityLimit``, rad/s). With the barrier they are needed: where the
        barrier and the joint limits leave the hand few directions, the minimum-norm step
        of the dead-beat task becomes a large swing of the wrist, and the next step's
        barrier rows are linearised far from the path (docs/benchmarks.md).

    Returns
    -------
    numpy.ndarray
        Joint trajectory, shape (J, n), rad; row 0 is ``q0``. An unreachable target is not
        an error: the hand then lags behind the path (measure it with ``arm.hand``).

    Raises
    ------
    InputError
        If an argument is of the wrong size, not finite or out of range.
    SolverError
        If an IK QP has no solution.
    """
    for module in ("pink", "qpsolvers"):
        require(module, "baselines", "ik_track needs pin-pink and qpsolvers")
    import pink
    from pink.exceptions import NoSolutionFound
    from pink.limits import ConfigurationLimit, VelocityLimit
    from pink.tasks import FrameTask

    q0 = arm.check_posture("q0", q0)
    target = as_vector("target", target, 3)
    if not (np.isfinite(duration) and duration > 0):
        raise InputError("duration", duration, "a positive number of seconds")
    samples = _positive_int("samples", samples, 2)
    substeps = _positive_int("substeps", substeps, 1)
    if not (np.isfinite(damping) and damping > 0):
        raise InputError("damping", damping, "a positive damping weight")
    if not (np.isfinite(primal_tol) and 0 < primal_tol <= 1e-6):
        raise InputError("primal_tol", primal_tol, "a tolerance in (0, 1e-6] rad")
    if arm.model.nq != arm.n or arm.model.nv != arm.n:
        raise InputError("arm", arm.name, "a fixed-base arm of 1-DOF joints (nq = nv = n)")
    if not (np.isfinite(barrier_rate) and 0 < barrier_rate <= 1):
        raise InputError("barrier_rate", barrier_rate, "a share in (0, 1]")
    if not isinstance(velocity_limits, bool):
        raise InputError("velocity_limits", velocity_limits, "true or false")
    if clearance is not None and not isinstance(clearance, AskedClearance):
        raise InputError("clearance", clearance, "an AskedClearance or None")
    if capsules is not None and not isinstance(capsules, CapsuleKinematics):
        raise InputError("capsules", capsules, "the arm's CapsuleKinematics or None")
    model = pin.Model(arm.model)  # pink adds attributes to the model: keep the arm's clean
    steps = (samples - 1) * substeps
    dt = float(duration) / steps
    collision, barriers = _collision_barrier(arm, clearance, capsules, barrier_rate / dt)
    configuration = pink.Configuration(model, model.createData(), q0, collision_model=collision)
    task = FrameTask(arm.tip_frame, position_cost=1.0, orientation_cost=0.0)
    limits = [ConfigurationLimit(model)] + ([VelocityLimit(model)] if velocity_limits else [])
    reference = min_jerk(arm.hand(q0), target, np.linspace(0.0, 1.0, steps + 1))
    out = np.empty((samples, arm.n))
    out[0] = q0
    for i in range(1, steps + 1):
        rotation = configuration.get_transform_frame_to_world(arm.tip_frame).rotation
        task.set_target(pin.SE3(rotation, reference[i]))
        try:
            v = pink.solve_ik(
                configuration,
                [task],
                dt,
                solver="daqp",
                damping=damping,
                limits=limits,
                barriers=barriers,
                primal_tol=primal_tol,
            )
        except NoSolutionFound as error:
            raise SolverError(f"IK step {i} of {steps}: {error}", "no_solution") from error
        q = np.clip(configuration.integrate(v, dt), arm.lower, arm.upper)
        configuration.update(q)
        if i % substeps == 0:
            out[i // substeps] = q
    return out


def _collision_barrier(
    arm: ArmModel, clearance: AskedClearance | None, capsules: CapsuleKinematics | None, gain: float
) -> tuple[pin.GeometryModel | None, list[object]]:
    """The collision model and pink's barrier on its pairs (gain 1/s), or (None, []) if none."""
    if clearance is None or not clearance.active:
        return None, []
    from pink.barriers import SelfCollisionBarrier

    capsules = CapsuleKinematics(ArmBodies.of(arm)) if capsules is None else capsules
    bodies = capsules.bodies
    pairs = []
    if clearance.self_collision:
        pairs = bodies.self_pairs(arm.rest_posture, clearance.clearance_m, clearance.disabled)
    geometry = PathCheck(capsules, clearance, pairs).geom
    if not geometry.collisionPairs:
        return None, []
    barrier = SelfCollisionBarrier(
        len(geometry.collisionPairs),
        gain=gain,
        safe_displacement_gain=0.0,
        d_min=clearance.clearance_m,
    )
    return geometry, [barrier]


# --------------------------------------------------------------------------------- ProMP
def limit_violation(arm: ArmModel, q: np.ndarray) -> float:
    """Largest excess of postures ``q`` (J, n) rad over the joint limits, rad (<= 0 inside)."""
    q = np.asarray(q, dtype=float)
    return float(np.max(np.maximum(arm.lower - q, q - arm.upper)))


class ProMPBaseline:
    """A ProMP over whole joint trajectories, conditioned on a start and a goal posture.

    ``movement_primitives.promp.ProMP`` with ``n_dims`` = n and ``n_weights_per_dim``
    normalised Gaussian basis functions per joint (centres evenly spaced over the phase
    t / T in [0, 1]; the library normalises time by the duration). Conditioning is exact
    (zero observation covariance). The generated trajectory is the conditioned mean, **not
    clipped** into the joint limits (clipping would break the conditioning and the
    smoothness); :func:`limit_violation` tells whether it leaves them.

    Parameters
    ----------
    n_weights_per_dim
        Basis functions per joint (20: on the paper database, J = 100, the RBF fit of a
        movement is within 0.9 mrad (median; 4.8 mrad at worst), of the mean movement
        within 0.4 mrad).
    method
        ``regression`` (default): least-squares weights of each demonstration (those of
        ``ProMP.weights``), their mean and sample covariance plus ``ridge`` I (the maximum-
        likelihood ProMP of Paraschos et al. 2013); fast and O(M) in memory.
        ``imitate``: the library's EM (``ProMP.imitate``), which holds M (nJ x nJ) matrices:
        ~0.35 s and 3.5 MB per 100-sample demonstration, too heavy for a full database.
    ridge
        ``regression``: added to the weight covariance, rad^2, so that it is invertible with
        fewer demonstrations than weights.
    """

    def __init__(
        self, n_weights_per_dim: int = 20, *, method: str = "regression", ridge: float = 1e-8
    ) -> None:
        self.n_weights_per_dim = _positive_int("n_weights_per_dim", n_weights_per_dim, 2)
        if method not in PROMP_METHODS:
            raise InputError("method", method, f"one of {', '.join(PROMP_METHODS)}")
        if not (np.isfinite(ridge) and ridge >= 0):
            raise InputError("ridge", ridge, "a variance >= 0 rad^2")
        self.method, self.ridge = method, float(ridge)
        self.promp = None
        self.samples, self.duration, self.n = 0, 1.0, 0

    @classmethod
    def from_database(cls, db: Database, **options: object) -> ProMPBaseline:
        """Fit to the converged movements of ``db`` (their median duration, s)."""
        q = db.q[db.converged]
        if len(q) < 2:
            raise InputError("database", int(len(q)), "at least 2 converged movements")
        duration = float(np.median(db.duration[db.converged]))
        return cls(**options).fit(q.transpose(0, 2, 1), duration)

    def times(self) -> np.ndarray:
        """A fresh array of the J sample times, s (the library normalises it in place)."""
        return np.linspace(0.0, self.duration, self.samples)

    def fit(self, q_trajectories: np.ndarray, duration: float) -> ProMPBaseline:
        """Learn the ProMP from joint trajectories (M, J, n) rad sampled over ``duration`` s."""
        require("movement_primitives", "baselines", "ProMPBaseline needs movement-primitives")
        from movement_primitives.promp import ProMP

        y = np.asarray(q_trajectories, dtype=float)
        if y.ndim != 3 or y.shape[0] < 2 or y.shape[1] < 2 or not np.all(np.isfinite(y)):
            raise InputError(
                "q_trajectories", y.shape, "finite joint trajectories (M, J, n), M >= 2, J >= 2"
            )
        if not (np.isfinite(duration) and duration > 0):
            raise InputError("duration", duration, "a positive number of seconds")
        m, self.samples, self.n = y.shape
        self.duration = float(duration)
        promp = ProMP(n_dims=self.n, n_weights_per_dim=self.n_weights_per_dim)
        if self.method == "imitate":
            promp.imitate(np.tile(self.times(), (m, 1)), y)
        else:
            w = self._least_squares_weights(promp, y)
            cov = np.cov(w, rowvar=False) + self.ridge * np.eye(promp.n_weights)
            promp.from_weight_distribution(w.mean(axis=0), cov)
        self.promp = promp
        return self

    def _least_squares_weights(self, promp: object, y: np.ndarray) -> np.ndarray:
        """Least-squares weights (M, n_weights) of trajectories ``y`` (M, J, n).

        What ``ProMP.weights`` computes one trajectory at a time (62 ms each at J = 100, a
        minute for a 1024-movement database), for all at once: the basis matrix is read
        off the library through ``trajectory_from_weights`` of the unit weight vectors.
        """
        unit = np.eye(promp.n_weights)
        basis = np.stack(
            [promp.trajectory_from_weights(self.times(), e).T.ravel() for e in unit], axis=1
        )  # (n J, n_weights), joint-major rows as the library flattens Y
        flat = y.transpose(0, 2, 1).reshape(len(y), -1)  # (M, n J)
        return np.linalg.lstsq(basis, flat.T, rcond=None)[0].T

    def mean_trajectory(self, promp: object | None = None) -> np.ndarray:
        """Mean trajectory (J, n) rad of the fitted (or a conditioned) ProMP."""
        self._check_fitted()
        promp = self.promp if promp is None else promp
        return np.array(promp.mean_trajectory(self.times()))

    def generate(
        self,
        arm: ArmModel,
        q0: object,
        target: object,
        *,
        ik_margin: float = 0.02,
        rotation: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, float]:
        """A movement from ``q0`` to a posture that puts the hand on ``target``.

        The goal posture is ``solve_ik(arm.model, arm.tip_id, target, q0, margin=ik_margin)``
        (seeded at q0, ``ik_margin`` rad inside the limits); with ``rotation`` (3, 3), the
        tip's asked end orientation in the base frame, :func:`primopt.ik.solve_pose_ik`'s.
        The ProMP is conditioned on q0 at t = 0 and on the goal posture at t = T (the goal
        first: the start, where the arm is, is then met to round-off of the last
        conditioning).

        Returns
        -------
        tuple
            The conditioned mean trajectory (J, n) rad (not clipped into the limits), the
            goal posture (n,) rad and the time of the two conditionings, ms (not the IK's).

        Raises
        ------
        InputError
            If the ProMP is not fitted or is not for ``arm``'s n joints, or ``q0``/``target``
            are invalid.
        SolverError
            If the IK of the target does not converge (no goal posture to condition on).
        """
        self._check_fitted()
        if arm.n != self.n:
            raise InputError("arm", arm.n, f"an arm of the ProMP's {self.n} joints")
        q0 = arm.check_posture("q0", q0)
        target = as_vector("target", target, 3)
        if rotation is None:
            ik = solve_ik(arm.model, arm.tip_id, target, q0, margin=ik_margin)
        else:
            ik = solve_pose_ik(
                arm.model, arm.tip_id, target, q0, rotation=rotation, margin=ik_margin
            )
        if not ik.converged:
            raise SolverError(
                f"IK of target {target.tolist()} stopped {ik.error_m:.3g} m away",
                "ik_not_converged",
                {"error_m": ik.error_m, "iterations": ik.iterations},
            )
        goal = np.array(ik.q)
        start = time.perf_counter()
        promp = self.promp.condition_position(goal, t=self.duration, t_max=self.duration)
        promp = promp.condition_position(q0, t=0.0, t_max=self.duration)
        elapsed = time.perf_counter() - start
        return self.mean_trajectory(promp), goal, 1e3 * elapsed

    def _check_fitted(self) -> None:
        if self.promp is None:
            raise InputError("ProMPBaseline", "not fitted", "a ProMP fitted by fit()")
