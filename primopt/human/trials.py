"""One recorded trial mapped onto the 6-joint right-arm convention and time-normalised.

:func:`map_trial` takes the markers and angles of one UE-ADL trial (:mod:`primopt.human.readers`),
cleans them (:mod:`primopt.human.signals`), expresses the fingertip in the arm frame (left arms
mirrored) and resamples the movement to :data:`SAMPLES` samples. Conventions: ``docs/mocap.md``.
May use: numpy, :mod:`primopt.human.readers`, :mod:`primopt.human.signals`,
:mod:`primopt.human.static`, :mod:`primopt.errors`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from primopt.errors import InputError, TrialRejected
from primopt.human.readers import AngleTrial, MarkerTrial
from primopt.human.signals import (
    ALIGN_CUTOFF_HZ,
    align_speed,
    arm_frame,
    fill_gaps,
    lowpass,
    resample,
)
from primopt.human.static import StaticPose, marker_paths, shoulder_frame_points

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
#: The lab axis the angle files' segment frames take as the participant's forward direction
#: (the static poses of nine of the ten UE-ADL participants point the arms along it).
LAB_FORWARD = (0.0, 1.0, 0.0)
#: Sign of each joint's angle of a participant facing against :data:`LAB_FORWARD`: their
#: segment frames are turned by a half-turn about the vertical, which reverses the angles
#: about the joints' horizontal axes at q = 0 (shoulder flexion, internal rotation,
#: pronation); horizontal adduction and wrist flexion turn about the vertical, and the
#: elbow flexion of the files is unsigned (>= -7 deg in every file). ``docs/mocap.md``.
HALF_TURN_SIGNS = (1.0, -1.0, -1.0, 1.0, -1.0, 1.0)
#: Largest angle between a participant's forward axis and +-:data:`LAB_FORWARD`, deg.
MAX_FACING_DEG = 45.0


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
    elbow, wrist
        Elbow and wrist joint centres in the frame of ``hand`` (from the static trial), shape
        (J, 3), m; None when the trial was mapped without a static pose.
    labels
        Label columns of this movement besides the importer's own (a C3D reach's phase,
        segment and filled frames, :data:`primopt.human.markers.REACH_LABELS`); empty for
        UE-ADL trials.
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
    elbow: np.ndarray | None = None
    wrist: np.ndarray | None = None
    labels: dict[str, str | float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.q.shape != (self.hand.shape[0], 6) or self.hand.shape[1:] != (3,):
            raise InputError("q/hand", (self.q.shape, self.hand.shape), "(J, 6) and (J, 3)")
        points = [p for p in (self.hand, self.elbow, self.wrist) if p is not None]
        if not (np.all(np.isfinite(self.q)) and all(np.all(np.isfinite(p)) for p in points)):
            raise InputError("q/hand", self.name, "finite angles and positions")
        if any(p.shape != self.hand.shape for p in points):
            raise InputError("elbow/wrist", self.name, f"shape {self.hand.shape} like hand")


def marker_mean(trial: MarkerTrial, names: list[str] | tuple[str, ...]) -> np.ndarray:
    """Mean path of the markers ``names``, each with its gaps filled, (F, 3) m.

    Raises TrialRejected naming a marker the trial lacks or whose gaps cannot be filled.
    """
    return marker_paths(trial, names).mean(axis=1)


def _centre(trial: MarkerTrial, prefix: str) -> np.ndarray:
    """Mean of the 4-marker shoulder cluster ``<prefix>SHO1..4``, gaps filled, (F, 3) m."""
    return marker_mean(trial, [f"{prefix}SHO{i}" for i in range(1, 5)])


def facing_signs(frame: np.ndarray) -> np.ndarray:
    """Signs taking a trial's angles to the convention, from its arm frame (rows x, y, z).

    All +1 when the participant faces :data:`LAB_FORWARD`, :data:`HALF_TURN_SIGNS` when they
    face against it (the same rule for every participant, from their own markers).

    Raises
    ------
    TrialRejected
        If the forward axis is more than :data:`MAX_FACING_DEG` from both directions.
    """
    cos = float(frame[0] @ np.array(LAB_FORWARD))
    if abs(cos) < np.cos(np.radians(MAX_FACING_DEG)):
        raise TrialRejected(
            f"participant faces {np.degrees(np.arccos(np.clip(cos, -1, 1))):.0f} deg from the "
            f"lab's forward axis {LAB_FORWARD} (at most {MAX_FACING_DEG:.0f} deg from it or "
            "its opposite): the angles' reference frame is unknown"
        )
    return np.ones(6) if cos > 0.0 else np.array(HALF_TURN_SIGNS)


def map_trial(
    markers: MarkerTrial,
    angles: AngleTrial,
    *,
    participant: str,
    name: str,
    task: str,
    side: str,
    samples: int = SAMPLES,
    static: StaticPose | None = None,
) -> RecordedTrial:
    """Map one trial onto the right-arm convention and normalise it to ``samples`` samples.

    Without ``static`` the hand is the fingertip relative to the shoulder-marker centre in
    the trial's (constant) arm frame; with the participant's static pose of this arm it is
    the fingertip in the shoulder frame (moving with the acromion cluster,
    :func:`primopt.human.static.shoulder_frame_points`), and the elbow and wrist joint
    centres are given in the same frame. The angles' signs follow the facing direction
    (:func:`facing_signs`).

    Raises
    ------
    TrialRejected
        With the reason: a long marker gap, missing markers or angle columns, nan angles,
        a participant facing sideways, or a fingertip speed that does not match the angle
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
        raise TrialRejected(f"{letter}FTP: {error}") from error
    right, left = _centre(markers, "R"), _centre(markers, "L")
    frame = arm_frame(right, left)
    facing = facing_signs(frame)
    if static is not None and static.side != side:
        raise InputError("static", static.side, f"the static pose of the {side} arm")
    rate = markers.rate
    slow = lowpass(tip, rate, ALIGN_CUTOFF_HZ)
    speed = np.linalg.norm(np.gradient(slow, axis=0), axis=1) * rate
    onset, _, residual = align_speed(speed, angles.column("Finger Velocity"))
    if residual > MAX_SPEED_FIT_RESIDUAL:
        raise TrialRejected(
            f"fingertip speed does not match the angle file's Finger Velocity (residual "
            f"{residual:.2f} > {MAX_SPEED_FIT_RESIDUAL})"
        )
    n = q_deg.shape[0]
    if static is None:
        shoulder = right if letter == "R" else left
        paths = {"hand": (lowpass(tip, rate) - lowpass(shoulder, rate)) @ frame.T}
    else:
        paths = {
            k: lowpass(p, rate) for k, p in shoulder_frame_points(markers, static, tip).items()
        }
    for key, path in paths.items():
        cut = path[onset : onset + n]
        if side == "left":
            cut = cut * np.array([1.0, -1.0, 1.0])
        paths[key] = resample(cut, samples)
    signs = facing * (np.ones(6) if side == "right" else np.array(LEFT_SIGNS))
    q = resample(np.radians(q_deg * signs), samples)
    return RecordedTrial(
        participant,
        name,
        task,
        side,
        q,
        paths["hand"],
        (n - 1) / rate,
        onset,
        residual,
        paths.get("elbow"),
        paths.get("wrist"),
    )
