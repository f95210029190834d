"""Calibration of a person's arm model from their recordings: the chain fitted to the markers.

Two calibrations of one participant's arm (:data:`CALIBRATIONS`):

- ``rigid``: the measured chain (:meth:`primopt.human.model.ArmGeometry.nominal`: tape
  lengths, de Leva's hand) placed by the least-squares rigid transform (Kabsch) of its
  fingertip onto the measured one; 6 parameters.
- ``full``: every kinematic parameter of the chain, :data:`FULL_PARAMETERS` = 21: the
  placement (3 rotation, 3 offset), the upper-arm, forearm and hand vectors (3 each) and
  the fixed rotations of the elbow and wrist joint frames (3 each), fitted by
  ``scipy.optimize.least_squares`` to the measured fingertip and, weighted by
  :data:`LANDMARK_WEIGHT`, to the elbow and wrist joint centres of the static trial
  carried by the marker clusters (which keep the segment lengths anatomical), starting
  from the rigid fit.

The forward kinematics here (:func:`chain_points`) is the chain that
:func:`primopt.human.model.human_urdf` writes (a test checks it against pinocchio's FK of
the URDF). Method and measured numbers: ``docs/mocap.md``.
May use: numpy, scipy, :mod:`primopt.human.model`, :mod:`primopt.human.trials`,
:mod:`primopt.errors`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from primopt.errors import InputError
from primopt.human.model import JOINTS, ArmGeometry, BasePlacement, Subject, fit_base_placement
from primopt.human.trials import RecordedTrial

#: The calibrations of :func:`fit_arm`; the first is the default of the import.
CALIBRATIONS = ("full", "rigid")
#: Parameters fitted by each calibration.
PARAMETERS = {"full": 21, "rigid": 6}
FULL_PARAMETERS = PARAMETERS["full"]
#: Weight of the elbow and wrist joint-centre residuals relative to the fingertip's: small
#: enough that the fingertip dominates, large enough that the segment lengths stay those
#: of the landmarks (docs/mocap.md: 0 lets the forearm grow to 0.47 m).
LANDMARK_WEIGHT = 0.3
#: Typical size of each parameter (scale of the least-squares steps): rad, m, m, rad, m, rad, m.
_SCALE = np.repeat([1.0, 0.05, 0.05, 0.3, 0.05, 0.3, 0.05], 3)


def _axis_rotations(axis: Sequence[float], angles: np.ndarray) -> np.ndarray:
    """Rotations about the unit ``axis`` by ``angles`` (rad, shape (N,)), shape (N, 3, 3)."""
    k = np.array(axis, dtype=float)
    cross = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    s, c = np.sin(angles)[:, None, None], np.cos(angles)[:, None, None]
    return np.eye(3) + s * cross + (1.0 - c) * (cross @ cross)


def geometry_vector(geometry: ArmGeometry) -> np.ndarray:
    """The 21 parameters of ``geometry``, shape (21,): rotation vectors (rad) and vectors (m).

    Order: placement rotation, offset, upper arm, elbow rotation, forearm, wrist rotation,
    hand.
    """
    return np.concatenate(
        [
            Rotation.from_matrix(geometry.placement.rotation).as_rotvec(),
            geometry.placement.offset,
            geometry.upper_arm,
            Rotation.from_matrix(geometry.elbow_rotation).as_rotvec(),
            geometry.forearm,
            Rotation.from_matrix(geometry.wrist_rotation).as_rotvec(),
            geometry.hand,
        ]
    )


def _parts(x: np.ndarray) -> tuple[np.ndarray, ...]:
    """The 21 parameters as matrices and vectors.

    (placement rotation, offset, upper arm, elbow rotation, forearm, wrist rotation, hand).
    """
    rotation = Rotation.from_rotvec(np.stack([x[0:3], x[9:12], x[15:18]])).as_matrix()
    return rotation[0], x[3:6], x[6:9], rotation[1], x[12:15], rotation[2], x[18:21]


def geometry_from_vector(x: np.ndarray) -> ArmGeometry:
    """The :class:`ArmGeometry` of the 21 parameters of :func:`geometry_vector`."""
    rotation, offset, upper, elbow, fore, wrist, hand = _parts(np.asarray(x, dtype=float))
    return ArmGeometry(BasePlacement(rotation, offset), upper, elbow, fore, wrist, hand)


def _joint_rotations(q: np.ndarray) -> list[np.ndarray]:
    """Rotation of each joint of :data:`JOINTS` at ``q`` (N, 6) rad: six (N, 3, 3) arrays."""
    q = np.asarray(q, dtype=float)
    if q.ndim != 2 or q.shape[1] != len(JOINTS):
        raise InputError("q", q.shape, f"shape (N, {len(JOINTS)})")
    return [_axis_rotations(axis, q[:, j]) for j, (_, axis) in enumerate(JOINTS)]


def _points(parts: tuple[np.ndarray, ...], r: list[np.ndarray]) -> tuple[np.ndarray, ...]:
    """Elbow, wrist and fingertip (N, 3) m of the chain ``parts`` at joint rotations ``r``."""
    rotation, offset, upper, elbow_rotation, fore, wrist_rotation, hand = parts
    shoulder = r[0] @ r[1] @ r[2]
    forearm = shoulder @ elbow_rotation @ r[3] @ r[4]
    elbow = shoulder @ upper
    wrist = elbow + forearm @ fore
    tip = wrist + forearm @ wrist_rotation @ r[5] @ hand
    return tuple(p @ rotation.T + offset for p in (elbow, wrist, tip))


def chain_points(geometry: ArmGeometry, q: np.ndarray) -> tuple[np.ndarray, ...]:
    """Elbow, wrist and fingertip of the chain at joint angles ``q`` in the base frame.

    Parameters
    ----------
    geometry
        The chain's parameters.
    q
        Joint angles, shape (N, 6), rad.

    Returns
    -------
    tuple
        (elbow joint, wrist joint, fingertip), each shape (N, 3), m.
    """
    g = geometry
    parts = (g.placement.rotation, g.placement.offset, g.upper_arm, g.elbow_rotation)
    parts += (g.forearm, g.wrist_rotation, g.hand)
    return _points(parts, _joint_rotations(q))


def _stack(trials: Sequence[RecordedTrial], name: str) -> np.ndarray | None:
    """The trials' ``name`` arrays stacked (N, .), or None if a trial lacks it."""
    parts = [getattr(t, name) for t in trials]
    return None if any(p is None for p in parts) else np.concatenate(parts)


def fit_arm(
    trials: Sequence[RecordedTrial], subject: Subject, side: str, calibration: str = "full"
) -> ArmGeometry:
    """Calibrate one arm of ``subject`` on ``trials`` (that arm's recorded movements).

    Parameters
    ----------
    trials
        Recorded trials of this participant and side; for ``full``, with their elbow and
        wrist joint centres (:func:`primopt.human.trials.map_trial` with a static pose).
    subject, side
        The participant (tape-measured lengths: the starting chain) and the arm.
    calibration
        One of :data:`CALIBRATIONS`.

    Returns
    -------
    ArmGeometry
        The fitted chain (its placement is the rigid fit's for ``rigid``).
    """
    if calibration not in CALIBRATIONS:
        raise InputError("calibration", calibration, f"one of {', '.join(CALIBRATIONS)}")
    if not trials:
        raise InputError("trials", trials, "at least one recorded trial")
    q, tip = _stack(trials, "q"), _stack(trials, "hand")
    nominal = ArmGeometry.nominal(subject, side)
    placement = fit_base_placement(chain_points(nominal, q)[2], tip)
    start = ArmGeometry.nominal(subject, side, placement)
    if calibration == "rigid":
        return start
    landmarks = [_stack(trials, "elbow"), _stack(trials, "wrist")]
    if any(p is None for p in landmarks):
        raise InputError(
            "trials",
            [t.name for t in trials if t.elbow is None or t.wrist is None],
            "trials with elbow and wrist joint centres (a static trial) for the full "
            "calibration (without them the fingertip alone lets the segments grow or vanish)",
        )
    r = _joint_rotations(q)

    def residual(x: np.ndarray) -> np.ndarray:
        points = _points(_parts(x), r)
        parts = [(points[2] - tip).ravel()]
        parts += [LANDMARK_WEIGHT * (points[k] - p).ravel() for k, p in enumerate(landmarks)]
        return np.concatenate(parts)

    solution = least_squares(residual, geometry_vector(start), x_scale=_SCALE)
    return geometry_from_vector(solution.x)


def fk_rms(geometry: ArmGeometry, trial: RecordedTrial) -> float:
    """RMS distance of the chain's fingertip at the trial's angles to its hand path, m."""
    tip = chain_points(geometry, trial.q)[2]
    return float(np.sqrt(np.mean(np.sum((tip - trial.hand) ** 2, axis=1))))


def trial_number(trial: RecordedTrial) -> int:
    """The repetition number of a UE-ADL trial: the last character of its name (1-5)."""
    return int(trial.name[-1]) if trial.name[-1:].isdigit() else 0


def held_back_errors(
    trials: Sequence[RecordedTrial],
    subjects: dict[str, Subject],
    calibration: str = "full",
    held_back: Callable[[RecordedTrial], bool] = lambda t: trial_number(t) > 3,
) -> dict[tuple[str, str], list[float]]:
    """Per-movement FK RMS error (m) on held-back trials of arms calibrated on the others.

    For each (participant, side), :func:`fit_arm` on the trials ``held_back`` rejects
    (default: repetitions 1-3 of each task) and :func:`fk_rms` of each held-back trial
    (default: repetitions 4 and 5).
    """
    errors: dict[tuple[str, str], list[float]] = {}
    for key in sorted({(t.participant, t.side) for t in trials}):
        group = [t for t in trials if (t.participant, t.side) == key]
        fit = [t for t in group if not held_back(t)]
        test = [t for t in group if held_back(t)]
        if fit and test:
            geometry = fit_arm(fit, subjects[key[0]], key[1], calibration)
            errors[key] = [fk_rms(geometry, t) for t in test]
    return errors
