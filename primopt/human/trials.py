"""One recorded trial mapped onto the 6-joint right-arm convention and time-normalised.

:func:`map_trial` takes the markers and angles of one UE-ADL trial (:mod:`primopt.human.readers`),
cleans them (:mod:`primopt.human.signals`), expresses the fingertip in the arm frame (left arms
mirrored) and resamples the movement to :data:`SAMPLES` samples. Conventions: ``docs/mocap.md``.
May use: numpy, :mod:`primopt.human.readers`, :mod:`primopt.human.signals`, :mod:`primopt.errors`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from primopt.errors import InputError, TrialRejected
from primopt.human.readers import AngleTrial, MarkerTrial
from primopt.human.signals import ALIGN_CUTOFF_HZ, align_speed, arm_frame, fill_gaps, lowpass

#: Samples per normalised movement (the paper: 1 s sampled every 0.01 s).
SAMPLES = 100
#: Largest relative residual of the fingertip-speed fit to the angle file's Finger Velocity.
MAX_SPEED_FIT_RESIDUAL = 0.15
#: Angle-file columns of the six joints, in the arm model's order (degrees in the files).
ANGLE_COLUMNS = (
    "Shoulder horiz abd-adduction",
    "Shoulder flexion-extension",
    "Shoulder internal-external rotation",
    "elbow flexion-extension",
    "forearm pronation-supination",
    "wrist flexion-extension",
)
#: Sign applied to each joint of a left arm to mirror it onto the right-arm convention.
#: All +1: the files already use side-symmetric anatomical signs (``docs/mocap.md``).
LEFT_SIGNS = (1.0, 1.0, 1.0, 1.0, 1.0, 1.0)


@dataclass(frozen=True, eq=False)
class RecordedTrial:
    """One trial mapped onto the 6-joint right-arm convention, time-normalised.

    Parameters
    ----------
    participant, name, task, side
        Participant code, trial name (``ADL001FR1``), ``forward``/``across``, ``right``/``left``.
    q
        Joint angles, shape (J, 6), rad, at the J normalised samples.
    hand
        Measured fingertip relative to the shoulder-marker centre, arm frame (left arms
        mirrored), shape (J, 3), m.
    duration_s
        True movement duration, s.
    onset_frame
        Marker frame of the first angle row.
    speed_fit_residual
        Relative residual of the speed-profile alignment (:func:`align_speed`).
    """

    participant: str
    name: str
    task: str
    side: str
    q: np.ndarray
    hand: np.ndarray
    duration_s: float
    onset_frame: int
    speed_fit_residual: float

    def __post_init__(self) -> None:
        if self.q.shape != (self.hand.shape[0], 6) or self.hand.shape[1:] != (3,):
            raise InputError("q/hand", (self.q.shape, self.hand.shape), "(J, 6) and (J, 3)")
        if not (np.all(np.isfinite(self.q)) and np.all(np.isfinite(self.hand))):
            raise InputError("q/hand", self.name, "finite angles and positions")


def marker_mean(trial: MarkerTrial, names: list[str] | tuple[str, ...]) -> np.ndarray:
    """Mean path of the markers ``names``, each with its gaps filled, (F, 3) m.

    Raises TrialRejected naming a marker the trial lacks or whose gaps cannot be filled.
    """
    paths = []
    for name in names:
        if name not in trial.markers:
            raise TrialRejected(f"no marker {name}")
        try:
            paths.append(fill_gaps(trial.marker(name)))
        except TrialRejected as error:
            raise TrialRejected(f"{name}: {error}") from None
    return np.mean(paths, axis=0)


def _centre(trial: MarkerTrial, prefix: str) -> np.ndarray:
    """Mean of the 4-marker shoulder cluster ``<prefix>SHO1..4``, gaps filled, (F, 3) m."""
    return marker_mean(trial, [f"{prefix}SHO{i}" for i in range(1, 5)])


def map_trial(
    markers: MarkerTrial,
    angles: AngleTrial,
    *,
    participant: str,
    name: str,
    task: str,
    side: str,
    samples: int = SAMPLES,
) -> RecordedTrial:
    """Map one trial onto the right-arm convention and normalise it to ``samples`` samples.

    Raises
    ------
    TrialRejected
        With the reason: a long marker gap, missing markers or angle columns, nan angles,
        a participant facing lab -y, or a fingertip speed that does not match the angle
        file's ``Finger Velocity`` (residual above :data:`MAX_SPEED_FIT_RESIDUAL`).
    """
    letter = "R" if side == "right" else "L"
    missing = [c for c in ("Finger Velocity", *ANGLE_COLUMNS) if c not in angles.columns]
    if missing:
        raise TrialRejected(f"angle file lacks columns {missing}")
    q_deg = np.column_stack([angles.column(c) for c in ANGLE_COLUMNS])
    if not np.all(np.isfinite(q_deg)):
        raise TrialRejected("angle file has empty or non-numeric cells")
    if f"{letter}FTP" not in markers.markers:
        raise TrialRejected(f"no marker {letter}FTP")
    try:
        tip = fill_gaps(markers.marker(f"{letter}FTP"))
    except TrialRejected as error:
        raise TrialRejected(f"{letter}FTP: {error}") from None
    right, left = _centre(markers, "R"), _centre(markers, "L")
    frame = arm_frame(right, left)
    if frame[0, 1] < 0.0:
        raise TrialRejected(
            "participant faces lab -y: the angle files of such sessions use another "
            "reference (FK error ~26 cm, docs/mocap.md)"
        )
    rate = markers.rate
    slow = lowpass(tip, rate, ALIGN_CUTOFF_HZ)
    speed = np.linalg.norm(np.gradient(slow, axis=0), axis=1) * rate
    tip, shoulder = lowpass(tip, rate), lowpass(right if letter == "R" else left, rate)
    onset, _, residual = align_speed(speed, angles.column("Finger Velocity"))
    if residual > MAX_SPEED_FIT_RESIDUAL:
        raise TrialRejected(
            f"fingertip speed does not match the angle file's Finger Velocity (residual "
            f"{residual:.2f} > {MAX_SPEED_FIT_RESIDUAL})"
        )
    n = q_deg.shape[0]
    hand = (tip[onset : onset + n] - shoulder[onset : onset + n]) @ frame.T
    signs = np.ones(6) if side == "right" else np.array(LEFT_SIGNS)
    if side == "left":
        hand[:, 1] *= -1.0
    frames, at = np.arange(n), np.linspace(0.0, n - 1.0, samples)
    q = np.column_stack([np.interp(at, frames, col) for col in np.radians(q_deg * signs).T])
    hand = np.column_stack([np.interp(at, frames, col) for col in hand.T])
    return RecordedTrial(participant, name, task, side, q, hand, (n - 1) / rate, onset, residual)
