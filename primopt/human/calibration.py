"""Calibration of a person's arm model from their recordings: the chain fitted to the markers.

Two calibrations of one participant's arm (:data:`CALIBRATIONS`), both in the one joint
convention of :mod:`primopt.human.convention` (the nominal chain, segments along x):

- ``rigid``: the measured chain (:meth:`primopt.human.model.ArmGeometry.nominal`: tape
  lengths, de Leva's hand) placed by the least-squares rigid transform (Kabsch) of its
  fingertip onto the measured one; 6 parameters, the file angles as they are.
- ``full``: :data:`FULL_PARAMETERS` = 12: the placement (3 rotation, 3 offset), the three
  segment lengths and the person's :class:`~primopt.human.convention.AngleConversion` (the
  zeros of internal rotation, elbow and wrist flexion), fitted by
  ``scipy.optimize.least_squares`` to the measured fingertip and, weighted by
  :data:`LANDMARK_WEIGHT`, to the elbow and wrist joint centres of the static trial
  carried by the marker clusters (which keep the segment lengths anatomical), starting
  from the rigid fit.

The forward kinematics here (:func:`chain_points`) is the chain that
:func:`primopt.human.model.human_urdf` writes (a test checks it against pinocchio's FK of
the URDF). Method and measured numbers: ``docs/mocap.md``.
May use: numpy, scipy, :mod:`primopt.human.model`, :mod:`primopt.human.trials`,
:mod:`primopt.human.convention`, :mod:`primopt.errors`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from primopt.errors import InputError
from primopt.human.convention import OFFSET_JOINTS, AngleConversion
from primopt.human.model import (
    JOINTS,
    SEGMENT_RANGE_M,
    ArmGeometry,
    BasePlacement,
    Subject,
    fit_base_placement,
)
from primopt.human.trials import RecordedTrial

#: The calibrations of :func:`fit_arm`; the first is the default of the import.
CALIBRATIONS = ("full", "rigid")
#: Parameters fitted by each calibration.
PARAMETERS = {"full": 9 + len(OFFSET_JOINTS), "rigid": 6}
FULL_PARAMETERS = PARAMETERS["full"]
#: Weight of the elbow and wrist joint-centre residuals relative to the fingertip's: small
#: enough that the fingertip dominates, large enough that the segment lengths stay those
#: of the landmarks (docs/mocap.md: 0 lets the forearm grow to 0.47 m).
LANDMARK_WEIGHT = 0.3
#: Typical size of each parameter (scale of the least-squares steps): rad, m, m, rad.
_SCALE = np.repeat([1.0, 0.05, 0.05, 0.3], [3, 3, 3, len(OFFSET_JOINTS)])


@dataclass(frozen=True)
class ArmCalibration:
    """One calibrated arm: its chain and the conversion of its recorded angles.

    Parameters
    ----------
    geometry
        The chain (placement and segment lengths).
    conversion
        The file angles into the convention (identity for ``rigid``).
    """

    geometry: ArmGeometry
    conversion: AngleConversion


def _axis_rotations(axis: Sequence[float], angles: np.ndarray) -> np.ndarray:
    """Rotations about the unit ``axis`` by ``angles`` (rad, shape (N,)), shape (N, 3, 3)."""
    k = np.array(axis, dtype=float)
    cross = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    s, c = np.sin(angles)[:, None, None], np.cos(angles)[:, None, None]
    return np.eye(3) + s * cross + (1.0 - c) * (cross @ cross)


def calibration_vector(calibration: ArmCalibration) -> np.ndarray:
    """The 12 parameters of ``calibration``, shape (12,).

    Order: placement rotation vector (rad), offset (m), the three lengths (m), the angle
    offsets at :data:`~primopt.human.convention.OFFSET_JOINTS` (rad).
    """
    g = calibration.geometry
    return np.concatenate(
        [
            Rotation.from_matrix(g.placement.rotation).as_rotvec(),
            g.placement.offset,
            g.lengths(),
            calibration.conversion.offsets_rad[list(OFFSET_JOINTS)],
        ]
    )


def calibration_from_vector(x: np.ndarray) -> ArmCalibration:
    """The :class:`ArmCalibration` of the 12 parameters of :func:`calibration_vector`."""
    x = np.asarray(x, dtype=float)
    placement = BasePlacement(Rotation.from_rotvec(x[0:3]).as_matrix(), x[3:6])
    offsets = np.zeros(len(JOINTS))
    offsets[list(OFFSET_JOINTS)] = x[9:]
    return ArmCalibration(ArmGeometry(placement, *x[6:9]), AngleConversion(offsets))


def _joint_rotations(q: np.ndarray) -> list[np.ndarray]:
    """Rotation of each joint of :data:`JOINTS` at ``q`` (N, 6) rad: six (N, 3, 3) arrays."""
    q = np.asarray(q, dtype=float)
    if q.ndim != 2 or q.shape[1] != len(JOINTS):
        raise InputError("q", q.shape, f"shape (N, {len(JOINTS)})")
    return [_axis_rotations(axis, q[:, j]) for j, (_, axis) in enumerate(JOINTS)]


def chain_points(geometry: ArmGeometry, q: np.ndarray) -> tuple[np.ndarray, ...]:
    """Elbow, wrist and fingertip of the chain at joint angles ``q`` in the base frame.

    Parameters
    ----------
    geometry
        The chain's parameters.
    q
        Joint angles in the convention, shape (N, 6), rad.

    Returns
    -------
    tuple
        (elbow joint, wrist joint, fingertip), each shape (N, 3), m.
    """
    r = _joint_rotations(q)
    upper, fore, hand = (np.array([length, 0.0, 0.0]) for length in geometry.lengths())
    shoulder = r[0] @ r[1] @ r[2]
    forearm = shoulder @ r[3] @ r[4]
    elbow = shoulder @ upper
    wrist = elbow + forearm @ fore
    tip = wrist + forearm @ r[5] @ hand
    rotation, offset = geometry.placement.rotation, geometry.placement.offset
    return tuple(p @ rotation.T + offset for p in (elbow, wrist, tip))


def _stack(trials: Sequence[RecordedTrial], name: str) -> np.ndarray | None:
    """The trials' ``name`` arrays stacked (N, .), or None if a trial lacks it."""
    parts = [getattr(t, name) for t in trials]
    return None if any(p is None for p in parts) else np.concatenate(parts)


def fit_arm(
    trials: Sequence[RecordedTrial], subject: Subject, side: str, calibration: str = "full"
) -> ArmCalibration:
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
    ArmCalibration
        The fitted chain and conversion (for ``rigid``: the rigid placement, the identity).
    """
    if calibration not in CALIBRATIONS:
        raise InputError("calibration", calibration, f"one of {', '.join(CALIBRATIONS)}")
    if not trials:
        raise InputError("trials", trials, "at least one recorded trial")
    q, tip = _stack(trials, "q"), _stack(trials, "hand")
    nominal = ArmGeometry.nominal(subject, side)
    placement = fit_base_placement(chain_points(nominal, q)[2], tip)
    start = ArmCalibration(
        ArmGeometry.nominal(subject, side, placement), AngleConversion.identity()
    )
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

    def residual(x: np.ndarray) -> np.ndarray:
        fitted = calibration_from_vector(x)
        points = chain_points(fitted.geometry, fitted.conversion.apply(q))
        parts = [(points[2] - tip).ravel()]
        parts += [LANDMARK_WEIGHT * (points[k] - p).ravel() for k, p in enumerate(landmarks)]
        return np.concatenate(parts)

    n = len(OFFSET_JOINTS)
    lower = np.r_[np.full(6, -np.inf), np.full(3, SEGMENT_RANGE_M[0]), np.full(n, -np.pi)]
    upper = np.r_[np.full(6, np.inf), np.full(3, SEGMENT_RANGE_M[1]), np.full(n, np.pi)]
    solution = least_squares(
        residual, calibration_vector(start), x_scale=_SCALE, bounds=(lower + 1e-9, upper - 1e-9)
    )
    return calibration_from_vector(solution.x)


def fk_rms(calibration: ArmCalibration, trial: RecordedTrial) -> float:
    """RMS distance of the chain's fingertip at the trial's converted angles to its hand path, m."""
    tip = chain_points(calibration.geometry, calibration.conversion.apply(trial.q))[2]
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
            fitted = fit_arm(fit, subjects[key[0]], key[1], calibration)
            errors[key] = [fk_rms(fitted, t) for t in test]
    return errors
