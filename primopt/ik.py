"""Numeric inverse kinematics of one frame of a pinocchio model: its position, or its pose.

Used to build initial guesses for the optimal-control solver and to check that targets are
reachable inside the joint limits. The solver is damped least squares on the 3 position rows of
the ``LOCAL_WORLD_ALIGNED`` frame Jacobian; the redundancy of the arm (n joints for a 3D task) is
resolved by a small pull toward the initial posture projected on the null space of the task, and
the joint limits (shrunk by a margin) are enforced by clamping every step. Everything is
deterministic: the same inputs always give the same answer.

:func:`solve_pose_ik` adds an orientation of the frame to the position: the whole rotation
(3 more rows of the frame Jacobian, the error ``log3(R_target R')`` in the base frame), or
only the direction of the frame's z axis (the 2 angular rows across that axis: the rotation
about it stays free). :func:`reachable_pose` tries several initial postures: the reach's
pre-check of an asked hand pose (:mod:`primopt.handpose`).
May use: numpy, pinocchio, :mod:`primopt.errors`, :mod:`primopt.movement`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from primopt.errors import InputError, ModelError
from primopt.movement import as_vector

#: Damping of the least-squares step, m (regularises the step near singular postures).
DAMPING = 1e-3
#: Extra damping per metre of requested correction (Levenberg-Marquardt style: strong far from
#: the target, vanishing as the solve converges), dimensionless.
DAMPING_PER_ERROR = 1.0
#: Gain of the null-space pull toward the initial posture, per iteration (dimensionless).
NULL_SPACE_GAIN = 0.1
#: Largest task-space correction asked for in one iteration, m.
MAX_TASK_STEP_M = 0.1
#: Singular values below this fraction of the largest one count as zero in the null space.
RANK_RTOL = 1e-8
#: Largest orientation correction asked for in one iteration of :func:`solve_pose_ik`, rad.
MAX_ANGLE_STEP_RAD = 0.3
#: Length that weighs an orientation error against a position error in the pose steps, m/rad.
ANGLE_LENGTH_M = 0.1
#: A pose solve stops when its weighted error has not decreased by a tenth of a percent over
#: this many iterations (stuck on a limit or in a local minimum: the next seed is tried).
STALL_ITER = 10


@dataclass(frozen=True)
class IKResult:
    """The outcome of an inverse-kinematics solve.

    Parameters
    ----------
    q
        Final posture, shape (n,), rad, always inside the (margin-shrunk) joint limits.
    error_m
        Distance from the frame to the target at ``q``, m.
    converged
        Whether ``error_m`` is within the tolerance that was asked for.
    iterations
        Number of steps taken.
    angle_error_rad
        Angle between the frame's orientation and the asked one at ``q`` (:func:`solve_pose_ik`;
        0 for a position solve), rad.
    """

    q: np.ndarray
    error_m: float
    converged: bool
    iterations: int
    angle_error_rad: float = 0.0

    def __post_init__(self) -> None:
        q = np.asarray(self.q, dtype=float).reshape(-1)
        q = as_vector("q", q, q.size).copy()
        q.setflags(write=False)
        object.__setattr__(self, "q", q)
        if not (np.isfinite(self.error_m) and self.error_m >= 0.0):
            raise InputError("error_m", self.error_m, "a finite distance >= 0 m")
        object.__setattr__(self, "error_m", float(self.error_m))
        object.__setattr__(self, "converged", bool(self.converged))
        if int(self.iterations) != self.iterations or self.iterations < 0:
            raise InputError("iterations", self.iterations, "an integer >= 0")
        object.__setattr__(self, "iterations", int(self.iterations))
        if not (np.isfinite(self.angle_error_rad) and self.angle_error_rad >= 0.0):
            raise InputError("angle_error_rad", self.angle_error_rad, "a finite angle >= 0 rad")
        object.__setattr__(self, "angle_error_rad", float(self.angle_error_rad))


def _bounds(
    model: pin.Model, margin: float, box: tuple[np.ndarray, np.ndarray] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Return the joint limits (within ``box``, when given) shrunk by ``margin``, (n,) rad each."""
    if model.nq != model.nv:
        raise ModelError(
            f"inverse kinematics needs one coordinate per joint velocity, got nq={model.nq} "
            f"and nv={model.nv} (continuous or free joints are not supported)"
        )
    lower = np.asarray(model.lowerPositionLimit, dtype=float)
    upper = np.asarray(model.upperPositionLimit, dtype=float)
    if box is not None:
        pair = np.asarray(box, dtype=float)
        if pair.shape != (2, model.nq) or np.any(np.isnan(pair)) or np.any(pair[0] > pair[1]):
            raise InputError("bounds", np.shape(box), f"(lower, upper) of {model.nq} joints, rad")
        lower, upper = np.maximum(lower, pair[0]), np.minimum(upper, pair[1])
        if np.any(lower >= upper):
            raise InputError("bounds", pair.tolist(), "a box of positive width within the limits")
    if not (np.all(np.isfinite(lower)) and np.all(np.isfinite(upper)) and np.all(lower < upper)):
        raise ModelError(f"the model needs finite joint limits lower < upper, got {lower}, {upper}")
    if not (np.isfinite(margin) and margin >= 0.0):
        raise InputError("margin", margin, "a finite angle >= 0 rad")
    half_range = float(np.min(upper / 2.0 - lower / 2.0))
    if margin > half_range:
        raise InputError("margin", margin, f"at most half the smallest joint range, {half_range}")
    return lower + margin, upper - margin


def _check_frame(model: pin.Model, frame_id: int) -> int:
    """Return ``frame_id`` as an int (InputError if not an integer, ModelError if absent)."""
    if isinstance(frame_id, bool) or not isinstance(frame_id, int | np.integer):
        raise InputError("frame_id", frame_id, "an integer frame index")
    if not 0 <= frame_id < len(model.frames):
        raise ModelError(f"frame index {frame_id} out of range: the model has {len(model.frames)}")
    return int(frame_id)


def _step(
    jac: np.ndarray, error: np.ndarray, pull: np.ndarray, free: np.ndarray, damping: float
) -> np.ndarray:
    """Return one damped least-squares step restricted to the free joints.

    Parameters
    ----------
    jac
        Position Jacobian, shape (3, n), m/rad.
    error
        Task-space correction to realise, shape (3,), m.
    pull
        Desired joint motion of the secondary task, shape (n,), rad.
    free
        Which joints may move, shape (n,), bool.
    damping
        Damping of the least-squares step, m.

    Returns
    -------
    numpy.ndarray
        Joint step, shape (n,), rad, zero on the joints that are not free.
    """
    step = np.zeros(jac.shape[1])
    jac_free = jac[:, free]
    if jac_free.shape[1] == 0:
        return step
    u, s, vt = np.linalg.svd(jac_free, full_matrices=False)
    primary = vt.T @ ((s / (s**2 + damping**2)) * (u.T @ error))
    rows = vt[s > RANK_RTOL * max(float(s[0]), RANK_RTOL)]
    secondary = pull[free] - rows.T @ (rows @ pull[free])
    step[free] = primary + secondary
    return step


def solve_ik(
    model: pin.Model,
    frame_id: int,
    target: np.ndarray,
    q_init: np.ndarray,
    *,
    margin: float = 0.0,
    tol: float = 1e-6,
    max_iter: int = 200,
    bounds: tuple[np.ndarray, np.ndarray] | None = None,
) -> IKResult:
    """Find a posture that brings a frame to a target position inside the joint limits.

    Parameters
    ----------
    model
        Pinocchio model with one coordinate per joint (revolute or prismatic joints) and
        finite joint limits.
    frame_id
        Index of the frame to place (``model.getFrameId(name)``).
    target
        Target position of the frame in the world (base) frame, shape (3,), m.
    q_init
        Initial posture, shape (n,), rad; clamped into the limits first. The redundancy is
        resolved toward it.
    margin
        Distance kept from every joint limit, rad: the result lies in
        ``[lower + margin, upper - margin]``.
    tol
        Position tolerance, m: the solve has converged when the frame is within ``tol`` of the
        target.
    max_iter
        Largest number of steps.
    bounds
        A box (lower (n,), upper (n,)) rad the posture is also kept in (its intersection
        with the joint limits, then shrunk by ``margin``), or None: the joint limits alone.

    Returns
    -------
    IKResult
        The last posture reached. An unreachable target is not an error: the result then has
        ``converged=False`` and the remaining distance in ``error_m``.

    Raises
    ------
    InputError
        If ``target`` or ``q_init`` have the wrong size or are not finite, or ``margin``,
        ``tol``, ``max_iter`` or ``bounds`` are out of range.
    ModelError
        If the model has no frame ``frame_id``, joints without a single coordinate, or
        infinite joint limits.
    """
    frame_id, lower, upper, target, q_home = _problem(
        model, frame_id, target, q_init, margin, max_iter, bounds
    )
    if not (np.isfinite(tol) and tol > 0.0):
        raise InputError("tol", tol, "a finite distance > 0 m")

    data = model.createData()
    q = q_home.copy()
    iterations = 0
    while True:
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacement(model, data, frame_id)
        error = target - data.oMf[frame_id].translation
        error_m = float(np.linalg.norm(error))
        if error_m <= tol or iterations == max_iter:
            break
        if error_m > MAX_TASK_STEP_M:
            error = error * (MAX_TASK_STEP_M / error_m)
        damping = float(np.hypot(DAMPING, DAMPING_PER_ERROR * np.linalg.norm(error)))
        jac = pin.getFrameJacobian(model, data, frame_id, pin.LOCAL_WORLD_ALIGNED)[:3]
        q = _clamped_step(jac, error, NULL_SPACE_GAIN * (q_home - q), q, lower, upper, damping)
        iterations += 1
    return IKResult(q=q, error_m=error_m, converged=error_m <= tol, iterations=iterations)


def _problem(
    model: pin.Model,
    frame_id: int,
    target: np.ndarray,
    q_init: np.ndarray,
    margin: float,
    max_iter: int,
    bounds: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The checked inputs of one solve (``bounds``: :func:`solve_ik`'s box, or None).

    Returns the frame id, the lower and upper bounds (n,) rad, the target (3,) m and the
    initial posture (n,) rad clipped into the bounds.
    """
    frame_id = _check_frame(model, frame_id)
    lower, upper = _bounds(model, margin, bounds)
    target = as_vector("target", target, 3)
    q_home = np.clip(as_vector("q_init", q_init, model.nq), lower, upper)
    if isinstance(max_iter, bool) or not isinstance(max_iter, int | np.integer) or max_iter < 1:
        raise InputError("max_iter", max_iter, "an integer >= 1")
    return frame_id, lower, upper, target, q_home


def _clamped_step(
    jac: np.ndarray,
    error: np.ndarray,
    pull: np.ndarray,
    q: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    damping: float,
) -> np.ndarray:
    """The next posture (n,) rad: one damped step toward ``error`` (jac (m, n)), inside the limits.

    Clamping loop: joints whose step would cross a limit are stopped on it and the remaining
    joints re-solve for what is left of the correction.
    """
    free = np.ones(len(q), dtype=bool)
    stopped = np.zeros(len(q))
    for _ in range(len(q)):
        step = stopped + _step(jac, error - jac @ stopped, pull, free, damping)
        over = free & ((q + step < lower) | (q + step > upper))
        if not np.any(over):
            break
        stopped[over] = np.clip(q + step, lower, upper)[over] - q[over]
        free &= ~over
    return np.clip(q + step, lower, upper)


def across(axis: np.ndarray) -> np.ndarray:
    """Two unit vectors (2, 3) orthogonal to the unit ``axis`` (3,) and to each other."""
    other = np.eye(3)[int(np.argmin(np.abs(axis)))]
    first = np.cross(axis, other)
    first /= np.linalg.norm(first)
    return np.array([first, np.cross(axis, first)])


def _orientation_rows(
    rotation: np.ndarray, jac_w: np.ndarray, goal: np.ndarray | None, axis: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray, float]:
    """The angular rows of a pose step: (rows (m, n), their error (m,) rad, the angle rad).

    ``rotation`` (3, 3) the frame's, ``jac_w`` (3, n) its angular Jacobian in the base frame;
    ``goal`` (3, 3) the asked rotation, or ``axis`` (3,) the asked direction of its z axis.
    """
    if goal is not None:
        turn = np.asarray(pin.log3(goal @ rotation.T))  # exp(turn) R = goal, base frame
        return jac_w, turn, float(np.linalg.norm(turn))
    z = rotation[:, 2]
    cross = np.cross(z, axis)
    angle = float(np.arctan2(np.linalg.norm(cross), z @ axis))
    if np.linalg.norm(cross) > 1e-12:
        turn = angle * cross / np.linalg.norm(cross)
    else:  # along the axis or against it: any turn across z
        turn = angle * across(z)[0]
    basis = across(z)  # a turn about z leaves the axis where it is: not a row
    return basis @ jac_w, basis @ turn, angle


def solve_pose_ik(
    model: pin.Model,
    frame_id: int,
    target: np.ndarray,
    q_init: np.ndarray,
    *,
    rotation: np.ndarray | None = None,
    axis: np.ndarray | None = None,
    margin: float = 0.0,
    tol: float = 1e-6,
    angle_tol: float = 1e-6,
    max_iter: int = 200,
) -> IKResult:
    """Bring a frame to a target position and orientation inside the joint limits.

    As :func:`solve_ik`, with the frame's orientation too: the whole ``rotation`` (3, 3) in the
    base frame, or only the direction ``axis`` (3,) (unit) of the frame's z axis (exactly one
    of them). The orientation rows are weighed by :data:`ANGLE_LENGTH_M` against the
    position's; the null-space pull works on what the pose leaves free. A solve whose error
    stops falling (:data:`STALL_ITER`) ends before ``max_iter``.

    Returns
    -------
    IKResult
        The last posture reached; ``converged`` when within ``tol`` (m) of the target and
        ``angle_tol`` (rad) of the orientation (``angle_error_rad``).

    Raises
    ------
    InputError
        As :func:`solve_ik`; also when not exactly one of ``rotation`` and ``axis`` is given, or
        either is not a rotation matrix or a unit vector.
    ModelError
        As :func:`solve_ik`.
    """
    frame_id, lower, upper, target, q_home = _problem(
        model, frame_id, target, q_init, margin, max_iter
    )
    goal, axis = _check_orientation(rotation, axis)
    for name, value, unit in (("tol", tol, "m"), ("angle_tol", angle_tol, "rad")):
        if not (np.isfinite(value) and value > 0.0):
            raise InputError(name, value, f"a finite tolerance > 0 {unit}")
    data = model.createData()
    q = q_home.copy()
    iterations = 0
    best, since = np.inf, 0  # the least weighted error so far, iterations since it fell
    while True:
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacement(model, data, frame_id)
        placement = data.oMf[frame_id]
        error = target - placement.translation
        error_m = float(np.linalg.norm(error))
        jac = pin.getFrameJacobian(model, data, frame_id, pin.LOCAL_WORLD_ALIGNED)
        rows, turn, angle = _orientation_rows(placement.rotation, jac[3:], goal, axis)
        if (error_m <= tol and angle <= angle_tol) or iterations == max_iter:
            break
        weighted = error_m + ANGLE_LENGTH_M * angle
        best, since = (weighted, 0) if weighted < (1.0 - 1e-3) * best else (best, since + 1)
        if since >= STALL_ITER:
            break
        if error_m > MAX_TASK_STEP_M:
            error = error * (MAX_TASK_STEP_M / error_m)
        if angle > MAX_ANGLE_STEP_RAD:
            turn = turn * (MAX_ANGLE_STEP_RAD / angle)
        task = np.concatenate([error, ANGLE_LENGTH_M * turn])
        damping = float(np.hypot(DAMPING, DAMPING_PER_ERROR * np.linalg.norm(task)))
        rows = np.vstack([jac[:3], ANGLE_LENGTH_M * rows])
        q = _clamped_step(rows, task, NULL_SPACE_GAIN * (q_home - q), q, lower, upper, damping)
        iterations += 1
    converged = error_m <= tol and angle <= angle_tol
    return IKResult(q, error_m, converged, iterations, angle_error_rad=angle)


def _check_orientation(
    rotation: np.ndarray | None, axis: np.ndarray | None
) -> tuple[np.ndarray | None, np.ndarray | None]:
    """``rotation`` (3, 3) and ``axis`` (3,) checked: exactly one, a rotation or a unit vector."""
    if (rotation is None) == (axis is None):
        raise InputError("rotation/axis", None, "exactly one of a rotation and an axis")
    if rotation is not None:
        goal = np.asarray(rotation, dtype=float)
        if goal.shape != (3, 3) or not np.all(np.isfinite(goal)):
            raise InputError("rotation", np.shape(rotation), "a finite (3, 3) rotation matrix")
        if np.abs(goal.T @ goal - np.eye(3)).max() > 1e-9 or np.linalg.det(goal) < 0:
            raise InputError("rotation", goal.round(6).tolist(), "a rotation matrix (R'R = I)")
        return goal, None
    unit = as_vector("axis", axis, 3)
    if abs(np.linalg.norm(unit) - 1.0) > 1e-9:
        raise InputError("axis", unit.tolist(), "a unit vector")
    return None, unit


def reachable(
    model: pin.Model,
    frame_id: int,
    target: np.ndarray,
    q_seeds: np.ndarray,
    margin: float = 0.0,
    *,
    tol: float = 1e-6,
    max_iter: int = 200,
    bounds: tuple[np.ndarray, np.ndarray] | None = None,
) -> IKResult:
    """Solve the inverse kinematics from several initial postures and return the best result.

    Parameters
    ----------
    model, frame_id, target, margin, tol, max_iter, bounds
        As in :func:`solve_ik`.
    q_seeds
        Initial postures tried in order, shape (S, n), rad, S >= 1.

    Returns
    -------
    IKResult
        The result of the first seed that converges; if none does, the one with the smallest
        remaining error (the earliest seed on ties).

    Raises
    ------
    InputError
        If ``q_seeds`` is not a finite (S, n) array, or as :func:`solve_ik`.
    ModelError
        As :func:`solve_ik`.
    """
    return _first_converged(
        model,
        q_seeds,
        lambda seed: solve_ik(
            model, frame_id, target, seed, margin=margin, tol=tol, max_iter=max_iter, bounds=bounds
        ),
    )


def _first_converged(
    model: pin.Model, q_seeds: np.ndarray, solve: Callable[[np.ndarray], IKResult]
) -> IKResult:
    """``solve`` from each of the initial postures (S, n) rad in turn: the first that converges.

    If none does, the one with the smallest position error plus :data:`ANGLE_LENGTH_M` times its
    angle error (0 for a position solve), the earliest seed on ties.
    """
    seeds = np.asarray(q_seeds, dtype=float)
    if seeds.ndim != 2 or seeds.shape[0] < 1 or seeds.shape[1] != model.nq:
        raise InputError("q_seeds", q_seeds, f"an array of shape (S, {model.nq}) with S >= 1")
    if not np.all(np.isfinite(seeds)):
        raise InputError("q_seeds", q_seeds, "finite joint angles (no nan/inf)")
    results = []
    for seed in seeds:
        result = solve(seed)
        if result.converged:
            return result
        results.append(result)
    return min(results, key=lambda r: r.error_m + ANGLE_LENGTH_M * r.angle_error_rad)


def reachable_pose(
    model: pin.Model,
    frame_id: int,
    target: np.ndarray,
    q_seeds: np.ndarray,
    *,
    rotation: np.ndarray | None = None,
    axis: np.ndarray | None = None,
    margin: float = 0.0,
    tol: float = 1e-6,
    angle_tol: float = 1e-6,
    max_iter: int = 200,
) -> IKResult:
    """:func:`solve_pose_ik` from several initial postures (S, n) rad: the first that converges.

    If none does, the one with the smallest position error plus :data:`ANGLE_LENGTH_M` times its
    angle error (the earliest seed on ties).
    """
    options = {"rotation": rotation, "axis": axis, "margin": margin, "tol": tol}
    return _first_converged(
        model,
        q_seeds,
        lambda seed: solve_pose_ik(
            model, frame_id, target, seed, **options, angle_tol=angle_tol, max_iter=max_iter
        ),
    )
